"""From a sketch edit to an edited identity I^, and the edit result file (docs/formats.md).

Constraints: where frame t0's landmarks lie on the identity surface (each landmark vertex, moved by
the detector's offset onto the mesh: :func:`~workbench.transfer.lift.landmark_surface_points`).
Edited landmarks get their lifted targets
(:mod:`workbench.transfer.lift`); unedited landmarks keep their identity
position, so unedited features stay where they are, except those of groups
related to an edited group (:func:`related_unedited`), which are left free
to follow the edit.

Fixed set (eq. 9's F(V)): the face-mask boundary, except near an edited jaw
point. The SFM's boundary loop *is* the jaw line (all 34 model-contour
vertices lie on it), so fixing all of it would forbid a wider or rounder
jaw. Boundary vertices within ``jaw_release_mm`` (default 25 mm) of the
vertex of an edited jaw landmark (0-16) are released and follow the
smoothness term; the rest of the boundary stays fixed exactly.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench import __version__
from workbench.core.errors import WorkbenchError
from workbench.core.io import atomic_path, check_performance, read_versioned_npz
from workbench.fitting.performance import Performance
from workbench.transfer.lift import LandmarkTargets, landmark_surface_points, lift_edit
from workbench.transfer.solvers import Constraints, TransferWeights, make_solver

FORMAT = "workbench.identity_edit"
FORMAT_VERSION = 1
#: Face-mask boundary vertices within this distance (mm) of an edited jaw landmark are released, not held
#: fixed (the default of :func:`transfer_edit`'s ``jaw_release_mm``).
JAW_RELEASE_MM = 25.0

ARRAYS = ("identity_vertices", "edited_identity_vertices", "triangles", "constraint_vertices", "constraint_faces",
          "constraint_bary", "targets", "targets_2d", "fixed_vertices", "edited_landmarks", "landmarks")


@dataclass(eq=False)
class IdentityEdit:
    """An edited identity and how it was made.

    Attributes
    ----------
    identity_vertices, edited_identity_vertices : (N, 3) float
        I and I^ (mm).
    triangles : (F, 3) int
    constraint_vertices : (m,) int
        Vertex of each constraint (the largest-weight corner for barycentric ones).
    constraint_faces : (m,) int
    constraint_bary : (m, 3) float
        The constraint points as barycentric points of faces.
    targets : (m, 3) float
        Identity-space targets (mm).
    targets_2d : (68, 2) float
        2D targets at t0 (pixels), NaN for landmarks without a vertex.
    fixed_vertices : (k,) int
        Vertices held exactly.
    landmarks, edited_landmarks : (68, 2) float
        The sketch's landmarks at t0 before and after the edit.
    edited_expression_basis : (E, N, 3) float or None
        The expression shapes carried over to I^ (only with expression
        transfer, :mod:`workbench.transfer.expression_transfer`); None: frames use
        the original E_t.
    meta : dict
        format, version, method, weights, frame, performance_checksum,
        sketch (path or null), released boundary vertices, timings, residuals.
    """

    identity_vertices: np.ndarray
    edited_identity_vertices: np.ndarray
    triangles: np.ndarray
    constraint_vertices: np.ndarray
    constraint_faces: np.ndarray
    constraint_bary: np.ndarray
    targets: np.ndarray
    targets_2d: np.ndarray
    fixed_vertices: np.ndarray
    landmarks: np.ndarray
    edited_landmarks: np.ndarray
    edited_expression_basis: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def frame_vertices(self, perf: Performance, t: int) -> np.ndarray:
        """Camera-space edited mesh of frame t: ``R_t (I^ + E^_t) + t_t``, (N, 3)."""
        return perf.camera_vertices(t, self.edited_identity_vertices, self.edited_expression_basis)

    @property
    def displacement(self) -> np.ndarray:
        """(N,) vertex displacement magnitude, mm."""
        return np.linalg.norm(self.edited_identity_vertices - self.identity_vertices, axis=1)

    def save(self, path: str | os.PathLike) -> None:
        """Write the ``.npz`` atomically."""
        meta = dict(self.meta, format=FORMAT, version=FORMAT_VERSION, software=__version__)
        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as fh:
                optional = {} if self.edited_expression_basis is None else {
                    "edited_expression_basis": np.asarray(self.edited_expression_basis)}
                np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **optional,
                                    **{k: np.asarray(getattr(self, k)) for k in ARRAYS})


def load_identity_edit(path: str | os.PathLike, *, performance_checksum: str | None = None,
                       model=None) -> IdentityEdit:
    """Read an edit result file, checking that its arrays fit together (and, given them, its Performance
    and face model) before any of them reaches a solver or native code.

    Parameters
    ----------
    performance_checksum : str, optional
        The file must have been made for the Performance with this checksum.
    model : FaceModel, optional
        The file must have this model's vertex count and triangles (:func:`check_edit`).

    Raises
    ------
    InputFileError
        Not an identity-edit file; arrays of the wrong shape or type, triangle or vertex indices out
        of range, NaN or infinite values; another Performance or face model.
    """
    from workbench.core.errors import InputFileError

    path = Path(path)
    data, meta = read_versioned_npz(path, FORMAT, FORMAT_VERSION, "identity-edit", ARRAYS)
    if performance_checksum is not None:
        check_performance(meta, performance_checksum, path)
    V = data["identity_vertices"]
    if V.ndim != 2 or V.shape[1] != 3 or not np.issubdtype(V.dtype, np.floating):
        raise InputFileError(path, f"identity_vertices is {V.shape} {V.dtype}, not (N, 3) float")
    n = len(V)
    shapes = {"edited_identity_vertices": (n, 3), "triangles": (None, 3), "constraint_bary": (None, 3),
              "targets": (None, 3), "targets_2d": (68, 2), "landmarks": (68, 2), "edited_landmarks": (68, 2)}
    for name, want in shapes.items():
        got = data[name].shape
        if len(got) != len(want) or any(w is not None and g != w for g, w in zip(got, want)):
            raise InputFileError(path, f"{name} is {got}, but {tuple('n' if w is None else w for w in want)} "
                                       f"is needed with its {n} vertices")
    for name in ("identity_vertices", "edited_identity_vertices", "constraint_bary", "targets"):
        if not np.all(np.isfinite(data[name])):
            raise InputFileError(path, f"{name} contains NaN or infinite values")
    for name in ("triangles", "constraint_vertices", "fixed_vertices"):
        a = data[name]
        if a.size and (not np.issubdtype(a.dtype, np.integer) or a.min() < 0 or a.max() >= n):
            raise InputFileError(path, f"{name} has indices outside 0..{n - 1} (the file's vertices)")
    basis = data.pop("edited_expression_basis", None)
    if basis is not None and (basis.ndim != 3 or basis.shape[1:] != (n, 3) or not np.all(np.isfinite(basis))):
        raise InputFileError(path, f"edited_expression_basis is {basis.shape}, not (E, {n}, 3) finite")
    edit = IdentityEdit(meta=meta, edited_expression_basis=basis, **{k: data[k] for k in ARRAYS})
    if model is not None:
        check_edit(edit, model, path)
    return edit


def check_edit(edit, model, path="identity edit") -> None:
    """Refuse an identity edit that does not belong to ``model``.

    Raises
    ------
    InputFileError
        Vertex count or triangles differ from the model's (made with another face model).
    """
    from workbench.core.errors import InputFileError

    n = model.n_vertices
    for name in ("identity_vertices", "edited_identity_vertices"):
        a = np.asarray(getattr(edit, name))
        if a.shape != (n, 3):
            raise InputFileError(path, f"{name} is {a.shape}, but the face model {model.name} has ({n}, 3): "
                                       "the edit was made with another face model")
        if not np.all(np.isfinite(a)):
            raise InputFileError(path, f"{name} contains NaN or infinite values")
    F = np.asarray(edit.triangles)
    if F.shape != model.triangles.shape or not np.array_equal(F, model.triangles):
        raise InputFileError(path, f"its triangles ({F.shape}) are not the face model's {model.triangles.shape}: "
                                   "the edit was made with another face model")


def related_unedited(edited: np.ndarray, groups=None) -> np.ndarray:
    """(68,) bool: unedited landmarks of groups related to an edited group (and of no edited group).

    A group counts as edited when more than half of its landmarks are (a shared corner alone does not
    make the neighbouring group edited).
    """
    from workbench.model.landmarks import load_groups

    groups = groups or load_groups()
    edited_groups = [n for n, idx in zip(groups.names, groups.indices) if edited[idx].mean() > 0.5]
    free = np.zeros(68, bool)
    for n, idx in zip(groups.names, groups.indices):
        if n not in edited_groups and any(groups.is_related(n, e) for e in edited_groups):
            free[idx] = True
    for n, idx in zip(groups.names, groups.indices):
        if n in edited_groups:
            free[idx] = False
    return free & ~edited


def released_boundary(V: np.ndarray, boundary: np.ndarray, jaw_vertices: np.ndarray,
                      radius: float = JAW_RELEASE_MM) -> np.ndarray:
    """Boundary vertices within ``radius`` mm of any of ``jaw_vertices`` (edited jaw points), (k,) int."""
    if len(jaw_vertices) == 0:
        return np.zeros(0, dtype=np.int64)
    d = np.linalg.norm(V[boundary][:, None, :] - V[np.asarray(jaw_vertices)][None, :, :], axis=2).min(axis=1)
    return boundary[d <= radius]


# Stays whole (about 90 lines): sec. 6 in order (lift, constraint set, released boundary, solve, optional
# expression rounds, record); each step is a function of its own and the rounds re-use the solver.
def transfer_edit(perf: Performance, t0: int, landmarks: np.ndarray, edited_landmarks: np.ndarray,
                  edited: np.ndarray, boundary: np.ndarray, *, method: str = "dt",
                  weights: TransferWeights = TransferWeights(), jaw_release_mm: float = JAW_RELEASE_MM,
                  extra: tuple | None = None, identity_vertices: np.ndarray | None = None,
                  transfer_expression: bool = False, meta: dict | None = None) -> IdentityEdit:
    """Lift a 2D landmark edit at t0 and deform the identity.

    Parameters
    ----------
    perf : Performance
    t0 : int
    landmarks, edited_landmarks : (68, 2) float
        Pixels at t0.
    edited : (68,) bool
    boundary : (B,) int
        The face-mask boundary loop (the fixed set, less released jaw parts).
    method : {"dt", "biharmonic", "arap"}
    weights : TransferWeights
    extra : (Constraints, (k, 3) targets), optional
        More constraint points (refinement of contour lines).
    identity_vertices : (N, 3) float, optional
        The identity to deform (default the Performance's I).
    transfer_expression : bool
        Also carry the expression shapes over to I^ (off by default).

    Raises
    ------
    WorkbenchError
        NaN in the edit, an invalid frame, or a singular system.
    """
    I = perf.identity_vertices if identity_vertices is None else np.asarray(identity_vertices, float)
    F = perf.triangles
    try:
        lt: LandmarkTargets = lift_edit(perf, t0, landmarks, edited_landmarks, edited, I)
    except ValueError as exc:
        raise WorkbenchError(str(exc)) from None
    # Unedited landmarks of groups related to an edited group (the inner lips of an edited outer
    # lip, the other lid of an edited lid) are left free: they follow the edit smoothly, as in the
    # paper, where only modified landmarks are constrained. All other unedited landmarks are pinned.
    free = related_unedited(np.asarray(edited, bool))
    keep = ~free[lt.landmarks] | lt.edited
    lt = lt.subset(keep)
    cons = lt.points
    targets = lt.targets
    if extra is not None:
        ec, et = extra
        cons = Constraints(np.r_[cons.faces, ec.faces], np.r_[cons.bary, ec.bary])
        targets = np.r_[targets, np.asarray(et, float)]
    if not np.all(np.isfinite(targets)):
        raise WorkbenchError("constraint targets contain NaN or infinite values")
    jaw = np.zeros(len(lt.landmarks), bool)
    jaw[lt.landmarks < 17] = True
    released = released_boundary(I, boundary, lt.vertices[jaw & lt.edited], jaw_release_mm)
    fixed = np.setdiff1d(boundary, released)
    # A constrained vertex that is also fixed keeps its fixed position.
    solver = make_solver(method, weights)
    solver.prepare(I, F, cons, fixed)
    I_hat = solver.solve(targets)
    if not np.all(np.isfinite(I_hat)):
        raise WorkbenchError(f"the {method} solve produced non-finite vertices")
    tm = solver.timings
    achieved = cons.points(I_hat, F)
    B_hat = None
    if transfer_expression:
        from workbench.transfer.expression_transfer import transfer_expressions

        # The carried-over shapes depend on I^ and the lift removes their offset at t0: two fixed-point
        # rounds (each a cheap re-solve for the same constraints) bring the t0 residual back down.
        for _ in range(2):
            B_hat = transfer_expressions(I, I_hat, F, perf.expression_basis)
            lt2 = lift_edit(perf, t0, landmarks, edited_landmarks, edited, I, B_hat)
            lt2_targets = lt2.targets[keep]  # the same constraints as above, less the free landmarks
            targets = np.r_[lt2_targets, targets[len(lt2_targets):]]
            I_hat = solver.solve(targets)
        achieved = cons.points(I_hat, F)
    info = dict(meta or {})
    info.update(method=method, weights=weights.__dict__, frame=int(t0), jaw_release_mm=jaw_release_mm,
                transfer_expression=bool(transfer_expression),
                released_boundary=[int(v) for v in released], n_constraints=int(len(targets)),
                n_edited_constraints=int(lt.edited.sum()),
                timings={"assemble_s": tm.assemble, "factorise_s": tm.factorise, "solve_s": tm.solve,
                         **{(k + "_s" if k == "response" else k): v
                            for k, v in tm.extra.items()}},
                constraint_residual_mm=float(np.linalg.norm(achieved - targets, axis=1).mean()))
    return IdentityEdit(
        identity_vertices=I, edited_identity_vertices=I_hat, triangles=F,
        constraint_vertices=cons.nearest_vertices(F), constraint_faces=cons.faces, constraint_bary=cons.bary,
        targets=targets, targets_2d=lt.targets_2d, fixed_vertices=fixed,
        landmarks=np.asarray(landmarks, float), edited_landmarks=np.asarray(edited_landmarks, float),
        edited_expression_basis=B_hat, meta=info)


def edit_identity(perf: Performance, sketch_edit, boundary: np.ndarray, *, method: str = "dt",
                  weights: TransferWeights = TransferWeights(), jaw_release_mm: float = JAW_RELEASE_MM,
                  transfer_expression: bool = False, previous: IdentityEdit | None = None,
                  meta: dict | None = None) -> IdentityEdit:
    """The identity edit of a sketch edit: the one sketch-to-identity step (paper sec. 6).

    ``workbench edit``, the window's Apply, the stream and :func:`workbench.edit_identity` all come
    through here. It lifts the sketch edit's landmarks at its frame t0 (:func:`transfer_edit`), keeps
    the contour refinements of ``previous`` (their constraints go in again and their record is carried
    over, so they can still be undone one by one), and records the checksum of the Performance the
    sketch was made for and the landmark residual of the result.

    Parameters
    ----------
    perf : Performance
    sketch_edit : SketchEdit
        From :func:`workbench.sketch.sketch_edit.map_strokes` or :func:`~workbench.sketch.sketch_edit.load_sketch_edit`.
    boundary : (B,) int
        The face model's mask boundary loop (``model.boundary_loop``).
    method : str
        A transfer-solver plugin: ``dt`` (the paper's), ``biharmonic``, ``arap``.
    weights : TransferWeights
    jaw_release_mm : float
    transfer_expression : bool
        Also carry the expression shapes over to I^.
    previous : IdentityEdit, optional
        The edit this one replaces; its contour refinements are kept.
    meta : dict, optional
        More entries for the edit's ``meta``.

    Returns
    -------
    IdentityEdit
        ``meta["residual_px_edited"]`` is the mean pixel distance at t0 between the edited landmarks
        (off the mask boundary) and their targets.
    """
    sk = sketch_edit
    extra = None
    refinements = list(previous.meta.get("refinements", [])) if previous is not None else []
    if refinements:
        k = sum(int(r["constraints"]) for r in refinements)
        extra = (Constraints(previous.constraint_faces[-k:], previous.constraint_bary[-k:]), previous.targets[-k:])
    info = {"performance_checksum": sk.performance_checksum} if sk.performance_checksum else {}
    info.update(meta or {})
    edit = transfer_edit(perf, sk.frame, sk.landmarks, sk.edited_landmarks, sk.edited, boundary, method=method,
                         weights=weights, jaw_release_mm=jaw_release_mm, extra=extra,
                         transfer_expression=transfer_expression, meta=info)
    if refinements:
        edit.meta["refinements"] = refinements
    res, ids = reprojection_residual(perf, edit, sk.frame)
    on_boundary = np.isin(perf.landmark_vertices[sk.frame, ids], boundary)
    sel = np.asarray(sk.edited, bool)[ids] & ~on_boundary
    edit.meta["residual_px_edited"] = float(res[sel].mean()) if sel.any() else 0.0
    edit.meta["residual_px_unedited"] = float(res[~np.asarray(sk.edited, bool)[ids]].mean()) if len(ids) else 0.0
    return edit


def reprojection_residual(perf: Performance, edit: IdentityEdit, t0: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel distance at t0 between each landmark's surface point on V^_t0 and its 2D target; and the
    landmark ids (one per distinct landmark vertex, :func:`~workbench.transfer.lift.landmark_surface_points`)."""
    ids, _, points = landmark_surface_points(perf, t0, edit.identity_vertices)
    X = points.points(edit.frame_vertices(perf, t0), perf.triangles)
    return np.linalg.norm(perf.project(X) - edit.targets_2d[ids], axis=1), ids
