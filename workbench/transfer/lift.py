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


@dataclass
class LandmarkTargets:
    """Identity-space targets of the landmark vertices at t0.

    Attributes
    ----------
    vertices : (m,) int
        Distinct landmark vertices (all landmarks with a vertex; edited or not).
    targets : (m, 3) float
        Identity-space positions, mm: the lifted edit for edited landmarks,
        the unedited identity position for the others.
    edited : (m,) bool
    landmarks : (m,) int
        One landmark index per vertex (the first if several share it).
    targets_2d : (68, 2) float
        The 2D targets at t0 (pixels): ``fitted + (edited - detected)``; NaN
        for landmarks without a vertex.
    """

    vertices: np.ndarray
    targets: np.ndarray
    edited: np.ndarray
    landmarks: np.ndarray
    targets_2d: np.ndarray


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
    E0 = np.tensordot(perf.expression[t0], perf.expression_basis, axes=1)  # the fitted frame's offset
    E = E0 if expression_basis is None else np.tensordot(perf.expression[t0], expression_basis, axes=1)
    R, t, f, c = perf.rotation[t0], perf.translation[t0], perf.focal, perf.principal_point
    lv = perf.landmark_vertices[t0]
    has = lv >= 0
    X = (I[lv[has]] + E0[lv[has]]) @ R.T + t
    u = perf.project(X)
    targets_2d = np.full((68, 2), np.nan)
    targets_2d[has] = u + np.where(edited[has, None], delta[has], 0.0)
    # Keep the unedited depth, unproject, back to model space, remove the expression.
    Z = X[:, 2:3]
    Xh = np.column_stack([(targets_2d[has] - c) * Z / f, Z])
    lifted = (Xh - t) @ R - E[lv[has]]
    lifted = np.where(edited[has, None], lifted, I[lv[has]])
    # Landmarks sharing a vertex (two jaw points on one outline vertex): average their targets.
    verts, first, inverse = np.unique(lv[has], return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    targets = np.zeros((verts.size, 3))
    np.add.at(targets, inverse, lifted)
    counts = np.bincount(inverse, minlength=verts.size)
    targets /= counts[:, None]
    ed = np.zeros(verts.size, bool)
    np.logical_or.at(ed, inverse, edited[has])
    return LandmarkTargets(verts, targets, ed, np.flatnonzero(has)[first], targets_2d)
