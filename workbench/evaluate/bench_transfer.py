"""``workbench bench transfer``: the three transfer methods on a real sketch, beside the paper's row.

d18 is fitted, a sketch (bigger mouth, raised eyebrow, wider jaw) is drawn on
frame 40 and mapped, then each method deforms the identity. Reported per
method: landmark residual at t0 (px), boundary residual (mm, over the
vertices that stay fixed), smoothness (Dirichlet energy of the displacement
with the cotangent Laplacian, and the deformation-gradient variation over
adjacent triangles), flipped triangles, and the time to prepare (assembly +
factorisation) and to solve.
"""

from __future__ import annotations

import time

import numpy as np

#: The paper's Table 2, "Deform Transfer" row (ms, i7-6700K).
PAPER_MS = {360: 3.1, 480: 3.1, 720: 3.4, 1080: 3.5}


def demo_edit(perf, t0: int = 40):
    """The bench's sketch on frame t0, mapped: bigger mouth, raised right brow, wider jaw."""
    from workbench.sketch.sketch_edit import map_sketch
    from workbench.sketch.strokes import Sketch, Stroke

    L = perf.landmarks[t0]
    c = L[48:68].mean(0)
    face_c = L[[0, 16]].mean(0)
    strokes = [(L[48:55] - c) * 1.2 + c, (np.r_[L[54:60], L[48:49]] - c) * 1.2 + c, L[17:22] + [0.0, -8.0],
               (L[0:17] - face_c) * [1.08, 1.0] + face_c]
    w, h = (int(v) for v in perf.image_size)
    return map_sketch(L, Sketch(t0, (w, h), tuple(Stroke(s) for s in strokes)))


def bench_edit(perf, t0: int, model) -> tuple:
    """The bench's sketch (:func:`demo_edit`) on frame t0 and its identity edit: (SketchEdit, IdentityEdit)."""
    from workbench.transfer.identity_edit import transfer_edit

    sk = demo_edit(perf, t0)
    return sk, transfer_edit(perf, t0, sk.landmarks, sk.edited_landmarks, sk.edited, model.boundary_loop)


def solve_times(edit, repeats: int = 50, method: str = "dt"):
    """Seconds (repeats,) of repeated solves for an edit's constraints after one preparation; and the solver.

    The per-frame share of deformation transfer ("one solve"): assembly and factorisation are done
    once per edit, a new set of targets costs one solve.
    """
    from workbench.transfer.solvers import Constraints, make_solver

    solver = make_solver(method)
    solver.prepare(edit.identity_vertices, edit.triangles, Constraints(edit.constraint_faces, edit.constraint_bary),
                   edit.fixed_vertices)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        solver.solve(edit.targets)
        times.append(time.perf_counter() - t0)
    return np.array(times), solver


def edited_video(name: str, model, perf=None) -> dict:
    """Fit a video of ../shared/data/videos, map the bench sketch on its most frontal frame, transfer it.

    Parameters
    ----------
    name : str
        File name in ../shared/data/videos.
    model : MorphableModel
    perf : Performance, optional
        The video's fit when the caller already has it (then it is not fitted again).

    Returns
    -------
    dict
        ``name``, ``video`` (path), ``perf`` (Performance), ``edit`` (IdentityEdit), ``t0`` (the frame).
    """
    from workbench.core.camera import head_angles
    from workbench.core.paths import shared_dir
    from workbench.fitting.fit_video import fit_file

    video = shared_dir() / "data" / "videos" / name
    if perf is None:
        perf = fit_file(video, model=model)[0].performance
    ang = np.abs(head_angles(perf.rotation))
    t0 = int(np.argmin(np.where(perf.trusted, ang[:, 0] + ang[:, 1], np.inf)))  # confident frames only
    _, edit = bench_edit(perf, t0, model)
    return {"name": name, "video": video, "perf": perf, "edit": edit, "t0": t0}


def smoothness(I: np.ndarray, Ih: np.ndarray, F: np.ndarray) -> tuple[float, float]:
    """Dirichlet energy of the displacement (mm^2) and mean |Q_i - Q_j|_F over adjacent triangles."""
    import igl

    from workbench.transfer.solvers import deformation_gradient_operator, fourth_vertices, triangle_adjacency

    D = Ih - I
    Lc = igl.cotmatrix(I, F)
    dirichlet = float(-np.einsum("ij,ij->", D, Lc @ D) / 2)
    G = deformation_gradient_operator(I, F)
    Q = (G @ np.vstack([Ih, fourth_vertices(Ih, F)])).reshape(-1, 3, 3)
    pairs = triangle_adjacency(F)
    variation = float(np.linalg.norm(Q[pairs[:, 0]] - Q[pairs[:, 1]], axis=(1, 2)).mean())
    return dirichlet, variation


def run(args) -> int:
    from workbench.core.paths import demo_video
    from workbench.fitting.fit_video import fit_file
    from workbench.model.sfm import load_model
    from workbench.transfer.identity_edit import reprojection_residual, transfer_edit
    from workbench.transfer.solvers import METHODS

    t_start = time.perf_counter()
    model = load_model()
    perf = fit_file(demo_video(), model=model)[0].performance
    sk = demo_edit(perf)
    print("sketch on d18 frame 40: " + ", ".join(
        "rejected" if m.group is None else sk.groups.names[m.group] for m in sk.matches))
    print(f"\n{'method':11s} {'resid px':>9s} {'bound mm':>9s} {'Dirichlet':>10s} {'dQ':>8s} {'flips':>6s} "
          f"{'prepare ms':>11s} {'solve ms':>9s} {'max disp':>9s}")
    F = perf.triangles
    for method in METHODS:
        edit = transfer_edit(perf, 40, sk.landmarks, sk.edited_landmarks, sk.edited, model.boundary_loop,
                             method=method)
        res, ids = reprojection_residual(perf, edit, 40)
        sel = sk.edited[ids] & ~np.isin(perf.landmark_vertices[40, ids], model.boundary_loop)
        I, Ih = edit.identity_vertices, edit.edited_identity_vertices
        bres = np.abs(Ih[edit.fixed_vertices] - I[edit.fixed_vertices]).max()
        dirichlet, dq = smoothness(I, Ih, F)
        n0 = np.cross(I[F[:, 1]] - I[F[:, 0]], I[F[:, 2]] - I[F[:, 0]])
        n1 = np.cross(Ih[F[:, 1]] - Ih[F[:, 0]], Ih[F[:, 2]] - Ih[F[:, 0]])
        flips = int((np.einsum("ij,ij->i", n0, n1) <= 0).sum())
        # Solve time: the median of repeated solves for the same constraints (after one preparation).
        times, solver = solve_times(edit, args.repeats, method)
        tm = solver.timings
        prep = 1000 * (tm.assemble + tm.factorise + tm.extra.get("response", 0.0))
        print(f"{method:11s} {res[sel].mean():9.3f} {bres:9.1e} {dirichlet:10.2f} {dq:8.4f} {flips:6d} "
              f"{prep:11.1f} {1000 * np.median(times):9.3f} {edit.displacement.max():9.2f}")
        if method == "dt":
            t0 = time.perf_counter()
            solver.backsubstitute(edit.targets)
            print(f"{'':11s} dt through the LU factors (a true back-substitution): "
                  f"{1000 * (time.perf_counter() - t0):.2f} ms; unknowns {tm.extra['unknowns']}, "
                  f"nnz(L+U) {tm.extra['nnz_L+U']}")
    print(f"\npaper, 'deform transfer': {PAPER_MS[360]}-{PAPER_MS[1080]} ms per frame; target <= 2 ms per solve "
          f"after factorisation (dt)")
    print(f"(bench took {time.perf_counter() - t_start:.0f} s)")
    return 0
