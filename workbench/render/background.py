"""Background control points and the MLS background warp (paper sec. 8, last paragraph).

When the edited face is larger or smaller than the original, the background
next to it has to follow the face boundary. The paper detects SIFT key points
in the first frame, tracks them with optical flow through the video, combines
the *static* ones (which did not move) and the *dynamic* ones (which did)
into per-frame control points, and warps the background by moving least
squares with those points pinned and the face boundary moved. Pinning the
static points at their first-frame position is what keeps static background
from shaking; tracking the dynamic ones keeps moving background (hair,
shoulders, people) consistent.

:class:`BackgroundAnchors` keeps the points (:class:`VideoAnchors` starts
them on a video's first frame and feeds them the face's hull each frame).
:func:`background_map` computes one frame's map, which
:meth:`workbench.render.compose.FaceRenderer.render` samples together with the
face's (its moving control points are pixels of the edited face's outlines);
:func:`warp_background` applies a map on its own. Coordinates are pixels with
pixel centres at integers (:mod:`workbench.core.camera`).
"""

from __future__ import annotations

import cv2
import numpy as np

from workbench.render.mls import grid_nodes, mls_displacement, upsample

_LK_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)


def _mask_bbox(mask: np.ndarray) -> tuple | None:
    """(x0, y0, x1, y1) exclusive bounds of a bool mask's True pixels, or None if empty."""
    rows = np.flatnonzero(mask.any(1))
    if not len(rows):
        return None
    cols = np.flatnonzero(mask[rows[0]:rows[-1] + 1].any(0))
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def face_hull_mask(uv: np.ndarray, shape: tuple) -> np.ndarray:
    """(h, w) bool: the convex hull of projected vertices (a cheap face mask for the background anchors).

    Parameters
    ----------
    uv : (N, 2) float
        Projected vertices (pixels).
    shape : tuple
        The frame's shape; its first two entries are used.
    """
    m = np.zeros(shape[:2], np.uint8)
    hull = cv2.convexHull(np.round(uv).astype(np.int32))
    cv2.fillConvexPoly(m, hull, 1)
    return m.astype(bool)


def distance_to_mask(points: np.ndarray, mask: np.ndarray, radius: float) -> np.ndarray:
    """Euclidean distance (n,) from each point's nearest pixel to the mask, capped at ``radius``.

    Parameters
    ----------
    points : (n, 2) float
        Pixel positions (x, y); each is rounded to its pixel.
    mask : (h, w) bool
    radius : float
        The cap, px.

    Returns
    -------
    (n,) float
        0 on the mask; else the distance to the nearest mask pixel, at most ``radius``: what
        ``cv2.distanceTransform`` (``DIST_L2``, precise) of the complement gives there.

    Notes
    -----
    The nearest mask pixel of a point off the mask is always on the mask's border (a step from it
    towards the point leaves the mask), so only the border pixels (``cv2.findContours``) are searched,
    with a k-d tree. A distance transform of the face's box took 15.6 ms a frame at 1080p; this
    takes 2.4 ms, with the same values (to 1e-5 px).
    """
    from scipy.spatial import cKDTree

    n = len(points)
    out = np.full(n, float(radius))
    box = _mask_bbox(mask)
    if box is None or not n:
        return out
    h, w = mask.shape
    ij = np.rint(points).astype(np.int64)
    on = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    inside = np.zeros(n, bool)
    inside[on] = mask[ij[on, 1], ij[on, 0]]
    out[inside] = 0.0
    x0, y0, x1, y1 = box
    near = ~inside & (ij[:, 0] > x0 - radius - 1) & (ij[:, 0] < x1 + radius) & \
        (ij[:, 1] > y0 - radius - 1) & (ij[:, 1] < y1 + radius)
    if near.any():
        # A zero frame round the box, so that border pixels at the box's edge are traced too.
        crop = cv2.copyMakeBorder(mask[y0:y1, x0:x1].astype(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
        contours = cv2.findContours(crop, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)[0]
        border = np.concatenate([c.reshape(-1, 2) for c in contours]) + [x0 - 1, y0 - 1]
        out[near] = np.minimum(cKDTree(border).query(ij[near])[0], radius)
    return out


class BackgroundAnchors:
    """SIFT key points of the background, tracked by pyramidal Lucas-Kanade and split static / dynamic.

    A point is detected (SIFT, outside the face mask grown by ``margin_px``)
    in a *reference* frame, the first frame for the initial points. In each
    :meth:`update`:

    * every point is tracked from the previous frame (LK);
    * a *static* point (one that has not moved since its reference frame) is
      also tracked directly from its reference frame, which cannot drift; it
      stays static while that position is within ``static_px`` (0.5 px) of
      where it was detected and both tracks agree within ``fb_max``; its
      anchor is then its reference position, bit for bit, so static
      background is pinned exactly where it was;
    * a *dynamic* point is validated by a forward-backward check
      (``|LK_back(LK_fwd(x)) - x| < fb_max``) and anchored at its tracked
      position; it becomes static again only when it is back within
      ``static_px / 2`` of its reference position (hysteresis, so that a
      point near the threshold does not flip every frame);
    * points that LK loses, that leave the frame or that come within
      ``margin_px / 2`` of the face mask are dropped, and when fewer than
      ``min_points`` remain, new SIFT points of the current frame (which is
      their reference frame) are added.

    Parameters
    ----------
    first_gray : (h, w) uint8
        The first frame, gray.
    face_mask : (h, w) bool
        Pixels of the face in that frame (no anchors there).
    max_points : int
        At most this many anchors (the strongest SIFT responses, spread out).
    margin_px : float, optional
        Minimum distance of a new anchor from the face mask. Default: 12 % of
        the face mask's larger side, at least 8 px (anchors have zero
        displacement, so one next to a moved face boundary would crush the
        background between them).
    min_distance : float, optional
        Minimum spacing of anchors; default ``max(6, min(h, w) / 60)`` px.
    static_px : float
        Movement since the reference frame under which a point is static.
    fb_max : float
        Forward-backward (dynamic) or reference-versus-previous (static)
        tracking disagreement, in px, above which a point is lost.
    min_points : int, optional
        Re-detect when fewer remain; default ``max_points // 2``.
    contrast_threshold : float
        SIFT's contrast threshold (OpenCV's default is 0.04; lower finds
        points on plain walls too).
    win_size, levels : int
        LK window (px) and pyramid levels.
    flow_scale, ref_scale : float, optional
        Scales of the images the tracks run on: ``flow_scale`` for the
        frame-to-frame tracks (previous to current and back), ``ref_scale``
        for the track from the reference frame, which decides whether a point
        is still static (its anchor is its detected position either way).
        OpenCV's Python binding rebuilds both image pyramids in every call
        (about 1.2 ms each at 720p), so large frames are tracked smaller, with
        the window and pyramid depth scaled to cover the same area. Defaults:
        both 0.5 from 720 lines, 1.0 below (at least 360 lines are left, which
        resolve the 0.5 px static threshold to a quarter of their pixel; both
        tracks then share the one resized frame). Halving only: ``cv2.resize``
        by exactly one half is cheap, while 0.75 at 720p cost more in resizing
        than it saved in tracking. 1.0: full resolution.
    detect_scale : float, optional
        Scale of the image SIFT detects new points on. OpenCV's SIFT doubles its input and builds a
        float pyramid over it: on a full 1080p frame one detection took 1.1 s and 490 MB, at 720p
        0.5 s and 220 MB (2-core AMD EPYC), a stall of a live stream and the peak of a render worker.
        Default: at most 360 lines (``360 / min(h, w)`` from 720 lines, 1.0 below), where it takes
        0.1-0.2 s and a ninth to a quarter of the memory. The points keep sub-pixel positions at full
        resolution, which LK then tracks at ``flow_scale``.

    Attributes
    ----------
    ids : (k,) int
        Stable identity of each current anchor.
    static : (k,) bool
        Whether each current anchor is static.
    reference : (k,) float
        Each anchor's position in its reference frame.
    frame : int
        Number of :meth:`update` calls so far.
    redetections : int
        How often new points were added after the first frame.
    """

    def __init__(self, first_gray: np.ndarray, face_mask: np.ndarray, *, max_points: int = 200,
                 margin_px: float | None = None, min_distance: float | None = None, static_px: float = 0.5,
                 fb_max: float = 0.5, min_points: int | None = None, contrast_threshold: float = 0.02,
                 win_size: int = 21, levels: int = 3, flow_scale: float | None = None,
                 ref_scale: float | None = None, detect_scale: float | None = None):
        first_gray = self._check(first_gray, face_mask)
        h, w = first_gray.shape
        self.shape = (h, w)
        self.flow_scale = float(flow_scale if flow_scale is not None else (0.5 if min(h, w) >= 720 else 1.0))
        self.ref_scale = float(ref_scale if ref_scale is not None else (0.5 if min(h, w) >= 720 else 1.0))
        self.detect_scale = float(detect_scale if detect_scale is not None
                                  else (360 / min(h, w) if min(h, w) >= 720 else 1.0))
        self.max_points = int(max_points)
        if margin_px is None:
            box = _mask_bbox(face_mask)
            side = 0 if box is None else max(box[2] - box[0], box[3] - box[1])
            margin_px = max(8.0, 0.12 * side)
        self.margin_px = float(margin_px)
        self.min_distance = float(max(6.0, min(h, w) / 60) if min_distance is None else min_distance)
        self.static_px, self.fb_max = float(static_px), float(fb_max)
        self.min_points = self.max_points // 2 if min_points is None else int(min_points)
        self._lk = dict(winSize=(int(win_size), int(win_size)), maxLevel=int(levels), criteria=_LK_CRITERIA)
        self._sift = cv2.SIFT_create(contrastThreshold=float(contrast_threshold))
        self._refs = {}  # generation -> reference gray frame
        self._next_id = 0
        self._gen = 0
        self.frame = 0
        self.redetections = 0
        self.ids = np.zeros(0, np.int64)
        self.static = np.zeros(0, bool)
        self.reference = np.zeros((0, 2), np.float32)
        self._pos = np.zeros((0, 2), np.float32)  # tracked position (LK estimate) in the current frame
        self._generation = np.zeros(0, np.int64)
        self._prev = self._scaled(first_gray, self.flow_scale)
        self._add(first_gray, face_mask)

    @staticmethod
    def _check(gray, face_mask) -> np.ndarray:
        gray = np.asarray(gray)
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError(f"expected a (h, w) uint8 gray frame, got {gray.shape} {gray.dtype}")
        if np.shape(face_mask) != gray.shape:
            raise ValueError(f"face mask {np.shape(face_mask)} does not match the frame {gray.shape}")
        return np.ascontiguousarray(gray)

    @property
    def anchors(self) -> np.ndarray:
        """(k, 2) float: the current control points (static ones at their reference position)."""
        return np.where(self.static[:, None], self.reference, self._pos).astype(np.float64)

    def __len__(self) -> int:
        return len(self.ids)

    # -- detection -----------------------------------------------------------------------------

    def _detect(self, gray: np.ndarray, face_mask: np.ndarray, existing: np.ndarray, room: int) -> np.ndarray:
        s = self.detect_scale
        if s != 1.0:  # margins and borders are in full-resolution pixels: scaled with the image
            gray = cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
            face_mask = cv2.resize(face_mask.astype(np.uint8), gray.shape[::-1], interpolation=cv2.INTER_NEAREST) > 0
        h, w = gray.shape
        allowed = np.ones((h, w), np.uint8)
        if face_mask.any():
            free = (~face_mask).astype(np.uint8)
            allowed = (cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
                       > self.margin_px * s).astype(np.uint8)
        b = max(2, int(np.ceil(max(4, self._lk["winSize"][0] // 4) * s)))
        allowed[:b], allowed[-b:], allowed[:, :b], allowed[:, -b:] = 0, 0, 0, 0
        kps = self._sift.detect(gray, allowed * 255)
        if not kps or room <= 0:
            return np.zeros((0, 2), np.float32)
        pts = (np.array([k.pt for k in kps], np.float32) + 0.5) / s - 0.5  # pixel centres at integers
        resp = np.array([k.response for k in kps])
        order = np.argsort(-resp, kind="stable")
        buf = np.empty((len(existing) + room, 2), np.float32)
        buf[:len(existing)] = existing
        n0 = n = len(existing)
        d2min = self.min_distance ** 2
        for i in order:
            x = pts[i]
            if n and (((buf[:n] - x) ** 2).sum(1) < d2min).any():
                continue
            buf[n] = x
            n += 1
            if n - n0 >= room:
                break
        return buf[n0:n].copy()

    def _add(self, gray: np.ndarray, face_mask: np.ndarray) -> None:
        new = self._detect(gray, face_mask, self._pos, self.max_points - len(self.ids))
        if not len(new):
            return
        g = self._gen
        self._gen += 1
        self._refs[g] = self._scaled(gray, self.ref_scale)
        k = len(new)
        self.ids = np.concatenate([self.ids, np.arange(self._next_id, self._next_id + k)])
        self._next_id += k
        self.static = np.concatenate([self.static, np.ones(k, bool)])
        self.reference = np.concatenate([self.reference, new])
        self._pos = np.concatenate([self._pos, new])
        self._generation = np.concatenate([self._generation, np.full(k, g)])

    # -- tracking ------------------------------------------------------------------------------

    @staticmethod
    def _scaled(gray: np.ndarray, scale: float) -> np.ndarray:
        """A copy of the frame at ``scale``."""
        if scale == 1.0:
            return gray.copy()
        return cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)

    def _lk_track(self, a: np.ndarray, b: np.ndarray, pts: np.ndarray, guess: np.ndarray, scale: float) -> tuple:
        """LK from image ``a`` to ``b``, both at ``scale``; full-resolution coordinates in and out."""
        if not len(pts):
            return pts.copy(), np.zeros(0, bool)
        # pixel centres at integers: x_scaled = (x + 0.5) s - 0.5
        def to(x):
            return ((x + 0.5) * scale - 0.5).astype(np.float32)

        win = max(int(round(self._lk["winSize"][0] * scale)) | 1, 9)
        levels = max(self._lk["maxLevel"] - int(round(-np.log2(scale))), 1)
        out, st, _ = cv2.calcOpticalFlowPyrLK(a, b, to(pts).reshape(-1, 1, 2), to(guess).reshape(-1, 1, 2).copy(),
                                              flags=cv2.OPTFLOW_USE_INITIAL_FLOW, winSize=(win, win),
                                              maxLevel=levels, criteria=self._lk["criteria"])
        return (out.reshape(-1, 2) + 0.5) / scale - 0.5, st.reshape(-1).astype(bool)

    def update(self, gray: np.ndarray, face_mask: np.ndarray) -> np.ndarray:
        """Track the points into the next frame and return its anchors (k, 2) float.

        Parameters
        ----------
        gray : (h, w) uint8
        face_mask : (h, w) bool
            The face in this frame.
        """
        gray = self._check(gray, face_mask)
        if gray.shape != self.shape:
            raise ValueError(f"frame {gray.shape} differs from the first frame {self.shape}")
        h, w = self.shape
        k = len(self.ids)
        pos = self._pos
        keep = np.zeros(k, bool)
        new_pos = pos.copy()
        new_static = self.static.copy()
        small = self._scaled(gray, self.flow_scale)
        if k:
            fwd, ok_f = self._lk_track(self._prev, small, pos, pos, self.flow_scale)
            cur_ref = small if self.ref_scale == self.flow_scale else self._scaled(gray, self.ref_scale)
            # static points: tracked directly from their reference frame, checked against fwd
            for g in np.unique(self._generation[self.static]):
                sel = np.flatnonzero(self.static & (self._generation == g))
                ref = self.reference[sel]
                r, ok_r = self._lk_track(self._refs[g], cur_ref, ref, ref, self.ref_scale)
                agree = ok_r & ok_f[sel] & (np.linalg.norm(r - fwd[sel], axis=1) < self.fb_max)
                still = agree & (np.linalg.norm(r - ref, axis=1) < self.static_px)
                keep[sel] = agree
                new_pos[sel] = r
                new_static[sel] = still
            # dynamic points: forward-backward check
            dyn = np.flatnonzero(~self.static & ok_f)
            if len(dyn):
                back, ok_b = self._lk_track(small, self._prev, fwd[dyn], pos[dyn], self.flow_scale)
                good = ok_b & (np.linalg.norm(back - pos[dyn], axis=1) < self.fb_max)
                keep[dyn] = good
                new_pos[dyn] = fwd[dyn]
                moved = np.linalg.norm(fwd[dyn] - self.reference[dyn], axis=1)
                new_static[dyn] = good & (moved < 0.5 * self.static_px)
            x, y = new_pos[:, 0], new_pos[:, 1]
            keep &= np.isfinite(new_pos).all(1) & (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
            if keep.any():
                near = distance_to_mask(new_pos[keep], face_mask, self.margin_px) < 0.5 * self.margin_px
                idx = np.flatnonzero(keep)
                keep[idx[near]] = False
        self.ids, self.static, self.reference = self.ids[keep], new_static[keep], self.reference[keep]
        self._pos, self._generation = new_pos[keep], self._generation[keep]
        for g in list(self._refs):
            if not (self._generation == g).any():
                del self._refs[g]
        self._prev = small
        self.frame += 1
        if len(self.ids) < self.min_points:
            n = len(self.ids)
            self._add(gray, face_mask)
            self.redetections += len(self.ids) > n
        return self.anchors


def frame_border_points(width: int, height: int, per_side: int) -> np.ndarray:
    """(4 per_side, 2) points evenly spaced along the frame's outermost pixels, corners included."""
    if per_side <= 0:
        return np.zeros((0, 2))
    s = np.arange(per_side) / per_side
    W, H = width - 1.0, height - 1.0
    return np.concatenate([np.stack([s * W, 0 * s], 1), np.stack([W + 0 * s, s * H], 1),
                           np.stack([(1 - s) * W, H + 0 * s], 1), np.stack([0 * s, (1 - s) * H], 1)])


def background_map(shape: tuple, anchors: np.ndarray, boundary_src: np.ndarray, boundary_dst: np.ndarray,
                   keep_mask: np.ndarray | None, *, min_shift: float = 0.25, grid: int | None = None,
                   alpha: float = 1.0, border: int = 16, falloff: float | None = 0.6) -> tuple | None:
    """The backward map of the MLS background warp moving the face boundary ``boundary_src`` to ``boundary_dst``.

    The MLS deformation (affine, :mod:`workbench.render.mls`) has the
    anchors as control points that stay where they are and the boundary
    points as control points that move; ``border`` fixed points per side of
    the frame are added to the anchors. (Affine MLS extrapolates the
    face's stretch beyond the outermost anchors: on d18, whose plain wall
    has no SIFT points, a face 4 % wider moves the frame's edge by up to
    3.2 px without them, 1.3 px with 16 per side; ``border=0`` gives the
    paper's control points alone.) Its backward map (the MLS from the
    targets to the sources) is first evaluated on a coarse grid over the
    whole frame, one node every ``grid`` px; the warped rectangle is the
    box of the nodes displaced by more than ``min_shift`` px, grown by one
    node (bilinear interpolation between nodes at most ``min_shift`` apart
    stays at most ``min_shift``, so no pixel outside the box moves by more).

    Parameters
    ----------
    shape : tuple
        The frame's ``(h, w, ...)``.
    anchors : (k, 2) float
        Background control points (:meth:`BackgroundAnchors.update`).
    boundary_src, boundary_dst : (m, 2) float
        Face-boundary points in the original frame and where the edited face puts them.
    keep_mask : (h, w) bool or None
        Pixels that will show the re-rendered face: nodes whose neighbours all lie in it are
        not evaluated (their map values are not used).
    min_shift : float
        Displacement (px) below which the background is left as it is.
    grid : int, optional
        Node spacing (px) of the coarse evaluation. Default: 8 px per 720 lines of the frame, at
        least 8 (12 at 1080p), so that the nodes are as dense relative to the face at every size.
    alpha : float
        MLS weight falloff.
    border : int
        Fixed control points per side of the frame (0: none).
    falloff : float or None
        The displacement is faded to zero (smoothstep) over this many face sizes outside the
        boundary's outline (face size: the larger side of the boundary's box). Far background then
        never moves, whatever the anchors, and the warped rectangle stays near the face (on a plain
        wall without anchors it would otherwise span the frame). None: no fading.

    Returns
    -------
    (map, region) or None
        ``map`` (y1 - y0, x1 - x0, 2) float32: the source pixel of every pixel of ``region``
        ``(x0, y0, x1, y1)`` (``x0 <= x < x1``, ``y0 <= y < y1``), for ``cv2.remap``; None when
        nothing moves.
    """
    h, w = shape[:2]
    if keep_mask is not None and np.shape(keep_mask) != (h, w):
        raise ValueError(f"keep mask {np.shape(keep_mask)} does not match the frame {(h, w)}")
    anchors = np.asarray(anchors, np.float64).reshape(-1, 2)
    src = np.asarray(boundary_src, np.float64).reshape(-1, 2)
    dst = np.asarray(boundary_dst, np.float64).reshape(-1, 2)
    if src.shape != dst.shape:
        raise ValueError(f"boundary_src {src.shape} and boundary_dst {dst.shape} differ in shape")
    fixed = np.concatenate([anchors, frame_border_points(w, h, int(border))])
    p = np.concatenate([fixed, src])
    q = np.concatenate([fixed, dst])
    grid = max(int(grid if grid is not None else max(8, round(8 * h / 720))), 1)
    offx, nx = grid_nodes(w, grid)
    offy, ny = grid_nodes(h, grid)
    X, Y = np.meshgrid(nx, ny)
    fade = np.ones((len(ny), len(nx)))
    if falloff is not None and len(src) >= 3:
        # Distance of each node to the boundary's outline, on the coarse grid (a tiny distance transform).
        hull = cv2.convexHull(((src - [offx, offy]) / grid).astype(np.float32))
        outside = np.ones((len(ny), len(nx)), np.uint8)
        cv2.fillConvexPoly(outside, np.round(hull).astype(np.int32), 0)
        dist = cv2.distanceTransform(outside, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * grid
        radius = max(float(falloff) * float(np.ptp(src, axis=0).max()), grid)
        x = np.clip(1.0 - dist / radius, 0.0, 1.0)
        fade = x * x * (3 - 2 * x)
    # The MLS only where the fade leaves something to move, and not deep inside the kept face: a node
    # whose 3x3 neighbour nodes all lie in the keep mask only feeds pixels inside it.
    disp = np.zeros((len(ny), len(nx), 2))
    live = fade > 0
    if keep_mask is not None:
        ix = np.clip(np.rint(nx).astype(np.int64), 0, w - 1)
        iy = np.clip(np.rint(ny).astype(np.int64), 0, h - 1)
        inside = np.asarray(keep_mask, bool)[np.ix_(iy, ix)].astype(np.uint8)
        live &= ~cv2.erode(inside, np.ones((3, 3), np.uint8), borderValue=0).astype(bool)
    if live.any():
        disp[live] = mls_displacement(np.stack([X[live], Y[live]], 1), q, p, alpha) * fade[live][:, None]
    moved = np.hypot(disp[..., 0], disp[..., 1]) > min_shift
    if not moved.any():
        return None
    rows, cols = np.flatnonzero(moved.any(1)), np.flatnonzero(moved.any(0))
    jy0, jy1 = max(rows[0] - 1, 0), min(rows[-1] + 1, len(ny) - 1)
    jx0, jx1 = max(cols[0] - 1, 0), min(cols[-1] + 1, len(nx) - 1)
    x0, x1 = max(int(np.ceil(nx[jx0])), 0), min(int(np.floor(nx[jx1])), w - 1) + 1
    y0, y1 = max(int(np.ceil(ny[jy0])), 0), min(int(np.floor(ny[jy1])), h - 1) + 1
    # The nodes' source positions (node + displacement) upsampled bilinearly are the per-pixel map itself
    # (bilinear interpolation reproduces the identity exactly): one two-channel map, no per-pixel sums.
    sel = (slice(jy0, jy1 + 1), slice(jx0, jx1 + 1))
    A = np.ascontiguousarray(np.stack([X[sel], Y[sel]], axis=2) + disp[sel], dtype=np.float32)
    m = np.ascontiguousarray(upsample(A, grid, x0 - jx0 * grid + offx, y0 - jy0 * grid + offy, x1 - x0, y1 - y0))
    return m, (x0, y0, x1, y1)


def warp_background(frame: np.ndarray, anchors: np.ndarray, boundary_src: np.ndarray, boundary_dst: np.ndarray,
                    keep_mask: np.ndarray | None, **options) -> tuple:
    """Warp the background so that the face boundary moves from ``boundary_src`` to ``boundary_dst``.

    :func:`background_map` applied to the frame (see it for the parameters and ``options``); the
    ``keep_mask`` pixels are then copied from ``frame`` untouched.

    Returns
    -------
    out : (h, w, 3) uint8
        A new frame; bit-exact copy of ``frame`` outside ``region`` and inside ``keep_mask``.
    region : (x0, y0, x1, y1) int or None
        The warped pixels ``x0 <= x < x1``, ``y0 <= y < y1``; None when nothing moves.
    """
    frame = np.asarray(frame)
    res = background_map(frame.shape, anchors, boundary_src, boundary_dst, keep_mask, **options)
    out = frame.copy()
    if res is None:
        return out, None
    m, (x0, y0, x1, y1) = res
    warped = cv2.remap(frame, m, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    if keep_mask is not None:  # the re-rendered face's pixels back from the frame, in place
        keep = np.asarray(keep_mask, bool)[y0:y1, x0:x1]
        cv2.copyTo(frame[y0:y1, x0:x1], keep.view(np.uint8), warped)
    out[y0:y1, x0:x1] = warped
    return out, (x0, y0, x1, y1)


class VideoAnchors:
    """The background anchors of one video, frame by frame: :class:`BackgroundAnchors` started lazily.

    Parameters
    ----------
    **options
        Passed to :class:`BackgroundAnchors` when the first frame comes.

    Attributes
    ----------
    tracker : BackgroundAnchors or None
        None until the first :meth:`update`.
    """

    def __init__(self, **options):
        self.tracker = None
        self._options = options

    def update(self, frame: np.ndarray, uv: np.ndarray | None) -> np.ndarray:
        """The anchors (k, 2) float of the next frame.

        Parameters
        ----------
        frame : (h, w, 3) uint8 BGR or (h, w) uint8 gray
        uv : (N, 2) float or None
            The face's projected vertices in this frame (no anchors in their
            convex hull); None: the frame has no face.
        """
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
        face = np.zeros(gray.shape, bool) if uv is None else face_hull_mask(uv, gray.shape)
        if self.tracker is None:
            self.tracker = BackgroundAnchors(gray, face, **self._options)
        return self.tracker.update(gray, face)
