"""The iBUG-68 landmark scheme: index sets used across stages.

Indices are 0-based. "Right" is the subject's right (the image's left).
"""

from __future__ import annotations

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
