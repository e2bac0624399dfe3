"""Exact point-occlusion queries (numba): the kernels of the ``"ray"`` hidden-line test (paper sec. 7).

A point of a line is hidden when a triangle outside its own surface patch
covers its exact image position at a nearer depth. The projected triangles
are binned on a grid of ``GRID_CELL`` px cells (:func:`bin_triangles`); each
query point then scans the triangles of its cell and takes the
perspective-correct depth of those containing it (:func:`nearest_occluder_depth`).
:meth:`workbench.contours.scene.Scene.occluder_depth` calls them.
"""

from __future__ import annotations

import numba
import numpy as np

#: Cell size (px) of the grid that bins projected triangles for :meth:`workbench.contours.scene.Scene.occluder_depth`.
GRID_CELL = 8


@numba.njit(cache=True)
def bin_triangles(uv, zr, F, cs, gw, gh, width, height):  # pragma: no cover - compiled
    """Bin the triangles in front of the camera by the grid cells their projected bounding boxes overlap.

    Parameters
    ----------
    uv : (N, 2) float
        Projected vertices (px).
    zr : (N,) float
        Raster depth of the vertices (camera Z, plus the orthographic offset); triangles with a vertex at
        ``zr <= 0`` are left out.
    F : (F, 3) int
    cs : int
        Cell size (px).
    gw, gh : int
        Grid size in cells (``ceil(width / cs)``, ``ceil(height / cs)``).
    width, height : int
        Image size (px); triangles wholly outside the image are left out.

    Returns
    -------
    start : (gw * gh + 1,) int
        CSR offsets: the triangles of cell ``k = j * gw + i`` are ``items[start[k]:start[k + 1]]``.
    items : (start[-1],) int
        Face ids.
    """
    nf = F.shape[0]
    lo = np.empty((nf, 4), np.int64)
    count = np.zeros(gw * gh + 1, np.int64)
    for f in range(nf):
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        lo[f, 0] = -1
        if not (zr[a] > 0.0 and zr[b] > 0.0 and zr[c] > 0.0):
            continue
        xmin = min(uv[a, 0], uv[b, 0], uv[c, 0])
        xmax = max(uv[a, 0], uv[b, 0], uv[c, 0])
        ymin = min(uv[a, 1], uv[b, 1], uv[c, 1])
        ymax = max(uv[a, 1], uv[b, 1], uv[c, 1])
        if not (np.isfinite(xmin) and np.isfinite(xmax) and np.isfinite(ymin) and np.isfinite(ymax)):
            continue
        if xmax < -0.5 or ymax < -0.5 or xmin > width or ymin > height:
            continue
        i0 = min(max(int(np.floor((xmin + 0.5) / cs)), 0), gw - 1)
        i1 = min(max(int(np.floor((xmax + 0.5) / cs)), 0), gw - 1)
        j0 = min(max(int(np.floor((ymin + 0.5) / cs)), 0), gh - 1)
        j1 = min(max(int(np.floor((ymax + 0.5) / cs)), 0), gh - 1)
        lo[f, 0], lo[f, 1], lo[f, 2], lo[f, 3] = i0, i1, j0, j1
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                count[j * gw + i + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    items = np.empty(start[-1], np.int64)
    for f in range(nf):
        if lo[f, 0] < 0:
            continue
        for j in range(lo[f, 2], lo[f, 3] + 1):
            for i in range(lo[f, 0], lo[f, 1] + 1):
                k = j * gw + i
                items[fill[k]] = f
                fill[k] += 1
    return start, items


@numba.njit(cache=True)
def nearest_occluder_depth(q, faces, uv, zr, F, cs, gw, gh, start, items, indptr, nbr, out):  # pragma: no cover
    """Nearest depth at each image point of the triangles outside its patch that contain it, written into ``out``.

    Parameters
    ----------
    q : (n, 2) float
        Image points (px).
    faces : (n,) int
        The face each point lies in; the triangles with a vertex equal or adjacent to one of its vertices
        (its patch) are skipped.
    uv, zr, F, cs, gw, gh :
        As for :func:`bin_triangles`.
    start, items :
        The grid of :func:`bin_triangles`.
    indptr, nbr : (N + 1,) int, (m,) int
        CSR neighbours of each vertex, the vertex itself included.
    out : (n,) float
        Filled with inf by the caller; points whose cell is outside the grid, or that no triangle covers,
        keep it.
    """
    for n in range(q.shape[0]):
        px, py = q[n, 0], q[n, 1]
        i = int(np.floor((px + 0.5) / cs))
        j = int(np.floor((py + 0.5) / cs))
        if i < 0 or j < 0 or i >= gw or j >= gh:
            continue
        f = faces[n]
        best = np.inf
        k = j * gw + i
        for s in range(start[k], start[k + 1]):
            g = items[s]
            # the point's own patch: g has a vertex equal or adjacent to one of f's
            near = False
            for a in range(3):
                va = F[f, a]
                for t in range(indptr[va], indptr[va + 1]):
                    u = nbr[t]
                    if u == F[g, 0] or u == F[g, 1] or u == F[g, 2]:
                        near = True
                        break
                if near:
                    break
            if near:
                continue
            a0, a1, a2 = F[g, 0], F[g, 1], F[g, 2]
            ax, ay, bx, by, cx, cy = uv[a0, 0], uv[a0, 1], uv[a1, 0], uv[a1, 1], uv[a2, 0], uv[a2, 1]
            area = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
            if area == 0.0 or not np.isfinite(area):
                continue
            w0 = ((cx - bx) * (py - by) - (cy - by) * (px - bx)) / area
            w1 = ((ax - cx) * (py - cy) - (ay - cy) * (px - cx)) / area
            w2 = 1.0 - w0 - w1
            if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                continue
            z = 1.0 / (w0 / zr[a0] + w1 / zr[a1] + w2 / zr[a2])
            if z < best:
                best = z
        out[n] = best

