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
