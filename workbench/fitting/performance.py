"""The Performance: the fit of a video, and its versioned ``.npz`` file (docs/formats.md).

The paper's sextuple <P, u; e_t, R_t, t_t, D_t> plus what any tool needs to
rebuild every frame's mesh without the model:
``V_t = identity_vertices + tensordot(expression[t], expression_basis, 1)``.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench import __version__
from workbench.core.camera import project, transform
from workbench.core.errors import FormatVersionError
from workbench.core.io import atomic_path, npz_headers, read_versioned_npz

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


def _trusted(valid: np.ndarray, confidence: np.ndarray, threshold: float) -> np.ndarray:
    return valid & (confidence >= threshold)


def _rows_meta(meta: dict, a: int, b: int) -> dict:
    """``meta`` of rows ``a <= t < b``: the reasons of their invalid frames, numbered from ``a``."""
    meta = dict(meta)
    meta["reasons"] = {str(int(k) - a): v for k, v in meta.get("reasons", {}).items() if a <= int(k) < b}
    return meta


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
        (:func:`workbench.fitting.confidence.landmark_confidence`); 0 where
        invalid. Defaults to 1 on every valid frame (version-1 files).
    first_frame : int
        The video frame that row 0 describes (a fit of ``--frames A:B`` starts at A).
    confidence_threshold : float
        Frames below this confidence are not trusted (default :data:`LOW_CONFIDENCE`).
    landmark_offsets : (68, 3) float
        mm, model frame: where the detector's landmarks sit relative to their vertices, as fitted
        (zeros when the fit used none; docs/fitting.md).
    meta : dict
        What informs but does not change behaviour: format, version, model, model_checksum,
        expression_basis, expression_names, video, fps, frame_count, footage, software, reasons (per
        invalid frame), fit statistics.

    Notes
    -----
    The three typed fields are stored in the file's ``meta`` JSON (docs/formats.md), so files of every
    version load; given as ``meta`` entries to the constructor (as older code did), they are moved into
    the fields.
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
    first_frame: int | None = None
    confidence_threshold: float | None = None
    landmark_offsets: np.ndarray | None = None

    def __post_init__(self):
        if self.confidence is None:
            self.confidence = self.valid.astype(np.float64)
        # The typed fields: given ones win, else the meta entries a file stores them in.
        self.meta = dict(self.meta)
        first = self.meta.pop("first_frame", 0)
        threshold = self.meta.pop("confidence_threshold", LOW_CONFIDENCE)
        offsets = self.meta.pop("landmark_offsets", None)
        self.first_frame = int(first if self.first_frame is None else self.first_frame)
        self.confidence_threshold = float(threshold if self.confidence_threshold is None
                                          else self.confidence_threshold)
        if self.landmark_offsets is None:
            self.landmark_offsets = np.zeros((68, 3)) if offsets is None else np.asarray(offsets, dtype=np.float64)

    @property
    def n_frames(self) -> int:
        return self.valid.shape[0]

    @property
    def trusted(self) -> np.ndarray:
        """(T,) bool: valid frames whose landmark confidence reaches :attr:`confidence_threshold`.

        Render and stream edit only these; the others pass through unedited.
        """
        return _trusted(self.valid, self.confidence, self.confidence_threshold)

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

    def scaled(self, k: float, *, image_size: tuple | None = None, offset: tuple = (0.0, 0.0)) -> Performance:
        """A copy whose camera makes images ``k`` times the size, shifted by ``offset`` pixels.

        Every image point p (pixel centres at integers) becomes ``(p + 0.5) k - 0.5 + offset``: the
        principal point, the detected and fitted landmarks; the focal length and the residual scale
        by k. The meshes are the same.

        Parameters
        ----------
        k : float
            Scale of the new images.
        image_size : (2,) int, optional
            (width, height) of the new images; default the old size times k, rounded.
        offset : (2,) float
            Pixels added after scaling (padding on the left and top).
        """
        def points(p):
            return (np.asarray(p, dtype=np.float64) + 0.5) * k - 0.5 + np.asarray(offset, dtype=np.float64)

        size = np.round(np.asarray(self.image_size) * k) if image_size is None else np.asarray(image_size)
        return dataclasses.replace(self, focal=self.focal * k, principal_point=points(self.principal_point),
                                   image_size=size.astype(int), landmarks=points(self.landmarks),
                                   fitted_landmarks=points(self.fitted_landmarks), residual=self.residual * k)

    #: The fields with one row per frame.
    PER_FRAME = ("landmarks", "fitted_landmarks", "valid", "expression", "rotation", "translation", "residual",
                 "landmark_vertices", "confidence")

    def rows(self, a: int, b: int) -> Performance:
        """Rows ``a <= t < b`` as a Performance of their own: video frames ``first_frame + a`` on.

        The footage fingerprint stays the video's (it names its frames by their index in the video), so
        the rows still match their footage (:func:`check_match`). A chunk of a render gets only its rows:
        a worker's memory then does not grow with the video's length.
        """
        a, b = max(0, int(a)), min(self.n_frames, int(b))
        return dataclasses.replace(self, meta=_rows_meta(self.meta, a, b), first_frame=self.first_frame + a,
                                   **{f: getattr(self, f)[a:b] for f in self.PER_FRAME})

    def smoothed(self, sigma: float) -> Performance:
        """A copy whose rotations, translations and expressions are smoothed over time.

        A zero-lag Gaussian of ``sigma`` frames over each run of consecutive trusted frames. The fit's
        temporal prior is causal (it must work on a stream); a finished video can use both neighbours.
        The per-frame pose jitter left by landmark noise otherwise makes the edit's displacement field
        shimmer on a still face. Rotations are averaged as matrices and projected back onto SO(3).
        ``sigma`` <= 0 returns the Performance itself.
        """
        if sigma <= 0:
            return self
        R, t, e = self.rotation.copy(), self.translation.copy(), self.expression.copy()
        valid = self.trusted  # an untrusted frame is not rendered, and its pose must not pull its neighbours
        radius = int(np.ceil(3 * sigma))
        k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
        starts = np.flatnonzero(valid & ~np.r_[False, valid[:-1]])
        for a in starts:
            b = a
            while b < len(valid) and valid[b]:
                b += 1
            for i in range(a, b):
                lo, hi = max(a, i - radius), min(b, i + radius + 1)
                w = k[lo - i + radius: hi - i + radius]
                w = w / w.sum()
                t[i] = w @ self.translation[lo:hi]
                e[i] = w @ self.expression[lo:hi]
                U, _, Vt = np.linalg.svd(np.tensordot(w, self.rotation[lo:hi], axes=1))
                R[i] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
        return dataclasses.replace(self, rotation=R, translation=t, expression=e)

    def save(self, path: str | os.PathLike) -> None:
        """Write the ``.npz`` atomically (temporary name, then rename)."""
        meta = dict(self.meta, format=FORMAT, version=FORMAT_VERSION, software=__version__,
                    first_frame=self.first_frame, confidence_threshold=self.confidence_threshold)
        if np.any(self.landmark_offsets):
            meta["landmark_offsets"] = self.landmark_offsets.tolist()
        arrays = {k: np.asarray(getattr(self, k)) for k in ARRAYS + OPTIONAL}
        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)


def _check_arrays(path: Path, data: dict, shapes: dict) -> None:
    """Refuse a Performance whose arrays do not fit together (before any reaches a solver or native code).

    ``data`` holds the arrays of the whole video (identity, meshes, camera); ``shapes`` the shapes of the
    per-frame ones, read from their headers (:func:`~workbench.core.io.npz_headers`).
    """
    from workbench.core.errors import InputFileError

    T = shapes["valid"][0] if len(shapes.get("valid", ())) == 1 else -1
    N = len(data["identity_vertices"])
    E = shapes["expression"][1] if len(shapes["expression"]) == 2 else -1
    want = {"landmarks": (T, 68, 2), "fitted_landmarks": (T, 68, 2), "valid": (T,), "expression": (T, E),
            "rotation": (T, 3, 3), "translation": (T, 3), "principal_point": (2,), "image_size": (2,),
            "residual": (T, 68, 2), "identity_vertices": (N, 3), "expression_basis": (E, N, 3),
            "landmark_vertices": (T, 68), "confidence": (T,)}
    have = dict(shapes, **{k: v.shape for k, v in data.items()})
    for name, shape in want.items():
        if name in have and tuple(have[name]) != shape:
            raise InputFileError(path, f"{name} is {tuple(have[name])}, but {shape} is needed with its {T} frames, "
                                       f"{N} vertices and {E} expression shapes")
    F = data["triangles"]
    if F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer) or (F.size and (F.min() < 0 or F.max() >= N)):
        raise InputFileError(path, f"triangles {F.shape} must be (F, 3) indices of its {N} vertices")
    for name in ("identity_vertices", "expression_basis"):
        if not np.all(np.isfinite(data[name])):
            raise InputFileError(path, f"{name} contains NaN or infinite values")
    if int(np.prod(data["image_size"])) <= 0 or not np.isfinite(float(data["focal"])) or float(data["focal"]) <= 0:
        raise InputFileError(path, "image_size and focal must be positive")


def _check_rows(path: Path, rows: dict, n_vertices: int) -> None:
    """Refuse per-frame rows with vertex indices out of range, or a valid frame's pose not finite."""
    from workbench.core.errors import InputFileError

    lv = rows["landmark_vertices"]
    if lv.size and (lv.min() < -1 or lv.max() >= n_vertices):
        raise InputFileError(path, f"landmark_vertices has indices outside -1..{n_vertices - 1}")
    valid = rows["valid"].astype(bool)
    for name in ("rotation", "translation"):
        if not np.all(np.isfinite(rows[name][valid])):
            raise InputFileError(path, f"{name} contains NaN or infinite values")


class PerformanceFile:
    """A Performance file, read by rows.

    The per-frame arrays (:attr:`Performance.PER_FRAME`) stay on disk until :meth:`rows` reads some, so
    a worker of a long video's batch holds its chunk and not the hour (docs/batch.md, "Memory"). Every
    check of :func:`load_performance` applies: to the shapes when the file is opened, to the values of
    the rows as they are read.

    Parameters
    ----------
    path : path-like
    model_checksum : str, optional
        Refuse a file fitted with another model.

    Attributes
    ----------
    path : Path
    meta : dict
    n_frames, first_frame : int
    image_size : (2,) int
    """

    def __init__(self, path: str | os.PathLike, *, model_checksum: str | None = None):
        from workbench.core.errors import InputFileError

        path = Path(path)
        data, meta = read_versioned_npz(path, FORMAT, READ_VERSIONS, "Performance", ARRAYS, "; refit the video",
                                        skip=Performance.PER_FRAME)
        try:
            heads = npz_headers(path)  # read_versioned_npz has opened it as an .npz already
        except (OSError, ValueError, EOFError) as exc:
            raise InputFileError(path, f"not a workbench Performance file (.npz): {exc}") from None
        self._per_frame = tuple(k for k in Performance.PER_FRAME if k in heads)
        shapes = {k: heads[k][0] for k in self._per_frame}
        fixed = {k: v for k, v in data.items() if k in ARRAYS + OPTIONAL}
        _check_arrays(path, fixed, shapes)
        if model_checksum is not None and meta.get("model_checksum") != model_checksum:
            raise FormatVersionError(path, f"fitted with model {meta.get('model')} checksum "
                                           f"{meta.get('model_checksum')}, but the loaded model has checksum "
                                           f"{model_checksum}; refit or point WORKBENCH_MODEL_DIR at that model")
        fixed["focal"] = float(fixed["focal"])
        self.path, self.meta, self._fixed = path, meta, fixed
        self.n_frames = int(shapes["valid"][0])
        self.first_frame = int(meta.get("first_frame", 0))
        self.image_size = fixed["image_size"]

    def rows(self, a: int, b: int) -> Performance:
        """Rows ``a <= t < b`` as a Performance, as ``load_performance(path).rows(a, b)`` (read alone)."""
        from workbench.core.errors import InputFileError
        from workbench.core.io import npz_rows

        a, b = max(0, int(a)), min(self.n_frames, int(b))
        try:
            data = npz_rows(self.path, self._per_frame, a, max(a, b))
        except (OSError, ValueError, EOFError) as exc:
            raise InputFileError(self.path, f"rows {a}-{b - 1} cannot be read: {exc}") from None
        _check_rows(self.path, data, len(self._fixed["identity_vertices"]))
        perf = Performance(meta=self.meta, **self._fixed, **data)
        return dataclasses.replace(perf, meta=_rows_meta(perf.meta, a, b), first_frame=perf.first_frame + a)

    def read(self) -> Performance:
        """The whole Performance."""
        return self.rows(0, self.n_frames)

    def column(self, name: str) -> np.ndarray:
        """One per-frame array of every frame (``valid``, ``confidence``, ``rotation`` ...), read alone."""
        from workbench.core.io import npz_rows

        return npz_rows(self.path, [name], 0, self.n_frames)[name]

    @property
    def trusted(self) -> np.ndarray:
        """(T,) bool, as :attr:`Performance.trusted`, from two columns."""
        conf = self.column("confidence") if "confidence" in self._per_frame else None
        valid = self.column("valid").astype(bool)
        return _trusted(valid, valid.astype(np.float64) if conf is None else conf,
                        float(self.meta.get("confidence_threshold", LOW_CONFIDENCE)))


def load_performance(path: str | os.PathLike, *, model_checksum: str | None = None) -> Performance:
    """Read a Performance file, checking its format version (and model checksum if given).

    Raises
    ------
    InputFileError
        Not an ``.npz`` Performance file, or arrays missing.
    FormatVersionError
        Another format version, or fitted with another model.
    """
    return PerformanceFile(path, model_checksum=model_checksum).read()


def join_performances(parts: list, output: str | os.PathLike, meta: dict) -> None:
    """Write the Performance of consecutive row files ``parts`` (each a Performance file of the next rows of
    one fit) to ``output`` atomically, in memory of a few megabytes however long the fit.

    The arrays of the whole video (identity, meshes, camera) and the meta are the first part's, with the
    entries of ``meta`` put over it (the whole video's ``reasons``, its ``footage``...); the per-frame
    arrays are copied part by part (:func:`~workbench.core.io.write_npz_joined`).
    """
    from workbench.core.io import write_npz_joined

    first = PerformanceFile(parts[0])
    meta = {**first.meta, **meta, "format": FORMAT, "version": FORMAT_VERSION, "software": __version__}
    with atomic_path(output, suffix=".npz") as tmp:
        write_npz_joined(tmp, [str(p) for p in parts], first._per_frame,
                         dict(first._fixed, meta=np.array(json.dumps(meta))))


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
    first = perf.first_frame
    if first + perf.n_frames > src.frame_count:
        raise InputFileError(src.path, f"has {src.frame_count} frames but the Performance covers frames "
                                       f"{first}-{first + perf.n_frames - 1}")
    return first
