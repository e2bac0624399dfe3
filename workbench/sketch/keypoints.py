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


def resample_sizes(points: np.ndarray, sizes) -> dict:
    """Resample a polyline (m, 2) by arc length to each of ``sizes`` points at once.

    Repeated points are dropped first; the first and last points are kept.

    Returns
    -------
    dict
        n -> (n, 2) float.
    """
    p = np.asarray(points, dtype=np.float64)
    seg = np.sqrt(np.sum(np.diff(p, axis=0) ** 2, axis=1))
    moving = seg > 0
    if not moving.any():
        return {n: np.repeat(p[:1], n, axis=0) for n in sizes}
    keep = np.concatenate(([True], moving))
    p = p[keep]
    arc = np.concatenate(([0.0], np.cumsum(seg[moving])))
    sizes = list(sizes)
    at = np.concatenate([np.linspace(0.0, arc[-1], n) for n in sizes])
    x, y = np.interp(at, arc, p[:, 0]), np.interp(at, arc, p[:, 1])
    out, start = {}, 0
    for n in sizes:
        out[n] = np.stack([x[start:start + n], y[start:start + n]], axis=1)
        start += n
    return out


def resample(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points equally spaced by arc length along a polyline (m, 2) -> (n, 2).

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.sketch import resample
    >>> resample(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]), 5)  # an L, 20 long
    array([[ 0.,  0.],
           [ 5.,  0.],
           [10.,  0.],
           [10.,  5.],
           [10., 10.]])
    """
    return resample_sizes(points, (n,))[n]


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
