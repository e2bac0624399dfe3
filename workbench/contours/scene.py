"""The :class:`Scene`, a mesh seen by a camera, and the hidden-line removal of the contour drawing (paper sec. 7).

A :class:`Scene` computes once what every line kind needs: projections,
vertex and face normals, the rendered mask and background, principal
curvatures (for the suggestive contours of DeCarlo et al. 2003), the
mesh's patches, and the hidden-line test of surface points;
:func:`split_hidden` cuts a polyline into its visible pieces.

Hidden-line removal
-------------------
All lines are sampled at least every ``step_px`` (2) pixels and a point is
kept when it lies inside the image and is not behind the rendered mesh: no
triangle outside the point's own surface patch (the triangles with a vertex
equal or adjacent to a vertex of the point's triangle) covers the point's
exact image position at a depth nearer than the point's by more than
``depth_tol`` (0.2 %) of the mesh's bounding-box diagonal. Polylines are
split where they become hidden (a closed line cut open keeps its two
visible ends as one piece).

Two implementations (``Scene(visibility=...)``):

``"ray"`` (default)
    The depth test is exact at the point: the triangles are binned on an
    8-px grid of the image and those containing the point give their
    perspective-correct depth there, what the z-buffer of
    :func:`workbench.render.raster.rasterize` holds at a pixel centred on the
    point, without the layer of the patch (which the contour lies on).
``"zbuffer"``
    The z-buffer of the rasterized mesh, read at the pixel nearest the point
    and, for occluding contours, at the pixels 1 and 2 px on the contour's
    front side (opposite the projected normal); a sample passes when it is
    empty, not nearer than the point by more than the tolerance, or shows a
    triangle of the point's patch. Pixel sampling is unreliable where the
    surface is nearly parallel to the view, i.e. along every occluding
    contour: at the sides of the SFM face the surface one pixel inside the
    contour is 10-25 mm nearer than the contour and several rings of
    triangles away, so visible stretches of contour and boundary are lost
    (gaps in the outline). Kept for comparison.

The rendered mask (z-buffer coverage) defines the silhouette in both.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from workbench.contours.occlusion import GRID_CELL, bin_triangles, nearest_occluder_depth
from workbench.contours.polyline import MIN_LENGTH_FRACTION, Polyline, flag_runs, merge_wrap
from workbench.core.cache import digest, per_mesh
from workbench.core.camera import Camera, normalize
from workbench.render.raster import Raster, rasterize


def _principal_curvature(V: np.ndarray, F: np.ndarray, radius: int, digests: tuple | None = None) -> tuple:
    """``(k1, k2, d1)`` of a mesh (see :attr:`Scene.curvature`), cached (:func:`workbench.core.cache.per_mesh`)."""
    import igl

    def compute():
        out = igl.principal_curvature(V, F, radius=radius)
        d1, _d2, k1, k2 = (np.asarray(x, dtype=np.float64) for x in out[:4])
        k1, k2 = k1.copy(), k2.copy()
        bad = np.asarray(out[4], dtype=np.int64) if len(out) > 4 else np.zeros(0, np.int64)
        if bad.size:
            k1[bad] = np.nan
            k2[bad] = np.nan
        return k1, k2, d1

    return per_mesh(f"curvature{int(radius)}", digests or (digest(V), digest(F)), compute)


def _near_keys(F: np.ndarray, n: int, key: str) -> np.ndarray:
    """Sorted keys ``a * n + b`` of vertex pairs that are equal or joined by an edge (cached per ``F``)."""
    def compute():
        E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        keys = np.concatenate([E[:, 0] * n + E[:, 1], E[:, 1] * n + E[:, 0], np.arange(n) * (n + 1)])
        return np.unique(keys)

    return per_mesh(f"near{n}", (key,), compute)


class Scene:
    """A mesh seen by a camera: projections, normals, z-buffer and curvature, computed once for all line kinds.

    Parameters
    ----------
    V : (N, 3) float
    F : (F, 3) int
        Counter-clockwise seen from outside (outward normals).
    cam : Camera
    depth_tol : float
        Depth tolerance of the hidden-line test, relative to the mesh's bounding-box diagonal.
    curvature_radius : int
        ``radius`` of ``igl.principal_curvature`` (neighbourhood in rings of vertices).
    min_hole_fraction : float
        Enclosed empty regions of the mask at least this fraction of the image are background (silhouette).
    visibility : {"ray", "zbuffer"}
        Hidden-line test (this module's docstring).
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, cam: Camera, *, depth_tol: float = 0.002,
                 curvature_radius: int = 5, min_hole_fraction: float = 0.005, visibility: str = "ray"):
        import igl

        if visibility not in ("ray", "zbuffer"):
            raise ValueError(f"visibility must be 'ray' or 'zbuffer', got {visibility!r}")
        self.visibility = visibility

        self.V = np.ascontiguousarray(V, dtype=np.float64)
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        if self.V.ndim != 2 or self.V.shape[1] != 3 or self.F.ndim != 2 or self.F.shape[1] != 3:
            raise ValueError(f"V must be (N, 3) and F (F, 3), got {self.V.shape} and {self.F.shape}")
        self.cam = cam
        self.min_hole_fraction = float(min_hole_fraction)
        #: Fragments shorter than this are noise (see :func:`workbench.contours.drawing.remove_short`).
        self.min_length_px = MIN_LENGTH_FRACTION * float(np.hypot(cam.width, cam.height))
        self.curvature_radius = int(curvature_radius)
        self.diag = float(np.linalg.norm(self.V.max(0) - self.V.min(0)))
        X = cam.to_camera(self.V)
        # Orthographic views: the rasterizer interpolates 1/z, so rasterize at a large constant depth offset,
        # where 1/z is linear to within float precision (relative error ~ (triangle depth span)^2 / offset).
        self.depth_offset = 0.0
        if cam.orthographic:
            self.depth_offset = 100.0 * max(self.diag, 1.0) - float(X[:, 2].min())
        self.uv = cam.project(self.V)
        self.zr = X[:, 2] + self.depth_offset
        self.tol = depth_tol * self.diag
        self._digests = (digest(self.V), digest(self.F))
        self.normals = per_mesh("normals", self._digests, lambda: normalize(
            np.asarray(igl.per_vertex_normals(self.V, self.F), dtype=np.float64)))
        a, b, c = (self.V[self.F[:, k]] for k in range(3))
        cr = np.cross(b - a, c - a)
        self.double_area = np.linalg.norm(cr, axis=1)
        self.face_normals = normalize(cr)

    # -- rendering ---------------------------------------------------------------------------------------------

    @cached_property
    def raster(self) -> Raster:
        """The mesh rasterized; with the ``"ray"`` test only its coverage is read (the mask), so no z-buffer."""
        return rasterize(self.uv, self.zr, self.F, self.cam.width, self.cam.height, bbox="mesh",
                         depth_test=self.visibility == "zbuffer")

    @cached_property
    def mask(self) -> np.ndarray:
        """(height, width) bool: pixels covered by the mesh."""
        return self.raster.full(self.raster.mask, False)

    @cached_property
    def background(self) -> np.ndarray:
        """(height, width) bool: empty pixels that are background, not a small enclosed hole of the mask.

        Empty regions touching the image border are background; enclosed ones
        too when their area is at least ``min_hole_fraction`` of the image (the
        hole of a torus, not the slit between a face mesh's lips).
        """
        import cv2

        # Only the raster's box, grown by one empty pixel, needs labelling: everything outside it is empty
        # and reaches the image border, so an empty region of the box that touches the grown edge is background.
        r = self.raster
        bh, bw = r.triangle.shape
        empty = np.ones((bh + 2, bw + 2), np.uint8)
        empty[1:-1, 1:-1] = ~r.mask
        n, lab, stats, _ = cv2.connectedComponentsWithStats(empty, connectivity=4)
        x, y, sw, sh, area = (stats[:, k] for k in range(5))
        border = (x == 0) | (y == 0) | (x + sw == bw + 2) | (y + sh == bh + 2)
        keep = border | (area >= self.min_hole_fraction * self.cam.width * self.cam.height)
        keep[0] = True  # label 0: the zeros of the input, i.e. the mask (cleared below)
        out = empty.astype(bool)
        for k in np.flatnonzero(~keep):  # the few small holes, each within its own box
            box = (slice(y[k], y[k] + sh[k]), slice(x[k], x[k] + sw[k]))
            out[box][lab[box] == k] = False
        return r.full(out[1:-1, 1:-1], True)

    def depth_of(self, P: np.ndarray) -> np.ndarray:
        """Raster depth (camera Z, plus the orthographic offset) of model points."""
        return self.cam.to_camera(P)[:, 2] + self.depth_offset

    def _pixel(self, q: np.ndarray):
        """Nearest pixel of image points: (triangle or -1, depth or inf, inside-image flag)."""
        r = self.raster
        j = np.rint(q[:, 0]).astype(np.int64)
        i = np.rint(q[:, 1]).astype(np.int64)
        inside = (i >= 0) & (i < self.cam.height) & (j >= 0) & (j < self.cam.width)
        h, w = r.triangle.shape
        bi, bj = i - r.y0, j - r.x0
        ok = (bi >= 0) & (bi < h) & (bj >= 0) & (bj < w)
        tri = np.full(len(q), -1, dtype=np.int64)
        z = np.full(len(q), np.inf)
        tri[ok] = r.triangle[bi[ok], bj[ok]]
        z[ok] = r.depth[bi[ok], bj[ok]]
        return tri, z, inside

    # -- topology ----------------------------------------------------------------------------------------------

    @property
    def _near_keys(self) -> np.ndarray:
        """Sorted keys ``a * N + b`` of vertex pairs that are equal or joined by an edge."""
        return _near_keys(self.F, len(self.V), self._digests[1])

    def same_patch(self, fa: np.ndarray, fb: np.ndarray) -> np.ndarray:
        """Whether faces ``fb`` are in the patches of faces ``fa`` (a vertex equal or adjacent to one of theirs)."""
        n = len(self.V)
        out = np.zeros(len(fa), dtype=bool)
        ok = fb >= 0
        if not ok.any():
            return out
        A, B = self.F[fa[ok]], self.F[fb[ok]]
        keys = (A[:, :, None] * n + B[:, None, :]).reshape(len(A), 9)
        pos = np.searchsorted(self._near_keys, keys)
        pos = np.minimum(pos, len(self._near_keys) - 1)
        out[ok] = np.any(self._near_keys[pos] == keys, axis=1)
        return out

    # -- geometry ----------------------------------------------------------------------------------------------

    def bary(self, P: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Barycentric coordinates (n, 3) of points ``P`` (projected to their faces' planes), clipped to the face."""
        a, b, c = (self.V[self.F[faces, k]] for k in range(3))
        e1, e2, d = b - a, c - a, P - a
        d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
        r1, r2 = (d * e1).sum(1), (d * e2).sum(1)
        det = d11 * d22 - d12 * d12
        det = np.where(np.abs(det) > 0, det, 1.0)
        l1 = (d22 * r1 - d12 * r2) / det
        l2 = (d11 * r2 - d12 * r1) / det
        B = np.stack([1 - l1 - l2, l1, l2], axis=1)
        B = np.clip(B, 0.0, None)
        return B / np.maximum(B.sum(1, keepdims=True), 1e-300)

    def polyline(self, kind: str, P: np.ndarray, faces: np.ndarray, name: str = "") -> Polyline:
        P = np.asarray(P, dtype=np.float64)
        return Polyline(kind, P, self.cam.project(P), faces, self.bary(P, faces), name)

    @cached_property
    def curvature(self):
        """``(k1, k2, d1)``: principal curvatures (k1 >= k2, convex positive) and the first direction, per vertex.

        Vertices libigl flags as bad get NaN.
        """
        return _principal_curvature(self.V, self.F, self.curvature_radius, self._digests)

    # -- visibility --------------------------------------------------------------------------------------------

    @cached_property
    def _vertex_adjacency(self) -> tuple:
        """CSR ``(indptr, indices)`` of each vertex's neighbours, the vertex itself included."""
        n = len(self.V)

        def compute():
            keys = self._near_keys
            a, b = keys // n, keys % n
            return np.searchsorted(a, np.arange(n + 1)).astype(np.int64), b.astype(np.int64)

        return per_mesh(f"adjacency{n}", self._digests[1:], compute)

    @cached_property
    def _grid(self) -> tuple:
        """Triangles binned by the image cells (``GRID_CELL`` px) their projected boxes overlap."""
        cs = GRID_CELL
        gw = max(1, -(-self.cam.width // cs))
        gh = max(1, -(-self.cam.height // cs))
        start, items = bin_triangles(self.uv, self.zr, self.F, cs, gw, gh, self.cam.width, self.cam.height)
        return cs, gw, gh, start, items

    def occluder_depth(self, q: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Nearest depth (n,) at image points ``q`` of the triangles outside each point's patch; inf where none.

        Exact per point: the triangles whose projection contains ``q`` and their
        perspective-correct depth there (what the rasterizer would give at a
        pixel centred on ``q``). The patch of face ``f`` is every triangle with a
        vertex equal or adjacent to a vertex of ``f``.
        """
        cs, gw, gh, start, items = self._grid
        indptr, nbr = self._vertex_adjacency
        q = np.ascontiguousarray(q, dtype=np.float64)
        out = np.full(len(q), np.inf)
        nearest_occluder_depth(q, np.ascontiguousarray(faces, dtype=np.int64), self.uv, self.zr, self.F, cs, gw,
                               gh, start, items, indptr, nbr, out)
        return out

    def visible(self, P: np.ndarray, faces: np.ndarray, front_dirs: np.ndarray | None = None,
                front_offsets=(1.0, 2.0)) -> np.ndarray:
        """Hidden-line test of surface points (see the module docstring).

        Parameters
        ----------
        P : (n, 3) float
        faces : (n,) int
            The faces the points lie in.
        front_dirs : (n, 2) float, optional
            Unit image directions of the points' front side (occluding contours); with the
            ``"zbuffer"`` test the pixels ``front_offsets`` px along them are sampled too.

        Returns
        -------
        (n,) bool
        """
        q = self.cam.project(P)
        z = self.depth_of(P)
        finite = np.all(np.isfinite(q), axis=1)
        if self.visibility == "ray":
            inside = finite & (q[:, 0] >= -0.5) & (q[:, 0] < self.cam.width - 0.5) & (q[:, 1] >= -0.5) \
                & (q[:, 1] < self.cam.height - 0.5)
            return inside & (self.occluder_depth(np.where(finite[:, None], q, -1e9), faces) >= z - self.tol)
        samples = [q]
        if front_dirs is not None:
            samples += [q + s * front_dirs for s in front_offsets]
        vis = np.zeros(len(P), dtype=bool)
        inside = None
        for k, s in enumerate(samples):
            tri, zb, ins = self._pixel(s)
            if k == 0:
                inside = ins
            ok = (tri < 0) | (zb >= z - self.tol)
            rest = ~ok & ~vis
            if rest.any():
                idx = np.nonzero(rest)[0]
                ok[idx] = self.same_patch(faces[idx], tri[idx])
            vis |= ok
        return vis & inside & finite

    def front_dirs(self, P: np.ndarray, faces: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Image directions (n, 2) opposite the projected (interpolated vertex) normal at surface points."""
        n = normalize(np.einsum("nk,nkc->nc", bary, self.normals[self.F[faces]]))
        h = self.cam.pixel_size(P)[:, None]
        d = self.cam.project(P + h * n) - self.cam.project(P)
        return -normalize(d)


# ---------------------------------------------------------------------------------------------------------------
# Splitting polylines at their hidden parts


def _transitions(scene: Scene, poly: Polyline, vis: np.ndarray, occluding: bool, iters: int = 5) -> dict:
    """Bisect each visible-hidden change along its segment (inside the segment's face) ``iters`` times.

    Returns ``{i: (point, face, bary)}``: the last visible point found between points ``i`` and ``i + 1``.
    """
    d = np.nonzero(vis[:-1] != vis[1:])[0]
    if d.size == 0:
        return {}
    f = poly.faces[d]  # the face holding segment i -> i + 1
    lo = poly.points3d[np.where(vis[d], d, d + 1)]
    hi = poly.points3d[np.where(vis[d], d + 1, d)]
    tri = scene.V[scene.F[f]]
    for _ in range(iters):
        b = scene.bary(0.5 * (lo + hi), f)
        M = np.einsum("nk,nkc->nc", b, tri)
        v = scene.visible(M, f, scene.front_dirs(M, f, b) if occluding and scene.visibility == "zbuffer" else None)
        lo = np.where(v[:, None], M, lo)
        hi = np.where(v[:, None], hi, M)
    b = scene.bary(lo, f)
    P = np.einsum("nk,nkc->nc", b, tri)
    return {int(i): (P[k], int(f[k]), b[k]) for k, i in enumerate(d)}


def split_hidden(scene: Scene, poly: Polyline, occluding: bool = False, refine: bool = True) -> list:
    """The visible pieces of a polyline; with ``refine`` each piece is extended to where it becomes hidden."""
    fd = None
    if occluding and scene.visibility == "zbuffer":  # the exact ray test needs no front-side samples
        fd = scene.front_dirs(poly.points3d, poly.faces, poly.bary)
    vis = scene.visible(poly.points3d, poly.faces, fd)
    if vis.all() or not vis.any():
        return [poly] if vis.all() else []
    ends = _transitions(scene, poly, vis, occluding) if refine else {}
    pieces = []
    for a, b in flag_runs(vis):
        P, fc, B = [poly.points3d[a:b]], [poly.faces[a:b]], [poly.bary[a:b]]
        for i, first in ((a - 1, True), (b - 1, False)):
            e = ends.get(i)
            # (the bisection may find no visible point beyond the run's own end)
            if e is not None and np.linalg.norm(e[0] - poly.points3d[a if first else b - 1]) > 1e-9:
                k = 0 if first else len(P)
                P.insert(k, e[0][None])
                fc.insert(k, [e[1]])
                B.insert(k, e[2][None])
        P = np.vstack(P)
        if len(P) >= 2:
            pieces.append(Polyline(poly.kind, P, scene.cam.project(P), np.concatenate(fc), np.vstack(B), poly.name))
    return merge_wrap(poly, vis, pieces)  # a closed line cut open by a hidden part


def scene_for(V, F, cam, scene) -> Scene:
    """``scene`` if given, else the :class:`Scene` of ``(V, F, cam)`` with the default settings."""
    return scene if scene is not None else Scene(V, F, cam)
