"""Contour-based refinement (paper sec. 7): erase a line of the contour map, redraw it, re-solve.

1. The erased region (a polygon, or a stroke with a width, in the view's
   pixels) selects contour points; the longest run of consecutive erased
   points on one polyline is the line being redrawn.
2. That run is fitted to the new stroke by the landmark-deformation method
   of the sketch stage (eq. 7: position term plus the angle shape prior),
   in units of the run's length.
3. Each fitted point keeps its camera depth in that view and is unprojected;
   as the contour map shows the neutral identity in model space, the result
   is directly an identity-space target.
4. The points become barycentric constraints (their faces and barycentric
   coordinates on the mesh) added to the edit's constraints, and the
   identity is solved again from I with larger smoothness and identity
   weights (:data:`REFINE_WEIGHTS`), as the paper prescribes when more
   constraints are added.

Refinements accumulate: ``meta["refinements"]`` lists how many constraints
each added, and :func:`undo_refinement` removes the last one's and re-solves.
"""

from __future__ import annotations

import numpy as np

from workbench.core.errors import WorkbenchError
from workbench.sketch.deform import deform_group
from workbench.sketch.keypoints import resample
from workbench.transfer.identity_edit import IdentityEdit
from workbench.transfer.solvers import Constraints, TransferWeights, make_solver

#: Weights of the refinement solve: smoothness and identity raised (sec. 7), landmarks as before.
REFINE_WEIGHTS = TransferWeights(smooth=4.0, identity=0.4, landmark=1.0)


def erased_mask(points2d: np.ndarray, *, polygon: np.ndarray | None = None, stroke: np.ndarray | None = None,
                width: float = 10.0) -> np.ndarray:
    """(n,) bool: points inside ``polygon`` (k, 2), or within ``width / 2`` px of ``stroke`` (m, 2).

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.contours import erased_mask
    >>> points = np.array([[0.0, 0.0], [5.0, 1.0], [5.0, 8.0], [20.0, 0.0]])
    >>> erased_mask(points, stroke=np.array([[0.0, 0.0], [10.0, 0.0]]), width=4)  # a 4 px eraser along y = 0
    array([ True,  True, False, False])
    >>> erased_mask(points, polygon=np.array([[-1.0, -1.0], [6.0, -1.0], [6.0, 9.0], [-1.0, 9.0]]))
    array([ True,  True,  True, False])
    """
    import cv2

    if polygon is not None:
        poly = np.asarray(polygon, np.float32).reshape(-1, 1, 2)
        return np.array([cv2.pointPolygonTest(poly, (float(x), float(y)), False) >= 0 for x, y in points2d])
    if stroke is None or len(stroke) < 2:
        raise WorkbenchError("an erase region needs a polygon or a stroke of at least two points")
    s = np.asarray(stroke, float)
    a, b = s[:-1], s[1:]
    ab = b - a
    t = np.clip(np.einsum("pkd,kd->pk", points2d[:, None, :] - a[None], ab) / np.maximum((ab**2).sum(1), 1e-12),
                0, 1)
    d = np.linalg.norm(points2d[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)
    return d <= width / 2.0


def select_run(polylines: list, erase: dict) -> tuple:
    """The polyline and index range of the longest run of erased points.

    Parameters
    ----------
    polylines : list of Polyline
    erase : dict
        ``{"polygon": [[x, y], ...]}`` or ``{"stroke": [[x, y], ...], "width": px}``.

    Returns
    -------
    (Polyline, start, stop)

    Raises
    ------
    WorkbenchError
        If the region covers no contour point.
    """
    best = (None, 0, 0)
    for line in polylines:
        m = erased_mask(line.points2d, polygon=erase.get("polygon"), stroke=erase.get("stroke"),
                        width=float(erase.get("width", 10.0)))
        k = 0
        while k < len(m):
            if m[k]:
                j = k
                while j < len(m) and m[j]:
                    j += 1
                if j - k > best[2] - best[1]:
                    best = (line, k, j)
                k = j
            else:
                k += 1
    if best[0] is None or best[2] - best[1] < 2:
        raise WorkbenchError("the erase region covers no contour line (need at least two contour points)")
    return best


#: The redrawn line's points farther than this (view pixels) from the erased run hold their place.
HOLD_GAP_PX = 30.0
#: Every this many of them becomes a constraint (the points are about 2 px apart).
HOLD_EVERY = 4


def held_points(line, a: int, b: int, gap_px: float = HOLD_GAP_PX, every: int = HOLD_EVERY) -> np.ndarray:
    """Indices of the points of ``line`` outside the erased run ``a:b`` that are held in place.

    Those farther than ``gap_px`` from every erased point, one in ``every``; the
    gap lets the line bend from its held part to the redrawn one smoothly.
    """
    q = line.points2d
    d = np.linalg.norm(q[:, None, :] - q[None, a:b, :], axis=2).min(axis=1)
    far = np.flatnonzero(d > gap_px)
    return far[::max(int(every), 1)]


def refine(edit: IdentityEdit, cam, polylines: list, erase: dict, stroke: np.ndarray, *,
           weights: TransferWeights = REFINE_WEIGHTS, shape_weight: float = 0.05,
           hold_gap_px: float | None = HOLD_GAP_PX) -> IdentityEdit:
    """One refinement: the erased run redrawn along ``stroke`` (m, 2) view pixels, the identity re-solved.

    Parameters
    ----------
    edit : IdentityEdit
        The current edit; ``polylines`` must have been extracted from its
        ``edited_identity_vertices`` with camera ``cam``.
    cam : workbench.core.camera.Camera
    polylines : list of Polyline
    erase : dict
        See :func:`select_run`.
    stroke : (m, 2) float
        The redrawn line (at least two points).
    hold_gap_px : float or None
        The rest of the redrawn line, beyond this distance from the erased run, is held where it is
        (:func:`held_points`), so that what the user did not erase does not move. None: not held.

    Returns
    -------
    IdentityEdit
        A new edit with the refinement's constraints appended.
    """
    stroke = np.asarray(stroke, float).reshape(-1, 2)
    if len(stroke) < 2 or not np.all(np.isfinite(stroke)) or np.ptp(stroke, axis=0).max() == 0:
        raise WorkbenchError("the redrawn stroke needs at least two distinct, finite points")
    line, a, b = select_run(polylines, erase)
    g = line.points2d[a:b]
    n = len(g)
    # eq. 7 in units of the run's length, both stroke directions tried as in the sketch stage
    unit = max(float(np.linalg.norm(np.diff(g, axis=0), axis=1).sum()), 1e-6)
    keys = resample(stroke, n)
    if np.linalg.norm(keys[::-1] - g, axis=1).mean() < np.linalg.norm(keys - g, axis=1).mean():
        keys = keys[::-1]
    fitted, _, _ = deform_group((keys - g[0]) / unit, (g - g[0]) / unit, weight=shape_weight)
    fitted = fitted * unit + g[0]
    # keep each point's depth in this view, unproject, back to model (= identity) space
    F = edit.triangles
    P = np.einsum("nk,nkd->nd", line.bary[a:b], edit.edited_identity_vertices[F[line.faces[a:b]]])
    X = P @ cam.R.T + cam.t
    if np.any(X[:, 2] <= 0):
        raise WorkbenchError("the view has the face behind the camera")
    if cam.orthographic:
        Xh = np.column_stack([(fitted - cam.c) / cam.scale, X[:, 2]])
    else:
        Xh = np.column_stack([(fitted - cam.c) * X[:, 2:3] / cam.f, X[:, 2]])
    targets = (Xh - cam.t) @ cam.R
    new_faces, new_bary = line.faces[a:b], line.bary[a:b]
    held = held_points(line, a, b, hold_gap_px) if hold_gap_px is not None else np.zeros(0, np.int64)
    if len(held):  # their surface points now, in identity space
        new_faces, new_bary = np.r_[new_faces, line.faces[held]], np.r_[new_bary, line.bary[held]]
        targets = np.r_[targets, np.einsum("nk,nkd->nd", line.bary[held],
                                           edit.edited_identity_vertices[F[line.faces[held]]])]
    faces = np.r_[edit.constraint_faces, new_faces]
    bary = np.r_[edit.constraint_bary, new_bary]
    all_targets = np.r_[edit.targets, targets]
    meta = dict(edit.meta)
    meta["refinements"] = list(meta.get("refinements", [])) + [
        {"constraints": int(len(new_faces)), "redrawn": int(n), "held": int(len(held)), "kind": line.kind,
         "view": cam.to_dict(), "weights": weights.__dict__}]
    return _solve(edit, faces, bary, all_targets, weights, meta)


def undo_refinement(edit: IdentityEdit, weights: TransferWeights | None = None) -> IdentityEdit:
    """Remove the last refinement's constraints and re-solve."""
    steps = list(edit.meta.get("refinements", []))
    if not steps:
        raise WorkbenchError("the edit has no refinement to undo")
    k = steps.pop()["constraints"]
    meta = dict(edit.meta, refinements=steps)
    w = weights or (TransferWeights(**steps[-1]["weights"]) if steps else TransferWeights(**edit.meta["weights"]))
    return _solve(edit, edit.constraint_faces[:-k], edit.constraint_bary[:-k], edit.targets[:-k], w, meta)


def _solve(edit: IdentityEdit, faces, bary, targets, weights: TransferWeights, meta: dict) -> IdentityEdit:
    cons = Constraints(np.asarray(faces, np.int64), np.asarray(bary, float))
    solver = make_solver("dt", weights)
    # solved once: no response matrix (it would cost one back-substitution per constraint)
    solver.prepare(edit.identity_vertices, edit.triangles, cons, edit.fixed_vertices, response=False)
    I_hat = solver.solve(np.asarray(targets, float))
    meta["constraint_residual_mm"] = float(np.linalg.norm(cons.points(I_hat, edit.triangles) - targets,
                                                          axis=1).mean())
    return IdentityEdit(
        identity_vertices=edit.identity_vertices, edited_identity_vertices=I_hat, triangles=edit.triangles,
        constraint_vertices=cons.nearest_vertices(edit.triangles), constraint_faces=cons.faces,
        constraint_bary=cons.bary, targets=np.asarray(targets, float), targets_2d=edit.targets_2d,
        fixed_vertices=edit.fixed_vertices, landmarks=edit.landmarks, edited_landmarks=edit.edited_landmarks,
        edited_expression_basis=edit.edited_expression_basis, meta=meta)
