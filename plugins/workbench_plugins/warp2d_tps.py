"""A second 2D baseline: the face warped by a thin-plate spline (Bookstein 1989), landmarks to edited landmarks.

``2d-tps`` (:class:`TPSWarp2D`), entry-point group ``workbench.warpers_2d``
    the smoothest (least bending energy) map that moves every control point
    exactly onto its target. Control points are those of the ``2d-mls``
    baseline (:meth:`workbench_plugins.warp2d.MLSWarp2D.control_points`): the
    landmarks, moved to the edited landmarks, and a fixed ring around the
    face, so the two baselines differ only in how they interpolate between
    control points. MLS with ``alpha = 1`` bends sharply next to each control
    point; the spline spreads the same edit more evenly.

This module is also the worked example of docs/plugins.md: one class with a
``name`` and ``warp(frame, src_landmarks, dst_landmarks)``, one factory, one
line in ``setup.cfg``.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.interpolate import RBFInterpolator

from workbench.render.mls import grid_nodes, remap, upsample
from workbench_plugins.warp2d import MLSWarp2D


class TPSWarp2D:
    """Thin-plate-spline face warp, a :class:`workbench.render.video_render.Warper2D`.

    Parameters
    ----------
    grid : int
        Node spacing (px) at which the spline is evaluated; between nodes the
        map is bilinear, except within ``grid`` px of each target, where every
        pixel is evaluated (:meth:`inverse_map`); 1 evaluates every pixel.
    ring_scale, ring_points : float, int
        The fixed ring, as in ``2d-mls``: the landmarks' box grown
        ``ring_scale`` times, ``ring_points`` points on it. Only the ring's
        box is warped; the rest of the frame is untouched.
    smoothing : float
        0 interpolates the control points exactly; larger values trade
        exactness for a smoother map (``scipy.interpolate.RBFInterpolator``).
    """

    name = "2d-tps"

    def __init__(self, *, grid: int = 4, ring_scale: float = 1.6, ring_points: int = 16, smoothing: float = 0.0):
        self.grid, self.smoothing = int(grid), float(smoothing)
        self._controls = MLSWarp2D(ring_scale=ring_scale, ring_points=ring_points)

    def control_points(self, src_landmarks: np.ndarray, dst_landmarks: np.ndarray,
                       anchors: np.ndarray | None = None) -> tuple:
        """(p, q, box): the control points in the frame, where they go, and the warped box (as ``2d-mls``)."""
        return self._controls.control_points(src_landmarks, dst_landmarks, anchors)

    def inverse_map(self, p: np.ndarray, q: np.ndarray, region: tuple) -> tuple:
        """``cv2.remap`` maps (h, w) float32 of ``region`` (x0, y0, x1, y1): the source pixel of each output pixel.

        The spline interpolates the backward displacement ``p - q`` at the
        targets ``q`` (an output pixel at ``q`` samples the frame at ``p``).
        It is evaluated on nodes ``grid`` px apart and upsampled bilinearly,
        except within ``grid`` px of a target, where it bends most (two
        nearby landmarks moved apart) and is evaluated at every pixel: the
        map is exact at the control points. A zero displacement gives the
        identity map exactly.
        """
        # Repeated targets would make the spline's system singular; the first of each wins.
        _, keep = np.unique(np.round(q, 6), axis=0, return_index=True)
        keep = np.sort(keep)
        spline = RBFInterpolator(q[keep], (p - q)[keep], kernel="thin_plate_spline", smoothing=self.smoothing)
        x0, y0, x1, y1 = region
        w, h = x1 - x0, y1 - y0
        offx, nx = grid_nodes(w, self.grid)
        offy, ny = grid_nodes(h, self.grid)
        X, Y = np.meshgrid(nx + x0, ny + y0)
        disp = spline(np.stack([X.ravel(), Y.ravel()], 1)).astype(np.float32).reshape(len(ny), len(nx), 2)
        d = np.array(upsample(disp, self.grid, offx, offy, w, h))
        if self.grid > 1:
            near = np.zeros((h, w), np.uint8)
            for x, y in np.rint(q - [x0, y0]).astype(int):
                cv2.rectangle(near, (x - self.grid, y - self.grid), (x + self.grid, y + self.grid), 1, -1)
            yy, xx = np.nonzero(near)
            d[yy, xx] = spline(np.stack([xx + x0, yy + y0], 1).astype(np.float64))
        return (d[..., 0] + np.arange(x0, x1, dtype=np.float32)[None, :],
                d[..., 1] + np.arange(y0, y1, dtype=np.float32)[:, None])

    def warp(self, frame: np.ndarray, src_landmarks: np.ndarray, dst_landmarks: np.ndarray, *,
             anchors: np.ndarray | None = None) -> np.ndarray:
        """The frame (h, w, 3) uint8 with its face warped so that ``src_landmarks`` land on ``dst_landmarks``.

        A new array; outside the ring's box (clipped to the frame) a bit-exact
        copy of ``frame``. Landmarks that are NaN in either array are left
        out; a frame without any finite landmark comes back unchanged.

        Parameters
        ----------
        frame : (h, w, 3) uint8
        src_landmarks, dst_landmarks : (n, 2) float
            Pixels (centres at integers); usually the 68 landmarks and their edit.
        anchors : (k, 2) float, optional
            More points that must stay where they are.
        """
        src = np.asarray(src_landmarks, np.float64).reshape(-1, 2)
        dst = np.asarray(dst_landmarks, np.float64).reshape(-1, 2)
        out = np.array(frame, copy=True)
        if not (np.isfinite(src).all(1) & np.isfinite(dst).all(1)).any():
            return out
        p, q, (bx0, by0, bx1, by1) = self.control_points(src, dst, anchors)
        h, w = frame.shape[:2]
        x0, y0 = max(int(np.floor(bx0)), 0), max(int(np.floor(by0)), 0)
        x1, y1 = min(int(np.ceil(bx1)) + 1, w), min(int(np.ceil(by1)) + 1, h)
        if x1 <= x0 or y1 <= y0:
            return out
        out[y0:y1, x0:x1] = remap(frame, *self.inverse_map(p, q, (x0, y0, x1, y1)))
        return out


def factory(**kwargs) -> TPSWarp2D:
    """Entry point ``workbench.warpers_2d``: ``2d-tps = workbench_plugins.warp2d_tps:factory``."""
    return TPSWarp2D(**kwargs)
