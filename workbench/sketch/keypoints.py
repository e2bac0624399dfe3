"""Key points of strokes and groups, in face-normalised coordinates, and the distance d(S, G).

Coordinates are normalised by the face: origin at the midpoint of the outer
eye corners (landmarks 36, 45), unit = their distance. So sigma and the
deformation weight mean the same on every video and resolution.
"""

from __future__ import annotations

import numpy as np

from workbench.model.landmarks import LEFT_EYE_OUTER, RIGHT_EYE_OUTER


def face_frame(landmarks: np.ndarray) -> tuple[np.ndarray, float]:
    """Origin (2,) and scale (pixels per unit) of the face-normalised frame of (68, 2) landmarks."""
    a, b = landmarks[RIGHT_EYE_OUTER], landmarks[LEFT_EYE_OUTER]
    return 0.5 * (a + b), float(np.linalg.norm(b - a))


def normalise(points: np.ndarray, origin: np.ndarray, scale: float) -> np.ndarray:
    """Pixels -> face units, (..., 2)."""
    return (np.asarray(points, dtype=np.float64) - origin) / scale


def denormalise(points: np.ndarray, origin: np.ndarray, scale: float) -> np.ndarray:
    """Face units -> pixels, (..., 2)."""
    return np.asarray(points) * scale + origin


def resample(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points equally spaced by arc length along a polyline (m, 2) -> (n, 2).

    Repeated points are dropped first; the first and last points are kept.
    """
    p = np.asarray(points, dtype=np.float64)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    keep = np.r_[True, seg > 0]
    p, seg = p[keep], seg[seg > 0]
    if len(p) == 1:
        return np.repeat(p, n, axis=0)
    arc = np.r_[0.0, np.cumsum(seg)]
    at = np.linspace(0.0, arc[-1], n)
    return np.column_stack([np.interp(at, arc, p[:, 0]), np.interp(at, arc, p[:, 1])])


def stroke_distance(stroke: np.ndarray, group: np.ndarray) -> tuple[float, bool, np.ndarray]:
    """d(S, G): mean distance of corresponding key points, the better of both stroke directions.

    Parameters
    ----------
    stroke : (m, 2) float
        Stroke polyline (face units).
    group : (n, 2) float
        The group's landmarks in drawing order (face units).

    Returns
    -------
    distance : float
    reversed : bool
        True when the stroke runs against the group's order.
    keypoints : (n, 2) float
        The stroke's key points in the group's order.
    """
    k = resample(stroke, len(group))
    d_fwd = np.linalg.norm(k - group, axis=1).mean()
    d_rev = np.linalg.norm(k[::-1] - group, axis=1).mean()
    if d_rev < d_fwd:
        return float(d_rev), True, k[::-1]
    return float(d_fwd), False, k
