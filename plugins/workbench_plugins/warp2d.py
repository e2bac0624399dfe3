"""The paper's 2D baseline (sec. 9.3): the face deformed in 2D by MLS, landmarks to edited landmarks.

``2d-mls`` (:class:`MLSWarp2D`)
    affine moving least squares (Schaefer et al. 2006) with the 68 detected
    landmarks as control points moved to the edited landmarks, a ring of
    fixed points around the face (its box grown 1.6 times, 16 points) and
    optionally background anchors, which stay where they are. Only the
    ring's box is warped; the rest of the frame is untouched.

:func:`workbench.render.propagate.propagate_edit` carries an edit made on
frame t0 to any frame t, so that the baseline renders every frame.
"""

from __future__ import annotations

import numpy as np

from workbench.render.mls import warp_region
from workbench.render.propagate import propagate_edit, similarity_transform  # noqa: F401  (re-exported: their home before workbench.render.propagate)


def face_ring(landmarks: np.ndarray, *, scale: float = 1.6, count: int = 16) -> tuple:
    """Fixed points on the face box grown ``scale`` times about its centre, and that box.

    Returns
    -------
    ring : (count, 2) float
        Evenly spaced along the box's perimeter, starting at its top-left corner
        (with ``count`` a multiple of 4 the corners are included).
    box : (x0, y0, x1, y1) float
    """
    L = np.asarray(landmarks, np.float64)
    L = L[np.isfinite(L).all(1)]
    lo, hi = L.min(0), L.max(0)
    c, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, 1.0) * scale
    x0, y0 = c - half
    x1, y1 = c + half
    sw, sh = x1 - x0, y1 - y0
    s = np.arange(count) * (2 * (sw + sh) / count)  # arc length from the top-left corner, clockwise
    pts = np.empty((count, 2))
    for i, a in enumerate(s):
        if a < sw:
            pts[i] = x0 + a, y0
        elif a < sw + sh:
            pts[i] = x1, y0 + (a - sw)
        elif a < 2 * sw + sh:
            pts[i] = x1 - (a - sw - sh), y1
        else:
            pts[i] = x0, y1 - (a - 2 * sw - sh)
    return pts, (x0, y0, x1, y1)


class MLSWarp2D:
    """2D MLS face warp, the baseline of the paper's sec. 9.3.

    Parameters
    ----------
    alpha : float
        MLS weight falloff (1: Schaefer et al.'s choice).
    grid : int
        Node spacing (px) of the backward map (bilinearly upsampled). 4, not
        the background's 8: the landmark field is steep (moved and fixed
        control points a few px apart), and its interpolation error at grid 8
        reaches 1.5 px next to moved landmarks (p99 0.36 px) against 0.7 px
        (p99 0.1 px) at grid 4 (``tests/test_mls.py``).
    ring_scale : float
        The fixed ring is the landmarks' box (of the original and the edited
        landmarks together) grown this many times about its centre.
    ring_points : int
    kind : {"affine", "similarity", "rigid"}
    """

    name = "2d-mls"

    def __init__(self, *, alpha: float = 1.0, grid: int = 4, ring_scale: float = 1.6, ring_points: int = 16,
                 kind: str = "affine"):
        self.alpha, self.grid, self.kind = float(alpha), int(grid), kind
        self.ring_scale, self.ring_points = float(ring_scale), int(ring_points)

    def control_points(self, src_landmarks: np.ndarray, dst_landmarks: np.ndarray,
                       anchors: np.ndarray | None = None) -> tuple:
        """(p, q, box): the MLS control points, their targets and the ring's box (float)."""
        src = np.asarray(src_landmarks, np.float64).reshape(-1, 2)
        dst = np.asarray(dst_landmarks, np.float64).reshape(-1, 2)
        if src.shape != dst.shape:
            raise ValueError(f"src {src.shape} and dst {dst.shape} landmarks differ in shape")
        ok = np.isfinite(src).all(1) & np.isfinite(dst).all(1)
        src, dst = src[ok], dst[ok]
        if not len(src):
            raise ValueError("no finite landmarks")
        ring, box = face_ring(np.concatenate([src, dst]), scale=self.ring_scale, count=self.ring_points)
        fixed = [ring]
        if anchors is not None and len(anchors):
            fixed.append(np.asarray(anchors, np.float64).reshape(-1, 2))
        fixed = np.concatenate(fixed)
        return np.concatenate([src, fixed]), np.concatenate([dst, fixed]), box

    def warp(self, frame: np.ndarray, src_landmarks: np.ndarray, dst_landmarks: np.ndarray, *,
             anchors: np.ndarray | None = None) -> np.ndarray:
        """The frame with its face warped so that ``src_landmarks`` (68, 2) land on ``dst_landmarks``.

        A new array; outside the ring's box (clipped to the frame) it is a
        bit-exact copy of ``frame``. A frame without finite landmarks comes
        back unchanged (copied).
        """
        src = np.asarray(src_landmarks, np.float64)
        dst = np.asarray(dst_landmarks, np.float64)
        if not (np.isfinite(src).all(-1) & np.isfinite(dst).all(-1)).any():
            return np.array(frame, copy=True)
        p, q, (x0, y0, x1, y1) = self.control_points(src, dst, anchors)
        h, w = frame.shape[:2]
        region = (max(int(np.floor(x0)), 0), max(int(np.floor(y0)), 0),
                  min(int(np.ceil(x1)) + 1, w), min(int(np.ceil(y1)) + 1, h))
        if region[2] <= region[0] or region[3] <= region[1]:
            return np.array(frame, copy=True)
        return warp_region(frame, p, q, region, alpha=self.alpha, grid=self.grid, kind=self.kind)


def factory(**kwargs) -> MLSWarp2D:
    """Entry point ``workbench.warpers_2d``: ``2d-mls = workbench_plugins.warp2d:factory``."""
    return MLSWarp2D(**kwargs)
