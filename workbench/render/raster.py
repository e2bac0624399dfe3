"""Z-buffer triangle rasterizer (numba), the base of isomap extraction and rendering.

Conventions (those of :mod:`workbench.core.camera`): pixel ``(x, y)`` is the
pixel in column ``x`` and row ``y``, its centre at the integer coordinates
``(x, y)``. A pixel is covered by a triangle when its centre is inside; centres
exactly on an edge follow the top-left rule (as Direct3D and OpenGL do), so two
triangles that share an edge cover every pixel along it exactly once and a
mesh without overlaps covers as many pixels as its area.

Barycentric coordinates are perspective-correct: screen-space barycentrics
``l_i`` are weighted by ``1 / z_i`` (``b_i = (l_i / z_i) / sum_j l_j / z_j``),
so ``sum_i b_i X_i`` is the 3D surface point seen at the pixel; the depth
``1 / sum_j (l_j / z_j)`` is that point's camera Z. For a flat raster (all
depths equal, e.g. a mesh drawn in texture space) they are the ordinary
affine barycentrics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True, eq=False)
class Raster:
    """Result of :func:`rasterize`, covering the pixel box ``[x0, x0 + w) x [y0, y0 + h)``.

    When :func:`rasterize` was given a ``bbox``, the arrays cover only that
    box: array element ``[i, j]`` is image pixel ``(x0 + j, y0 + i)``. Without
    one, ``x0 = y0 = 0`` and the arrays are the whole image.

    Attributes
    ----------
    triangle : (h, w) int32
        Index into ``F`` of the nearest triangle covering the pixel, -1 where
        none does.
    bary : (h, w, 3) float32
        Perspective-correct barycentric coordinates of the pixel's surface
        point with respect to ``F[triangle]``'s three vertices (0 where empty).
    depth : (h, w) float32
        Camera Z of the surface point, ``inf`` where empty.
    x0, y0 : int
        Image coordinates of the box's top-left pixel.
    width, height : int
        Size of the whole image the box lies in.
    """

    triangle: np.ndarray
    bary: np.ndarray
    depth: np.ndarray
    x0: int
    y0: int
    width: int
    height: int

    @property
    def mask(self) -> np.ndarray:
        """(h, w) bool: pixels of the box covered by a triangle."""
        return self.triangle >= 0

    @property
    def slices(self) -> tuple:
        """``(rows, cols)`` slices that select the box in a full ``(height, width)`` image."""
        h, w = self.triangle.shape
        return slice(self.y0, self.y0 + h), slice(self.x0, self.x0 + w)

    def interpolate(self, attributes: np.ndarray, F: np.ndarray) -> np.ndarray:
        """Interpolate per-vertex attributes at every covered pixel of the box.

        Parameters
        ----------
        attributes : (N, C) float
            One row per vertex of the rasterized mesh.
        F : (F, 3) int
            The triangles that were rasterized.

        Returns
        -------
        (h, w, C) float
            ``sum_i bary_i * attributes[F[triangle, i]]``; 0 where empty.
        """
        tri = np.maximum(self.triangle, 0)
        A = np.asarray(attributes)[np.asarray(F)[tri]]  # (h, w, 3, C)
        out = np.einsum("hwk,hwkc->hwc", self.bary.astype(np.float64), A)
        out[self.triangle < 0] = 0
        return out

    def depth_at(self, points: np.ndarray) -> np.ndarray:
        """Z-buffer depth (n,) at the pixel nearest each image point (n, 2); inf where empty or outside the box.

        ``points`` are image pixel coordinates, not box coordinates.
        """
        h, w = self.depth.shape
        j = np.rint(points[:, 0]).astype(np.int64) - self.x0
        i = np.rint(points[:, 1]).astype(np.int64) - self.y0
        out = np.full(len(points), np.inf)
        ok = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        out[ok] = self.depth[i[ok], j[ok]]
        return out

    def full(self, array: np.ndarray, fill) -> np.ndarray:
        """Paste a per-pixel ``(h, w, ...)`` array of the box into a full image filled with ``fill``."""
        out = np.full((self.height, self.width) + array.shape[2:], fill, dtype=array.dtype)
        out[self.slices] = array
        return out


@numba.njit(cache=True)
def _top_left(ex: float, ey: float) -> bool:
    # For triangles with positive signed area (clockwise on screen, y down):
    # a top edge runs exactly horizontally to the right, a left edge upwards.
    return (ey == 0.0 and ex > 0.0) or ey < 0.0


@numba.njit(cache=True, nogil=True)
def _rasterize_kernel(uv, depth, F, x0, y0, cull, depth_test, tri_out, bary_out, depth_out):
    h, w = tri_out.shape
    xmax_box, ymax_box = x0 + w - 1, y0 + h - 1
    idx = np.empty(3, np.int64)
    for f in range(F.shape[0]):
        idx[0], idx[1], idx[2] = F[f, 0], F[f, 1], F[f, 2]
        ax, ay, az = uv[idx[0], 0], uv[idx[0], 1], depth[idx[0]]
        bx, by, bz = uv[idx[1], 0], uv[idx[1], 1], depth[idx[1]]
        cx, cy, cz = uv[idx[2], 0], uv[idx[2], 1], depth[idx[2]]
        # No near-plane clipping: a triangle with a vertex at or behind the eye is skipped.
        if not (az > 0.0 and bz > 0.0 and cz > 0.0):
            continue
        area = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
        if not (area != 0.0 and np.isfinite(area)):
            continue
        # Front-facing triangles (CCW seen from outside) have negative area on screen.
        if cull and area > 0.0:
            continue
        sb, sc = 1, 2  # slots of the second and third vertex in the output barycentrics
        if area < 0.0:  # swap to positive orientation so every edge function is >= 0 inside
            bx, by, bz, cx, cy, cz = cx, cy, cz, bx, by, bz
            sb, sc = 2, 1
            area = -area
        xa = max(int(np.ceil(min(ax, bx, cx))), x0)
        xb = min(int(np.floor(max(ax, bx, cx))), xmax_box)
        ya = max(int(np.ceil(min(ay, by, cy))), y0)
        yb = min(int(np.floor(max(ay, by, cy))), ymax_box)
        if xa > xb or ya > yb:
            continue
        tl_bc = _top_left(cx - bx, cy - by)
        tl_ca = _top_left(ax - cx, ay - cy)
        tl_ab = _top_left(bx - ax, by - ay)
        iza, izb, izc = 1.0 / az, 1.0 / bz, 1.0 / cz
        inv_area = 1.0 / area
        # Each edge's x per row of y (its inverse slope, once per triangle: a division per row and
        # edge took about half the kernel's time on a face's small triangles).
        s_bc = (cx - bx) / (cy - by) if cy != by else 0.0
        s_ca = (ax - cx) / (ay - cy) if ay != cy else 0.0
        s_ab = (bx - ax) / (by - ay) if by != ay else 0.0
        for y in range(ya, yb + 1):
            py = float(y)
            # The row's span inside all three edges: only the pixels of the box that can be inside are
            # tested (exactly) below. It is widened against rounding by far more than the root's and the
            # edge test's errors (a few 1e-16 of the magnitudes), not by a pixel: on a face's triangles
            # of about 17 px, a pixel each side doubled the pixels tested (2.6 -> 2.1 ms at 1080p).
            lo, hi = float(xa), float(xb)
            for ex0, ey0, dy, slope in ((bx, by, cy - by, s_bc), (cx, cy, ay - cy, s_ca), (ax, ay, by - ay, s_ab)):
                if dy != 0.0:
                    run = slope * (py - ey0)
                    root = ex0 + run
                    margin = 1e-9 * (1.0 + abs(ex0) + abs(run))
                    if dy < 0.0:  # inside is x >= root
                        lo = max(lo, root - margin)
                    else:
                        hi = min(hi, root + margin)
            if lo > hi:
                continue
            for x in range(max(int(np.ceil(lo)), xa), min(int(np.floor(hi)), xb) + 1):
                px = float(x)
                w0 = (cx - bx) * (py - by) - (cy - by) * (px - bx)  # opposite a
                w1 = (ax - cx) * (py - cy) - (ay - cy) * (px - cx)  # opposite b
                w2 = (bx - ax) * (py - ay) - (by - ay) * (px - ax)  # opposite c
                if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                    continue
                if (w0 == 0.0 and not tl_bc) or (w1 == 0.0 and not tl_ca) or (w2 == 0.0 and not tl_ab):
                    continue
                if not depth_test:
                    tri_out[y - y0, x - x0] = f
                    continue
                qa, qb, qc = w0 * inv_area * iza, w1 * inv_area * izb, w2 * inv_area * izc
                s = qa + qb + qc
                z = 1.0 / s
                i, j = y - y0, x - x0
                if z < depth_out[i, j]:
                    depth_out[i, j] = z
                    tri_out[i, j] = f
                    bary_out[i, j, 0] = qa * z
                    bary_out[i, j, sb] = qb * z
                    bary_out[i, j, sc] = qc * z


def mesh_bbox(uv: np.ndarray, width: int, height: int, F: np.ndarray | None = None) -> tuple:
    """Pixel box ``(x0, y0, x1, y1)`` (half-open) of the pixel centres the projected mesh can cover.

    Parameters
    ----------
    uv : (N, 2) float
    width, height : int
    F : (F, 3) int, optional
        Only the vertices of these triangles count.

    Returns
    -------
    tuple of int
        Clipped to the image; empty (``x1 <= x0``) when the mesh is outside it.
    """
    pts = uv if F is None else uv[np.unique(F)]
    if not np.isfinite(pts).all():
        pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size == 0:
        return 0, 0, 0, 0
    # Per column: numpy's axis-0 reduction of an (N, 2) array is 6x slower (0.42 -> 0.06 ms for 3448 points).
    u, v = pts[:, 0], pts[:, 1]
    lo = np.ceil([u.min(), v.min()])
    hi = np.floor([u.max(), v.max()]) + 1
    x0, y0 = int(np.clip(lo[0], 0, width)), int(np.clip(lo[1], 0, height))
    x1, y1 = int(np.clip(hi[0], x0, width)), int(np.clip(hi[1], y0, height))
    return x0, y0, x1, y1


def rasterize(
    uv: np.ndarray,
    depth: np.ndarray,
    F: np.ndarray,
    width: int,
    height: int,
    *,
    bbox=None,
    cull_backfaces: bool = False,
    depth_test: bool = True,
) -> Raster:
    """Rasterize a triangle mesh with a z-buffer.

    Parameters
    ----------
    uv : (N, 2) float
        Vertex pixel coordinates (pixel centres at integers).
    depth : (N,) float
        Vertex camera Z (> 0; smaller is nearer). Triangles with a vertex at
        ``depth <= 0`` are skipped (there is no near-plane clipping).
    F : (F, 3) int
        Triangles.
    width, height : int
        Image size.
    bbox : None, "mesh" or (x0, y0, x1, y1), optional
        Region to rasterize. None: the whole image. ``"mesh"``: the bounding
        box of the projected mesh clipped to the image (much less memory to
        fill for a face in a large frame). A tuple: that half-open pixel box,
        clipped to the image. The returned arrays cover only the region; its
        top-left pixel is ``(Raster.x0, Raster.y0)``.
    cull_backfaces : bool
        Draw only front-facing triangles, i.e. those counter-clockwise seen
        from the camera in the model frame (negative signed area in pixel
        coordinates with y down). Default: draw all.
    depth_test : bool
        False: coverage only (6.3 -> 4.6 ms on an 800x800 face view). ``triangle`` is then the
        last triangle (in ``F``'s order) covering each pixel, not the nearest,
        and ``bary`` and ``depth`` are left empty (0 and inf); ``mask`` is exact.

    Returns
    -------
    Raster
    """
    uv = np.ascontiguousarray(uv, dtype=np.float64)
    depth = np.ascontiguousarray(depth, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    if uv.ndim != 2 or uv.shape[1] != 2 or depth.shape != (uv.shape[0],):
        raise ValueError(f"uv must be (N, 2) and depth (N,), got {uv.shape} and {depth.shape}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"F must be (F, 3), got {F.shape}")
    if F.size and (F.min() < 0 or F.max() >= uv.shape[0]):
        raise ValueError("triangle vertex index out of range")
    width, height = int(width), int(height)
    if bbox is None:
        x0, y0, x1, y1 = 0, 0, width, height
    elif isinstance(bbox, str):
        if bbox != "mesh":
            raise ValueError(f"bbox must be None, 'mesh' or (x0, y0, x1, y1), got {bbox!r}")
        # All vertices of the meshes rendered here belong to triangles, so the box of all of them is
        # the mesh's box (np.unique over F would cost about a millisecond per call).
        x0, y0, x1, y1 = mesh_bbox(uv, width, height)
    else:
        bx0, by0, bx1, by1 = (int(v) for v in bbox)
        x0, y0 = min(max(bx0, 0), width), min(max(by0, 0), height)
        x1, y1 = min(max(bx1, x0), width), min(max(by1, y0), height)
    h, w = y1 - y0, x1 - x0
    tri = np.full((h, w), -1, dtype=np.int32)
    bary = np.zeros((h, w, 3), dtype=np.float32)
    zbuf = np.full((h, w), np.inf, dtype=np.float32)
    if h > 0 and w > 0 and F.shape[0] > 0:
        _rasterize_kernel(uv, depth, F, x0, y0, bool(cull_backfaces), bool(depth_test), tri, bary, zbuf)
    return Raster(tri, bary, zbuf, x0, y0, width, height)
