"""Silhouette tracing: the outline of the projected mesh in the contour drawing (paper sec. 7).

The silhouette is made of those visible occluding-contour and boundary
points that have a background pixel of the rendered mask within
``silhouette_px`` (1.5) pixels on one side of the line (sampled at 0.5, 1
and 1.5 px along the line's 2D normal). Background is the empty space
around the mask and enclosed empty regions of at least 0.5 % of the image
(the hole of a torus, not the slit between a face mesh's lips). Runs of
either state shorter than the minimum fragment length are absorbed by
their neighbours. The silhouette points are then put in the order of the
mask's border loops (each border pixel takes a point within 2.5 px,
staying on one line while it can), so that each loop of the outline is one
polyline, closed when fully covered, and a stretch where a contour and the
boundary run side by side is drawn once. Sharp creases are not contours
here (normals are interpolated): their part of the outline is missing.

The border walk (:func:`_pick_along_border`) is compiled with numba.
"""

from __future__ import annotations

import numba
import numpy as np

from workbench.contours.polyline import Polyline, clean, concat, flag_runs, is_closed, merge_wrap, split_runs
from workbench.contours.scene import Scene, scene_for
from workbench.contours.surface_lines import mesh_boundaries, occluding_contours
from workbench.core.camera import Camera, normalize


def _close_runs(flags: np.ndarray, q: np.ndarray, min_px: float, closed: bool = False) -> np.ndarray:
    """Fill the False runs shorter than ``min_px`` (2D length) between two True runs, then clear the True runs
    shorter than ``min_px`` between False runs (or the line's ends): no fragment too short to be kept.

    ``closed``: ``q`` is a loop (last point = first), whose first and last runs are neighbours.
    """
    flags = np.asarray(flags, dtype=bool).copy()
    if closed and len(flags) > 2:
        core = flags[:-1]
        change = np.nonzero(core != np.roll(core, 1))[0]
        if change.size == 0:
            return flags
        r = int(change[0])  # roll a run start to index 0: then every run is bounded on both sides
        qc = np.roll(q[:-1], -r, axis=0)
        out = np.roll(_close_runs_linear(np.roll(core, -r), qc, min_px, True), r)
        return np.append(out, out[0])
    return _close_runs_linear(flags, q, min_px, False)


def _close_runs_linear(flags, q, min_px, all_inner):
    seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    for value in (False, True):
        for a, b in flag_runs(flags == value):
            if a == 0 and b == len(flags):
                continue
            inner = all_inner or (a > 0 and b < len(flags))
            if (inner or value) and seg[min(b, len(q) - 1)] - seg[max(a - 1, 0)] < min_px:
                flags[a:b] = not value
    return flags


def _silhouette_flags(scene: Scene, poly: Polyline, silhouette_px: float) -> np.ndarray:
    q = poly.points2d
    tan = np.gradient(q, axis=0) if len(q) > 1 else np.zeros_like(q)
    nrm = normalize(np.stack([-tan[:, 1], tan[:, 0]], axis=1))
    mask = ~scene.background
    h, w = mask.shape
    empty = np.zeros(len(q), dtype=bool)
    for s in np.linspace(silhouette_px / 3, silhouette_px, 3):
        for sign in (1.0, -1.0):
            p = q + sign * s * nrm
            j, i = np.rint(p[:, 0]).astype(np.int64), np.rint(p[:, 1]).astype(np.int64)
            ok = (i >= 0) & (i < h) & (j >= 0) & (j < w)  # outside the image is not evidence of an outline
            e = np.zeros(len(q), dtype=bool)
            e[ok] = ~mask[i[ok], j[ok]]
            empty |= e
    return _close_runs(empty, q, scene.min_length_px, closed=is_closed(poly.points3d))


@numba.njit(cache=True)
def _pick_along_border(dist, near, line_of, index_of, period):  # pragma: no cover - compiled
    """For each border pixel, the flagged point it takes (see :func:`_trace_outline`); -1 where none is in reach.

    ``dist``, ``near`` (n, k): the k nearest flagged points of each border pixel (inf / any index where
    out of reach). A pixel keeps to the line it took last (the point nearest along that line to the
    last one), else takes the nearest point; ties go to the nearer-listed point.
    """
    n, k = dist.shape
    picks = np.full(n, -1, np.int64)
    cur = -1
    for t in range(n):
        best_same, best_gap = -1, 1 << 62
        best_any, best_d = -1, np.inf
        for j in range(k):
            d = dist[t, j]
            if not np.isfinite(d):
                continue
            c = near[t, j]
            if d < best_d:
                best_d, best_any = d, c
            if cur >= 0 and line_of[c] == line_of[cur]:
                li = line_of[cur]
                g = index_of[c] - index_of[cur]
                m = period[li]
                if m:
                    g = (g + m // 2) % m - m // 2
                g = abs(g)
                if g < best_gap:
                    best_gap, best_same = g, c
        if best_any < 0:
            cur = -1
            continue
        cur = best_same if best_same >= 0 else best_any
        picks[t] = cur
    return picks


def _trace_outline(scene: Scene, lines: list, flags: list, reach_px: float) -> list:
    """Silhouette polylines: the flagged points of ``lines`` taken in the order of the mask's border.

    Every border loop of the non-background mask (``cv2.findContours``) is
    walked pixel by pixel. Each border pixel takes a flagged point within
    ``reach_px``: on the line it took last while that line is within reach
    (the point nearest along the line to the last one taken), else the
    nearest. Each run of border pixels on one line then becomes that line's
    stretch from the run's first to its last point, all points between
    included (one-pixel spurs of the border cannot make it go back and
    forth). Where a contour and the boundary run side by side the outline is
    thus drawn once, from one of them; where a contour ends on the boundary it
    continues on the boundary; border stretches without a flagged point (a
    crease, the image's edge) end a polyline.
    """
    # Kept whole (about 90 lines): every stage (the point index, the border walk, the runs, the pieces) works
    # on the same row bookkeeping (start, every, period, step); split, each part would take all of it.
    import cv2
    from scipy.spatial import cKDTree

    index_of = [np.flatnonzero(f) for f in flags]
    if not sum(len(k) for k in index_of):
        return []
    line_of = np.concatenate([np.full(len(k), li, dtype=np.int64) for li, k in enumerate(index_of)])
    tree = cKDTree(np.concatenate([p.points2d[k] for p, k in zip(lines, index_of)]))
    index_of = np.concatenate(index_of).astype(np.int64)
    # all lines' points end to end, so a (line, index) pair is the row start[line] + index
    start = np.cumsum([0] + [len(p) for p in lines])
    every = {attr: np.concatenate([getattr(p, attr) for p in lines])
             for attr in ("points3d", "points2d", "faces", "bary")}
    # closed lines (last point = first) have cyclic indices modulo ``period``
    period = [len(p) - 1 if is_closed(p.points3d) else 0 for p in lines]

    def step(li, a, b):  # signed index step a -> b along line li (the short way round a loop)
        d = b - a
        n = period[li]
        if n:
            d = (d + n // 2) % n - n // 2
        return d

    # The mask lies in the raster's box: trace there, with a one-pixel empty margin, and shift back.
    r = scene.raster
    (ys, xs), (bh, bw) = r.slices, r.triangle.shape
    box = np.zeros((bh + 2, bw + 2), np.uint8)
    box[1:-1, 1:-1] = ~scene.background[ys, xs]
    loops, _ = cv2.findContours(box, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE, offset=(r.x0 - 1, r.y0 - 1))
    kq = min(8, len(line_of))
    out = []
    for loop in loops:
        B = loop[:, 0, :].astype(np.float64)  # border pixel centres (x, y), in order
        if len(B) < 3:
            continue
        dist, near = tree.query(B, k=kq, distance_upper_bound=reach_px)
        dist, near = dist.reshape(len(B), -1), near.reshape(len(B), -1)
        picks = _pick_along_border(np.ascontiguousarray(dist, dtype=np.float64),
                                   np.ascontiguousarray(near, dtype=np.int64), line_of, index_of,
                                   np.asarray(period, dtype=np.int64))
        closed = bool(np.all(picks >= 0))
        if not closed:  # start right after a gap so that no piece is cut at the loop's arbitrary start
            picks = np.roll(picks, -int(np.nonzero(picks < 0)[0][0]))
        pieces, runs = [], []  # runs: [line, first index, unwrapped offset] of consecutive picks on one line
        for c in list(picks) + [-1]:
            if c < 0:
                if runs:
                    pieces.append(runs)
                runs = []
                continue
            li, k = int(line_of[c]), int(index_of[c])
            if runs and runs[-1][0] == li:
                runs[-1][2] += step(li, runs[-1][3], k)
                runs[-1][3] = k
            else:
                runs.append([li, k, 0, k])
        for runs in pieces:
            rows = []
            for li, k0, span, _ in runs:
                sgn = 1 if span >= 0 else -1
                ks = k0 + sgn * np.arange(abs(span) + 1)
                if period[li]:
                    ks %= period[li]
                rows.append(start[li] + ks)
            rows = np.concatenate(rows)
            if len(rows) < 2:
                continue
            poly = Polyline("silhouette", *(every[attr][rows] for attr in ("points3d", "points2d", "faces", "bary")))
            if closed and len(rows) > 2:
                poly = concat(poly, poly.take(slice(0, 1)), "silhouette")
            out.append(poly)
    return out


def partition_silhouette(scene: Scene, lines: list, silhouette_px: float):
    """Silhouette polylines (:func:`_trace_outline`) and the non-silhouette rest of the lines (sharing end points)."""
    flags = [_silhouette_flags(scene, p, silhouette_px) for p in lines]
    rest = [r for p, f in zip(lines, flags) for r in merge_wrap(p, ~f, split_runs(p, ~f, overlap=True))]
    sil = _trace_outline(scene, lines, flags, reach_px=silhouette_px + 1.0)
    return clean(sil), clean(rest)


def silhouettes(V: np.ndarray, F: np.ndarray, cam: Camera, *, occluding: list | None = None,
                boundaries: list | None = None, silhouette_px: float = 1.5, step_px: float = 2.0,
                scene: Scene | None = None) -> list[Polyline]:
    """The silhouette: the visible occluding-contour and boundary points on the border of the rendered mask.

    A point is on it when a background pixel (:attr:`Scene.background`) lies
    within ``silhouette_px`` pixels on either side of its line, i.e. the line
    borders empty space (runs of either state shorter than the minimum
    fragment length are absorbed). These points are then taken in the order of
    the mask's border (:func:`_trace_outline`): one polyline per border loop,
    closed when the whole loop is covered, drawing a stretch that a contour and
    the boundary share once. ``occluding`` and ``boundaries`` default to
    :func:`occluding_contours` and :func:`mesh_boundaries` of the mesh.
    """
    sc = scene_for(V, F, cam, scene)
    if occluding is None:
        occluding = occluding_contours(V, F, cam, step_px=step_px, scene=sc)
    if boundaries is None:
        boundaries = mesh_boundaries(V, F, cam, step_px=step_px, scene=sc)
    return partition_silhouette(sc, list(occluding) + list(boundaries), silhouette_px)[0]
