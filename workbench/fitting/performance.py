"""The Performance: the fit of a video, and its versioned ``.npz`` file (docs/formats.md).

The paper's sextuple <P, u; e_t, R_t, t_t, D_t> plus what any tool needs to
rebuild every frame's mesh without the model:
``V_t = identity_vertices + tensordot(expression[t], expression_basis, 1)``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench import __version__
from workbench.core.camera import project, transform
from workbench.core.errors import FormatVersionError
from workbench.core.io import atomic_path, read_versioned_npz

FORMAT = "workbench.performance"
#: Version 2 adds ``confidence``; version 1 files are still read (every valid frame then counts as trusted).
FORMAT_VERSION = 2
READ_VERSIONS = (1, 2)
#: Frames whose landmark confidence is below this are not trusted (unless the file's meta says otherwise).
LOW_CONFIDENCE = 0.3

ARRAYS = ("landmarks", "fitted_landmarks", "valid", "identity", "expression", "rotation", "translation",
          "focal", "principal_point", "image_size", "residual", "identity_vertices", "expression_basis",
          "triangles", "landmark_vertices")
#: Arrays added in later versions (absent from older files).
OPTIONAL = ("confidence",)


@dataclass(eq=False)
class Performance:
    """Fit of a video (T frames, 68 landmarks, K identity and E expression coefficients, N vertices).

    Attributes
    ----------
    landmarks : (T, 68, 2) float
        Detected landmarks, NaN where the frame is invalid.
    fitted_landmarks : (T, 68, 2) float
        Projection of the landmark vertices, without D_t; NaN where invalid
        or where a landmark has no vertex.
    valid : (T,) bool
    identity : (K,) float
        Identity coefficients u (PCA standard deviations).
    expression : (T, E) float
    rotation : (T, 3, 3) float
    translation : (T, 3) float
        mm, camera space.
    focal : float
        Focal length in pixels.
    principal_point : (2,) float
    image_size : (2,) int
        (width, height).
    residual : (T, 68, 2) float
        D_t = landmarks - fitted_landmarks.
    identity_vertices : (N, 3) float
        Neutral identity mesh I (mm).
    expression_basis : (E, N, 3) float
    triangles : (F, 3) int
    landmark_vertices : (T, 68) int
        Vertex of each landmark in each frame; -1 where none.
    confidence : (T,) float
        How much each frame's landmarks can be trusted, in [0, 1]
        (:func:`workbench.fitting.landmarks.landmark_confidence`); 0 where
        invalid. Defaults to 1 on every valid frame (version-1 files).
    meta : dict
        format, version, model, model_checksum, expression_basis,
        expression_names, video, fps, frame_count, software, reasons (per
        invalid frame), ``confidence_threshold``, fit statistics.
    """

    landmarks: np.ndarray
    fitted_landmarks: np.ndarray
    valid: np.ndarray
    identity: np.ndarray
    expression: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    focal: float
    principal_point: np.ndarray
    image_size: np.ndarray
    residual: np.ndarray
    identity_vertices: np.ndarray
    expression_basis: np.ndarray
    triangles: np.ndarray
    landmark_vertices: np.ndarray
    meta: dict = field(default_factory=dict)
    confidence: np.ndarray | None = None

    def __post_init__(self):
        if self.confidence is None:
            self.confidence = self.valid.astype(np.float64)

    @property
    def n_frames(self) -> int:
        return self.valid.shape[0]

    @property
    def confidence_threshold(self) -> float:
        return float(self.meta.get("confidence_threshold", LOW_CONFIDENCE))

    @property
    def trusted(self) -> np.ndarray:
        """(T,) bool: valid frames whose landmark confidence reaches :attr:`confidence_threshold`.

        Render and stream edit only these; the others pass through unedited.
        """
        return self.valid & (self.confidence >= self.confidence_threshold)

    def untrusted_reason(self, t: int) -> str:
        """Why frame ``t`` is not edited ("" when it is trusted)."""
        if not self.valid[t]:
            return self.meta.get("reasons", {}).get(str(t), "no fit")
        if not self.trusted[t]:
            return f"landmark confidence {self.confidence[t]:.2f} is below {self.confidence_threshold:.2f}"
        return ""

    def vertices(self, t: int, identity_vertices: np.ndarray | None = None,
                 expression_basis: np.ndarray | None = None) -> np.ndarray:
        """Model-space mesh ``V_t = I + E_t`` of frame ``t``, (N, 3).

        ``identity_vertices`` replaces I (an edited I^); ``expression_basis``
        (E, N, 3) replaces the expression shapes (expressions transferred onto I^).
        """
        I = self.identity_vertices if identity_vertices is None else identity_vertices
        B = self.expression_basis if expression_basis is None else expression_basis
        return I + np.tensordot(self.expression[t], B, axes=1)

    def camera_vertices(self, t: int, identity_vertices: np.ndarray | None = None,
                        expression_basis: np.ndarray | None = None) -> np.ndarray:
        """Camera-space mesh ``R_t V_t + t_t`` (N, 3) in mm (arguments as :meth:`vertices`)."""
        return transform(self.vertices(t, identity_vertices, expression_basis), self.rotation[t],
                         self.translation[t])

    def project(self, X: np.ndarray) -> np.ndarray:
        """Pixels of camera-space points (..., 3)."""
        return project(X, self.focal, self.principal_point)

    @property
    def landmark_offsets(self) -> np.ndarray:
        """(68, 3) mm, model frame: where the detector's landmarks sit relative to their vertices, as
        fitted (``meta["landmark_offsets"]``; zeros when the fit used none)."""
        off = self.meta.get("landmark_offsets")
        return np.zeros((68, 3)) if off is None else np.asarray(off, dtype=np.float64)

    def landmark_points(self, t: int, identity_vertices: np.ndarray | None = None,
                        expression_basis: np.ndarray | None = None) -> np.ndarray:
        """(68, 2) pixels: frame ``t``'s landmark vertices plus their offsets, projected (NaN for a landmark
        without a vertex). With the fitted mesh this is ``fitted_landmarks[t]``; with an edited identity
        (arguments as :meth:`vertices`), where the edited face's landmarks fall."""
        lv = self.landmark_vertices[t]
        has = lv >= 0
        X = self.camera_vertices(t, identity_vertices, expression_basis)[lv[has]]
        out = np.full((68, 2), np.nan)
        out[has] = self.project(X + self.landmark_offsets[has] @ self.rotation[t].T)
        return out

    def save(self, path: str | os.PathLike) -> None:
        """Write the ``.npz`` atomically (temporary name, then rename)."""
        meta = dict(self.meta, format=FORMAT, version=FORMAT_VERSION, software=__version__)
        meta.setdefault("confidence_threshold", LOW_CONFIDENCE)
        arrays = {k: np.asarray(getattr(self, k)) for k in ARRAYS + OPTIONAL}
        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)


def _check_arrays(path: Path, data: dict) -> None:
    """Refuse a Performance whose arrays do not fit together (before any reaches a solver or native code)."""
    from workbench.core.errors import InputFileError

    T = len(data["valid"])
    N = len(data["identity_vertices"])
    E = data["expression"].shape[1] if data["expression"].ndim == 2 else -1
    want = {"landmarks": (T, 68, 2), "fitted_landmarks": (T, 68, 2), "valid": (T,), "expression": (T, E),
            "rotation": (T, 3, 3), "translation": (T, 3), "principal_point": (2,), "image_size": (2,),
            "residual": (T, 68, 2), "identity_vertices": (N, 3), "expression_basis": (E, N, 3),
            "landmark_vertices": (T, 68), "confidence": (T,)}
    for name, shape in want.items():
        if name in data and data[name].shape != shape:
            raise InputFileError(path, f"{name} is {data[name].shape}, but {shape} is needed with its {T} frames, "
                                       f"{N} vertices and {E} expression shapes")
    F = data["triangles"]
    if F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer) or (F.size and (F.min() < 0 or F.max() >= N)):
        raise InputFileError(path, f"triangles {F.shape} must be (F, 3) indices of its {N} vertices")
    lv = data["landmark_vertices"]
    if lv.size and (lv.min() < -1 or lv.max() >= N):
        raise InputFileError(path, f"landmark_vertices has indices outside -1..{N - 1}")
    valid = data["valid"].astype(bool)
    for name in ("identity_vertices", "expression_basis", "rotation", "translation"):
        a = data[name][valid] if name in ("rotation", "translation") else data[name]
        if not np.all(np.isfinite(a)):
            raise InputFileError(path, f"{name} contains NaN or infinite values")
    if int(np.prod(data["image_size"])) <= 0 or not np.isfinite(float(data["focal"])) or float(data["focal"]) <= 0:
        raise InputFileError(path, "image_size and focal must be positive")


def load_performance(path: str | os.PathLike, *, model_checksum: str | None = None) -> Performance:
    """Read a Performance file, checking its format version (and model checksum if given).

    Raises
    ------
    InputFileError
        Not an ``.npz`` Performance file, or arrays missing.
    FormatVersionError
        Another format version, or fitted with another model.
    """
    path = Path(path)
    data, meta = read_versioned_npz(path, FORMAT, READ_VERSIONS, "Performance", ARRAYS, "; refit the video")
    data = {k: v for k, v in data.items() if k in ARRAYS + OPTIONAL}
    _check_arrays(path, data)
    if model_checksum is not None and meta.get("model_checksum") != model_checksum:
        raise FormatVersionError(path, f"fitted with model {meta.get('model')} checksum "
                                       f"{meta.get('model_checksum')}, but the loaded model has checksum "
                                       f"{model_checksum}; refit or point WORKBENCH_MODEL_DIR at that model")
    data["focal"] = float(data["focal"])
    return Performance(meta=meta, **data)


def check_match(src, perf: Performance, *, force: bool = False) -> int:
    """First frame of ``src`` that row 0 of ``perf`` describes; refuses a video the Performance does not fit.

    The Performance's footage fingerprint (:func:`workbench.video.io.footage_fingerprint`: frame count,
    frame size, thumbnails of 8 frames) must match; ``force`` turns that refusal into a warning on
    stderr. Files fitted before the fingerprint existed are not checked.
    """
    import sys

    from workbench.core.errors import InputFileError
    from workbench.video.io import footage_mismatch

    w, h = (int(v) for v in perf.image_size)
    if (src.width, src.height) != (w, h):
        raise InputFileError(src.path, f"is {src.width}x{src.height} but the Performance was fitted on {w}x{h}")
    why = footage_mismatch(src, perf.meta.get("footage"))
    if why:
        fitted = perf.meta.get("video", "another video")
        if not force:
            raise InputFileError(src.path, f"is not the footage the Performance was fitted on ({fitted}): {why}; "
                                           f"give --force to use it anyway")
        print(f"warning: {src.path} is not the footage the Performance was fitted on ({fitted}): {why}",
              file=sys.stderr)
    first = int(perf.meta.get("first_frame", 0))
    if first + perf.n_frames > src.frame_count:
        raise InputFileError(src.path, f"has {src.frame_count} frames but the Performance covers frames "
                                       f"{first}-{first + perf.n_frames - 1}")
    return first
