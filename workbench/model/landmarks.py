"""The iBUG-68 landmark scheme: index sets used across stages.

Indices are 0-based. "Right" is the subject's right (the image's left).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_LANDMARKS = 68
JAW = np.arange(0, 17)
#: The sliding jaw-contour points on the subject's right (image left) and left.
JAW_RIGHT = np.arange(0, 8)
JAW_LEFT = np.arange(9, 17)
CHIN = 8
RIGHT_EYEBROW = np.arange(17, 22)
LEFT_EYEBROW = np.arange(22, 27)
NOSE = np.arange(27, 36)
RIGHT_EYE = np.arange(36, 42)
LEFT_EYE = np.arange(42, 48)
OUTER_LIP = np.arange(48, 60)
INNER_LIP = np.arange(60, 68)
#: Outer eye corners, whose distance normalises landmark errors.
RIGHT_EYE_OUTER, LEFT_EYE_OUTER = 36, 45


def interocular(landmarks: np.ndarray) -> np.ndarray:
    """Outer-eye-corner distance of (..., 68, 2) landmarks, shape (...)."""
    return np.linalg.norm(landmarks[..., LEFT_EYE_OUTER, :] - landmarks[..., RIGHT_EYE_OUTER, :], axis=-1)


def normalised_error(pred: np.ndarray, ref: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Mean point-to-point error over ``points`` divided by the outer-eye-corner distance.

    Parameters
    ----------
    pred, ref : (..., 68, 2) float
    points : (P,) int

    Returns
    -------
    (...) float
        NaN where either input is NaN.
    """
    d = np.linalg.norm(pred[..., points, :] - ref[..., points, :], axis=-1).mean(axis=-1)
    return d / interocular(ref)


def read_pts(path) -> np.ndarray:
    """Points of an iBUG ``.pts`` file, (n, 2) float, moved to pixel centres at integers.

    The format: a ``version:`` / ``n_points:`` header, ``{``, one ``x y`` line
    per point, ``}``; its origin is the top-left pixel's corner, so 0.5 px
    is subtracted.
    """
    from pathlib import Path

    text = Path(path).read_text()
    body = text[text.index("{") + 1: text.index("}")]
    return np.array(body.split(), dtype=np.float64).reshape(-1, 2) - 0.5


GROUPS_FILE = "landmark_groups.json"


@dataclass(frozen=True)
class LandmarkGroups:
    """Named landmark groups and the related pairs (data: ``model/data/landmark_groups.json``).

    Attributes
    ----------
    names : tuple of str
        Group names in file order (the HMM's hidden states).
    indices : tuple of (n_g,) int arrays
        Landmarks of each group, in drawing order.
    related : frozenset of frozenset
        Unordered pairs of related group names.
    """

    names: tuple
    indices: tuple
    related: frozenset

    def index(self, name: str) -> int:
        return self.names.index(name)

    def __len__(self) -> int:
        return len(self.names)

    def is_related(self, a: str, b: str) -> bool:
        return frozenset((a, b)) in self.related


def load_groups(path=None) -> LandmarkGroups:
    """Read a landmark-group file (default: the package's iBUG-68 groups).

    Raises
    ------
    InputFileError
        Not valid JSON, wrong version, unknown group in ``related``, index out of 0..67.
    """
    from pathlib import Path

    from workbench.core.errors import InputFileError
    from workbench.core.io import read_json

    path = Path(path) if path is not None else Path(__file__).with_name("data") / GROUPS_FILE
    doc = read_json(path, "not a landmark-group JSON file")
    if doc.get("version") != 1:
        raise InputFileError(path, f"landmark-group file version {doc.get('version')!r} is not supported (1)")
    groups = doc.get("groups", {})
    names = tuple(groups)
    indices = tuple(np.asarray(groups[n], dtype=np.int64) for n in names)
    for n, idx in zip(names, indices):
        if idx.size < 2 or idx.min() < 0 or idx.max() >= N_LANDMARKS:
            raise InputFileError(path, f"group {n!r} needs >= 2 landmark indices in 0..67")
    related = []
    for pair in doc.get("related", []):
        if len(pair) != 2 or not set(pair) <= set(names):
            raise InputFileError(path, f"related pair {pair!r} names an unknown group")
        related.append(frozenset(pair))
    return LandmarkGroups(names, indices, frozenset(related))


def outline_jaw_landmarks(uv: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jaw landmarks 0-16 on the projected face outline, as an annotator places them (the synthetic
    truth of :mod:`workbench.evaluate.synth` and the matchers' training faces).

    Parameters
    ----------
    uv : (N, 2) float
        Projected vertices of the whole mesh (pixels).
    L : (68,) int
        Vertex of the fixed landmarks (uses the chin 8 and eye corners 36, 45).

    Returns
    -------
    points : (17, 2) float
        Jaw points; point 8 is the chin vertex's projection.
    vertices : (17,) int
        Nearest mesh vertex of each point (the chin's own vertex for 8).
    """
    import cv2

    uv = np.asarray(uv, dtype=np.float64)[:, :2]
    hull = cv2.convexHull(uv.astype(np.float32), clockwise=False, returnPoints=False).ravel()
    hp = uv[hull]
    chin = uv[L[CHIN]]
    start = int(np.argmin(np.linalg.norm(hp - chin, axis=1)))
    points = np.empty((17, 2))
    points[CHIN] = chin
    for eye, lms in ((RIGHT_EYE_OUTER, JAW_RIGHT), (LEFT_EYE_OUTER, JAW_LEFT[::-1])):
        eye_uv = uv[L[eye]]
        # Walk the hull from the chin towards this eye's side, up to the eye corners' height.
        towards = np.sign(hp[(start + 1) % len(hp), 0] - hp[start, 0]) == np.sign(eye_uv[0] - chin[0])
        step = 1 if towards else -1
        path = [chin]
        k = start
        for _ in range(len(hp)):
            k = (k + step) % len(hp)
            q = hp[k]
            if q[1] <= eye_uv[1]:  # crossed the eye height (image y grows downwards)
                a = path[-1]
                path.append(a + (a[1] - eye_uv[1]) / max(a[1] - q[1], 1e-9) * (q - a))
                break
            path.append(q)
        path = np.array(path[::-1])  # eye height -> chin
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        at = arc[-1] * np.arange(8) / 8.0
        points[lms] = np.column_stack([np.interp(at, arc, path[:, 0]), np.interp(at, arc, path[:, 1])])
    nearest = np.argmin(np.linalg.norm(uv[None, :, :] - points[:, None, :], axis=2), axis=1)
    nearest[CHIN] = L[CHIN]
    return points, nearest
