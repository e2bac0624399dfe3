"""Depth lift: edited 2D landmarks at frame t0 -> 3D targets for the identity mesh (paper sec. 6).

For a landmark k with vertex v at frame t0 (camera ``X = R (I + E_t0)[v] + t``):

1. its 2D target is the model's projection plus the user's displacement,
   ``u^ = fitted_k + (l^_k - l_k)``: the edit moves the landmark by what the
   user drew, and the fitting residual D_t0 = l_k - fitted_k is *not* baked
   into the identity (it is frame-specific; baking it in would put one
   frame's fitting error into every frame). The texture the renderer maps
   onto the mesh carries the real feature along by the same displacement, so
   the rendered feature lands on the stroke;
2. it keeps the depth Z of the unedited vertex (the paper's estimate, exact
   for a displacement parallel to the image plane, best on a frontal frame):
   ``X^ = ((u^ - c) Z / f, Z)``;
3. back to model space: ``V^ = R^T (X^ - t)``;
4. the expression removed: ``I~ = V^ - E_t0[v]``.

Sign convention: with ``V_t = I + E_t`` (eq. 3, E_t the offset of the
expressive face from the neutral one) the identity-space target is
``V^ - E_t``. The paper writes ``l~ = l^ + E_t``: the same thing with E_t
taken as the offset back to the neutral face (``I - V_t``). A test checks it:
the same identity edit drawn on a smiling frame and on a neutral frame gives
the same I^.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.fitting.performance import Performance
from workbench.transfer.solvers import Constraints


@dataclass
class LandmarkTargets:
    """Identity-space targets of the landmarks' surface points at t0 (one per distinct landmark vertex).

    Attributes
    ----------
    vertices : (m,) int
        Distinct landmark vertices (all landmarks with a vertex; edited or not).
    targets : (m, 3) float
        Identity-space positions of the surface points, mm: the lifted edit for
        edited landmarks, the unedited position for the others.
    edited : (m,) bool
    landmarks : (m,) int
        One landmark index per vertex (the first if several share it).
    targets_2d : (68, 2) float
        The 2D targets at t0 (pixels): the surface point's projection plus
        ``edited - detected``; NaN for landmarks without a vertex.
    points : Constraints
        The surface points (:func:`landmark_surface_points`).
    """

    vertices: np.ndarray
    targets: np.ndarray
    edited: np.ndarray
    landmarks: np.ndarray
    targets_2d: np.ndarray
    points: Constraints

    def subset(self, keep: np.ndarray) -> "LandmarkTargets":
        """The targets of the rows ``keep`` (m,) bool."""
        return LandmarkTargets(self.vertices[keep], self.targets[keep], self.edited[keep], self.landmarks[keep],
                               self.targets_2d, Constraints(self.points.faces[keep], self.points.bary[keep]))


def landmark_surface_points(perf: Performance, t0: int, I: np.ndarray) -> tuple[np.ndarray, np.ndarray, Constraints]:
    """Where each landmark of frame ``t0`` lies on the identity surface ``I`` (N, 3).

    A detector's landmark is not its SFM vertex: the fit places it at the vertex plus the detector's
    offset (:attr:`Performance.landmark_offsets`, mm, model frame). An edit drawn on the feature
    must move the surface *there*, not a vertex a few millimetres away (a raised brow would rise
    less where the brow is seen), so the constraint is the point of ``I`` nearest to the vertex plus
    its offset. Landmarks without an offset (the sliding jaw points) stay on their vertices.

    Returns
    -------
    landmarks : (m,) int
        One landmark per distinct vertex (the first if several share it).
    vertices : (m,) int
    points : Constraints
        The m surface points (faces, barycentric coordinates on ``perf.triangles``).
    """
    import igl

    F = perf.triangles
    lv = perf.landmark_vertices[t0]
    has = np.flatnonzero(lv >= 0)
    vertices, first = np.unique(lv[has], return_index=True)
    landmarks = has[first]
    points = Constraints.at_vertices(vertices, F)
    off = perf.landmark_offsets[landmarks]
    moved = np.flatnonzero(np.any(off != 0, axis=1))
    if moved.size:
        P = I[vertices[moved]] + off[moved]
        _, faces, C = igl.point_mesh_squared_distance(P, I, F)
        faces = np.asarray(faces, dtype=np.int64).ravel()
        tri = I[F[faces]]
        bary = igl.barycentric_coordinates(np.asarray(C, dtype=np.float64), tri[:, 0].copy(), tri[:, 1].copy(),
                                           tri[:, 2].copy())
        points.faces[moved], points.bary[moved] = faces, np.clip(bary, 0.0, 1.0) / np.clip(bary, 0.0, 1.0).sum(1, keepdims=True)
    return landmarks, vertices, points


def lift_edit(perf: Performance, t0: int, landmarks: np.ndarray, edited_landmarks: np.ndarray,
              edited: np.ndarray, identity_vertices: np.ndarray | None = None,
              expression_basis: np.ndarray | None = None) -> LandmarkTargets:
    """Lift a 2D landmark edit at frame ``t0`` to identity-space vertex targets.

    Parameters
    ----------
    perf : Performance
    t0 : int
    landmarks, edited_landmarks : (68, 2) float
        The landmarks the sketch was matched to and their edited positions (pixels).
    edited : (68,) bool
    identity_vertices : (N, 3) float, optional
        Identity to edit (default the Performance's; a refinement passes the current I^).
    expression_basis : (E, N, 3) float, optional
        Expression shapes whose offset is removed from the target (default the
        Performance's; expression transfer passes the shapes carried over to I^).

    Returns
    -------
    LandmarkTargets

    Raises
    ------
    ValueError
        If frame t0 is invalid or an edited landmark is not finite.
    """
    if not perf.valid[t0]:
        raise ValueError(f"frame {t0} has no fit")
    edited = np.asarray(edited, bool)
    delta = np.asarray(edited_landmarks, float) - np.asarray(landmarks, float)
    if not np.all(np.isfinite(delta[edited])):
        raise ValueError("edited landmarks contain NaN or infinite coordinates")
    I = perf.identity_vertices if identity_vertices is None else identity_vertices
    F = perf.triangles
    E0 = np.tensordot(perf.expression[t0], perf.expression_basis, axes=1)  # the fitted frame's offset
    E = E0 if expression_basis is None else np.tensordot(perf.expression[t0], expression_basis, axes=1)
    R, t, f, c = perf.rotation[t0], perf.translation[t0], perf.focal, perf.principal_point
    lms, verts, points = landmark_surface_points(perf, t0, I)
    S = points.points(I, F)
    X = (S + points.points(E0, F)) @ R.T + t
    u = perf.project(X)
    # Landmarks sharing a vertex (two jaw points on one outline vertex) share its target: the mean of
    # their displacements.
    lv = perf.landmark_vertices[t0]
    row = np.searchsorted(verts, lv[lv >= 0])
    ids = np.flatnonzero(lv >= 0)
    d = np.zeros((verts.size, 2))
    np.add.at(d, row, np.where(edited[ids, None], delta[ids], 0.0))
    d /= np.bincount(row, minlength=verts.size)[:, None]
    ed = np.zeros(verts.size, bool)
    np.logical_or.at(ed, row, edited[ids])
    targets_2d = np.full((68, 2), np.nan)
    targets_2d[ids] = u[row] + np.where(edited[ids, None], delta[ids], 0.0)
    # Keep the unedited depth, unproject, back to model space, remove the expression.
    Z = X[:, 2:3]
    Xh = np.column_stack([(u + d - c) * Z / f, Z])
    lifted = (Xh - t) @ R - points.points(E, F)
    targets = np.where(ed[:, None], lifted, S)
    return LandmarkTargets(verts, targets, ed, lms, targets_2d, points)
