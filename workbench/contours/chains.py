"""Chaining: line segments on the mesh joined into polylines (paper sec. 7, contour rendering).

The occluding and suggestive contours (DeCarlo et al. 2003) are zero sets
of a scalar that is linear inside each face. A face whose vertices change
sign holds one segment between the zero crossings of its two sign-changing
edges; segments are chained through their shared edges
(:func:`zero_crossing_chains`), which gives smooth curves across faces, not
jagged chains of mesh edges. Boundary loops are chained the same way, from
the edges with one face (:func:`boundary_chains`). Chains are then sampled
every ``step_px`` pixels (:func:`densify`) and become polylines, hidden
parts removed (:func:`polylines_from_chains`).
"""

from __future__ import annotations

import numpy as np

from workbench.contours.scene import Scene, split_hidden
from workbench.core.cache import digest, per_mesh
from workbench.core.camera import Camera

def chain_segments(k0: np.ndarray, k1: np.ndarray) -> list:
    """Chain segments ``k0[s] -- k1[s]`` (node keys) into walks.

    Returns
    -------
    list of (nodes, segments)
        Node keys and the segment ids between them (``len(nodes) == len(segments) + 1``). Open
        chains start at nodes of odd degree; closed ones end at their first node.
    """
    k0, k1 = k0.tolist(), k1.tolist()
    adj: dict = {}
    for s, (a, b) in enumerate(zip(k0, k1)):
        adj.setdefault(a, []).append(s)
        adj.setdefault(b, []).append(s)
    used = [False] * len(k0)
    chains = []

    def walk(start):
        nodes, segs, cur = [start], [], start
        while True:
            nxt = next((s for s in adj[cur] if not used[s]), None)
            if nxt is None:
                return nodes, segs
            used[nxt] = True
            cur = k1[nxt] if k0[nxt] == cur else k0[nxt]
            segs.append(nxt)
            nodes.append(cur)

    for node, segs in adj.items():
        if len(segs) % 2 == 1:
            while any(not used[s] for s in segs):
                chains.append(walk(node))
    for s in range(len(k0)):
        if not used[s]:
            chains.append(walk(k0[s]))
    return chains


def zero_crossing_chains(scene: Scene, s: np.ndarray, face_mask: np.ndarray | None = None) -> list:
    """Chains of the zero set of the vertex scalar ``s`` (linear on faces), through faces in ``face_mask``.

    Returns
    -------
    list of (P (m, 3), seg_faces (m - 1,))
        Points on mesh edges and the face holding each segment between consecutive points.
    """
    V, F = scene.V, scene.F
    s = np.where(s == 0, 1e-300, s)  # zeros count as positive: every crossing face has exactly two crossing edges
    pos = s[F] > 0
    npos = pos.sum(1)
    cross = (npos == 1) | (npos == 2)
    cross &= np.all(np.isfinite(s[F]), axis=1)
    if face_mask is not None:
        cross &= face_mask
    fid = np.nonzero(cross)[0]
    if fid.size == 0:
        return []
    Fc, Pc = F[fid], pos[fid]
    ends = []  # per crossing face, its two crossing edges (a < b)
    for k in range(3):
        a, b = Fc[:, k], Fc[:, (k + 1) % 3]
        ends.append((np.minimum(a, b), np.maximum(a, b), Pc[:, k] != Pc[:, (k + 1) % 3]))
    ea = np.stack([e[0] for e in ends], 1)
    eb = np.stack([e[1] for e in ends], 1)
    ex = np.stack([e[2] for e in ends], 1)
    order = np.argsort(~ex, axis=1, kind="stable")[:, :2]  # the two crossing edges first
    rows = np.arange(len(fid))[:, None]
    A, B = ea[rows, order], eb[rows, order]  # (nc, 2)
    n = len(V)
    keys = A * n + B
    # The crossing point of edge (a, b) computed the same way (a < b) from both of its faces.
    sa, sb = s[A], s[B]
    t = sa / (sa - sb)
    P = V[A] + t[..., None] * (V[B] - V[A])  # (nc, 2, 3)
    point_of = {}
    for key, p in zip(keys.ravel().tolist(), P.reshape(-1, 3)):
        point_of.setdefault(key, p)
    out = []
    for nodes, segs in chain_segments(keys[:, 0], keys[:, 1]):
        out.append((np.array([point_of[k] for k in nodes]), fid[np.asarray(segs, dtype=np.int64)]))
    return out


def densify(P: np.ndarray, seg_faces: np.ndarray, cam: Camera, step_px: float):
    """Resample a chain (points, face of each segment): consecutive points at most ``step_px`` apart in the image.

    Returns the points and the face of each point (that of its outgoing segment; the last point takes the last one's).
    """
    q = cam.project(P)
    L = np.linalg.norm(np.diff(q, axis=0), axis=1)
    L = np.where(np.isfinite(L), L, 0.0)
    cnt = np.maximum(1, np.ceil(L / step_px).astype(np.int64))
    k = np.repeat(np.arange(len(cnt)), cnt)
    j = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    t = (j / cnt[k])[:, None]
    Pn = np.vstack([P[k] + t * (P[k + 1] - P[k]), P[-1:]])
    fn = np.concatenate([seg_faces[k], seg_faces[-1:]])
    return Pn, fn


def polylines_from_chains(scene: Scene, chains: list, kind: str, step_px: float, hidden: bool) -> list:
    """Polylines of ``kind`` from chains ``(P (m, 3), seg_faces (m - 1,))``, densified, hidden parts removed."""
    out = []
    for P, seg_faces in chains:
        if len(P) < 2:
            continue
        Pn, fn = densify(P, seg_faces, scene.cam, step_px)
        poly = scene.polyline(kind, Pn, fn)
        out.extend(split_hidden(scene, poly, occluding=(kind == "occluding")) if hidden else [poly])
    return out


def boundary_chains(F: np.ndarray, key: str | None = None) -> list:
    """Boundary loops of a mesh: list of (vertex ids (m,), face of each boundary edge (m - 1,)).

    Closed loops end at their first vertex. Cached per ``F`` (:func:`workbench.core.cache.per_mesh`; ``key``: its
    :func:`workbench.core.cache.digest` if known).
    """
    F = np.asarray(F, dtype=np.int64)
    return list(per_mesh("boundary", (key or digest(F),), lambda: tuple(_boundary_chains(F))))


def _boundary_chains(F: np.ndarray) -> list:
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    fid = np.tile(np.arange(len(F)), 3)
    key = np.minimum(E[:, 0], E[:, 1]) * (F.max() + 1) + np.maximum(E[:, 0], E[:, 1])
    u, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    b = cnt[inv.ravel()] == 1
    Eb, fb = E[b], fid[b]
    return [(np.asarray(nodes, dtype=np.int64), fb[np.asarray(segs, dtype=np.int64)])
            for nodes, segs in chain_segments(Eb[:, 0], Eb[:, 1])]

