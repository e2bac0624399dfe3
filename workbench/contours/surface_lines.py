"""The lines found on the surface: occluding and suggestive contours, boundaries, feature lines (paper sec. 7).

Each is a list of :class:`workbench.contours.polyline.Polyline`, hidden
parts removed (:mod:`workbench.contours.scene`); the silhouette is traced
from the occluding contours and boundaries
(:mod:`workbench.contours.silhouette`).

occluding
    Zero set of ``g = n . v`` (vertex normals ``n``, unit view vectors ``v``
    from the camera to each vertex), ``g`` linear inside each face. A face
    whose vertices change sign holds one segment between the zero crossings of
    its two sign-changing edges (linear interpolation of ``g`` along each
    edge). Segments are chained through their shared edges, which gives
    smooth curves across faces, not jagged chains of mesh edges.
suggestive (DeCarlo et al. 2003)
    Zero set of the radial curvature ``kappa_r = k1 cos^2(phi) + k2 sin^2(phi)``
    (``phi`` between ``w``, the view vector towards the camera projected to the
    tangent plane, and the first principal direction; ``k1, k2`` from
    ``igl.principal_curvature``, positive for convex), kept on front-facing
    faces where ``D_w kappa_r / |w| > threshold / L^2`` (``L`` the mesh's
    bounding-box diagonal, so ``threshold`` is dimensionless and does not
    depend on the mesh's scale). ``D_w kappa_r`` is the face gradient of the
    piecewise-linear ``kappa_r`` dotted with the face's ``w``. Chained like the
    occluding contours, through faces that pass the test only.
boundary
    Every boundary loop (edges with one face) of the mesh, through its vertices.
feature
    Given vertex chains (e.g. the landmark groups), the straight 3D segments
    between consecutive vertices sampled every ``step_px`` pixels and snapped
    to the closest surface point.
"""

from __future__ import annotations

import numpy as np

from workbench.contours.chains import boundary_chains, densify, polylines_from_chains, zero_crossing_chains
from workbench.contours.polyline import Polyline, clean
from workbench.contours.scene import Scene, scene_for, split_hidden
from workbench.core.camera import Camera, normalize

#: Default dimensionless threshold of the suggestive-contour derivative test, ``D_w kappa_r / |w| * L^2``.
SUGGESTIVE_THRESHOLD = 200.0


def occluding_contours(V: np.ndarray, F: np.ndarray, cam: Camera, *, hidden: bool = True, step_px: float = 2.0,
                       scene: Scene | None = None) -> list[Polyline]:
    """Occluding contours: the zero set of ``dot(n, v)``, interpolated inside faces and chained through shared edges.

    Parameters
    ----------
    V : (N, 3) float
    F : (F, 3) int
    cam : Camera
    hidden : bool
        Remove the hidden parts (default); False returns the whole zero set.
    step_px : float
        Maximum image distance between consecutive points.
    scene : Scene, optional
        Precomputed :class:`Scene` of ``(V, F, cam)`` (V, F and cam are then ignored).
    """
    sc = scene_for(V, F, cam, scene)
    g = np.einsum("nc,nc->n", sc.normals, sc.cam.view_dirs(sc.V))
    return clean(polylines_from_chains(sc, zero_crossing_chains(sc, g), "occluding", step_px, hidden))


def radial_curvature(scene: Scene) -> tuple:
    """Per-vertex radial curvature ``kappa_r`` and the tangent view vectors ``w`` (towards the camera)."""
    k1, k2, d1 = scene.curvature
    n = scene.normals
    v = -scene.cam.view_dirs(scene.V)  # towards the camera
    w = v - np.einsum("nc,nc->n", v, n)[:, None] * n
    e1 = normalize(d1 - np.einsum("nc,nc->n", d1, n)[:, None] * n)
    wn = np.linalg.norm(w, axis=1)
    cos = np.einsum("nc,nc->n", w, e1) / np.maximum(wn, 1e-12)
    cos2 = np.clip(cos * cos, 0.0, 1.0)
    return k1 * cos2 + k2 * (1.0 - cos2), w


def _face_gradient(scene: Scene, s: np.ndarray) -> np.ndarray:
    """Gradient (F, 3) of the piecewise-linear vertex scalar ``s`` on each face."""
    V, F = scene.V, scene.F
    N = scene.face_normals
    p = [V[F[:, k]] for k in range(3)]
    e = [p[2] - p[1], p[0] - p[2], p[1] - p[0]]  # edge opposite each vertex, counter-clockwise
    g = sum(s[F[:, k], None] * np.cross(N, e[k]) for k in range(3))
    return g / np.maximum(scene.double_area, 1e-300)[:, None]


def suggestive_contours(V: np.ndarray, F: np.ndarray, cam: Camera, *, threshold: float = SUGGESTIVE_THRESHOLD,
                        hidden: bool = True, step_px: float = 2.0, scene: Scene | None = None) -> list[Polyline]:
    """Suggestive contours (DeCarlo et al. 2003): ``kappa_r = 0`` with ``D_w kappa_r > 0`` on front-facing faces.

    Parameters
    ----------
    threshold : float
        DeCarlo's small-derivative test, dimensionless: a face is kept when
        ``(grad kappa_r . w / |w|) * L^2 > threshold`` with ``L`` the mesh's
        bounding-box diagonal (``grad kappa_r`` the face gradient of the
        piecewise-linear radial curvature, ``w`` the face's view vector
        towards the camera projected to its plane). 0 keeps every positive
        derivative (noisy); the default drops the zero crossings of noise on
        flat and cylindrical parts.
    Other parameters as for :func:`occluding_contours`.
    """
    sc = scene_for(V, F, cam, scene)
    kr, _ = radial_curvature(sc)
    grad = _face_gradient(sc, kr)
    cen = sc.V[sc.F].mean(axis=1)
    v = -sc.cam.view_dirs(cen)
    nf = sc.face_normals
    ndv = np.einsum("fc,fc->f", v, nf)
    w = v - ndv[:, None] * nf
    wn = np.linalg.norm(w, axis=1)
    dw = np.einsum("fc,fc->f", grad, w) / np.maximum(wn, 1e-12)
    keep = (ndv > 0) & (wn > 1e-6) & np.isfinite(dw) & (dw * sc.diag**2 > threshold)
    return clean(polylines_from_chains(sc, zero_crossing_chains(sc, kr, keep), "suggestive", step_px, hidden))


def mesh_boundaries(V: np.ndarray, F: np.ndarray, cam: Camera, *, hidden: bool = True, step_px: float = 2.0,
                    scene: Scene | None = None) -> list[Polyline]:
    """The mesh's boundary loops (edges with a single face) as polylines, hidden parts removed."""
    sc = scene_for(V, F, cam, scene)
    chains = [(sc.V[nodes], faces) for nodes, faces in boundary_chains(sc.F, sc._digests[1])]
    return clean(polylines_from_chains(sc, chains, "boundary", step_px, hidden))


def feature_lines(V: np.ndarray, F: np.ndarray, cam: Camera, vertex_chains: dict, *, hidden: bool = True,
                  step_px: float = 2.0, scene: Scene | None = None) -> list[Polyline]:
    """Polylines through vertex chains, lifted onto the surface.

    Parameters
    ----------
    vertex_chains : dict of name -> sequence of int
        Vertex ids in drawing order; negative ids (undefined landmarks) are
        skipped; repeat the first id at the end for a closed line. Each
        straight 3D segment between consecutive vertices is sampled every
        ``step_px`` pixels and every sample is snapped to its closest point on
        the mesh (``igl.point_mesh_squared_distance``), which gives its face
        and barycentric coordinates.
    """
    import igl

    sc = scene_for(V, F, cam, scene)
    names, samples = [], []
    for name, ids in vertex_chains.items():
        ids = np.asarray(list(ids), dtype=np.int64)
        ids = ids[ids >= 0]
        if len(ids) < 2:
            continue
        P = sc.V[ids]
        names.append(str(name))
        samples.append(densify(P, np.zeros(len(P) - 1, dtype=np.int64), sc.cam, step_px)[0])
    if not samples:
        return []
    _, I, C = igl.point_mesh_squared_distance(np.vstack(samples), sc.V, sc.F)  # one AABB tree for all
    I, C = np.asarray(I, dtype=np.int64).ravel(), np.asarray(C, dtype=np.float64)
    out, k = [], 0
    for name, P in zip(names, samples):
        poly = sc.polyline("feature", C[k:k + len(P)], I[k:k + len(P)], name=name)
        k += len(P)
        out.extend(split_hidden(sc, poly, refine=False) if hidden else [poly])
    return clean(out)


def landmark_feature_chains(model, groups=None, *, skip=("jaw",)) -> dict:
    """Vertex chains of the landmark groups (:func:`workbench.model.landmarks.load_groups`) for :func:`feature_lines`.

    Landmarks without a fixed vertex (the sliding jaw points, the inner mouth
    corners) are left out; groups named in ``skip`` (default the jaw, whose
    line is the silhouette) and groups with fewer than two vertices are dropped.
    """
    from workbench.model.landmarks import load_groups

    groups = groups or load_groups()
    out = {}
    for name, idx in zip(groups.names, groups.indices):
        if name in skip:
            continue
        ids = model.landmark_to_vertex[np.asarray(idx)]
        ids = ids[ids >= 0]
        if len(ids) >= 2:
            out[name] = ids.tolist()
    return out

