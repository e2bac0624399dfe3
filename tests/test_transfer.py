"""Identity deformation transfer (paper sec. 6): lift, solvers, propagation, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.cli import main
from workbench.core.camera import R_FRONTAL, project
from workbench.core.errors import WorkbenchError
from workbench.fitting.performance import Performance
from workbench.model.expressions import expression_basis
from workbench.model.landmarks import load_groups
from workbench.sketch.sketch_edit import map_sketch
from workbench.sketch.strokes import Sketch, Stroke
from workbench.transfer.identity_edit import reprojection_residual, transfer_edit
from workbench.transfer.solvers import Constraints, DeformationTransfer, TransferWeights, make_solver

GROUPS = load_groups()


def _normals(V, F):
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


@pytest.fixture(scope="module")
def d18(d18_fit):
    return d18_fit[0].performance


@pytest.fixture(scope="module")
def real_edit(d18_bench_edit):
    """Enlarged mouth, raised right eyebrow and a wider jaw, drawn on d18 frame 40 and mapped (the bench's sketch)."""
    sk, edit = d18_bench_edit
    assert [GROUPS.names[m.group] for m in sk.matches] == ["upper_outer_lip", "lower_outer_lip", "right_eyebrow",
                                                          "jaw"]
    return sk, edit


def test_empty_edit_returns_the_identity(d18, model):
    L = d18.landmarks[40]
    # ARAP is iterative (local-global): it returns the rest shape only to about a micrometre.
    for method, tol in (("dt", 1e-9), ("biharmonic", 1e-9), ("arap", 1e-3)):
        edit = transfer_edit(d18, 40, L, L, np.zeros(68, bool), model.boundary_loop, method=method)
        assert np.abs(edit.edited_identity_vertices - d18.identity_vertices).max() < tol, method


def test_real_sketch_reaches_its_targets(d18, model, real_edit):
    sk, edit = real_edit
    res, ids = reprojection_residual(d18, edit, 40)
    lv = d18.landmark_vertices[40, ids]
    edited = sk.edited[ids] & ~np.isin(lv, model.boundary_loop)
    print(f"t0 residual: edited {res[edited].mean():.3f} px, unedited {res[~sk.edited[ids]].mean():.3f} px; "
          f"max displacement {edit.displacement.max():.2f} mm")
    assert edited.sum() >= 15 and res[edited].mean() < 0.5
    # Landmarks of unedited groups stay put (< 0.5 mm); those of groups related to an edited one (the
    # inner lips of the edited outer lips, the other brow) are free to follow and are left out here.
    from workbench.transfer.identity_edit import related_unedited

    # The constraint holds each landmark where it lies on the surface (its vertex moved by dlib's offset
    # onto the mesh), so that is where it must stay.
    from workbench.transfer.lift import landmark_surface_points

    pinned = ~sk.edited & ~related_unedited(sk.edited)
    lms, _, points = landmark_surface_points(d18, 40, edit.identity_vertices)
    keep = pinned[lms]
    move = np.linalg.norm(points.points(edit.edited_identity_vertices, edit.triangles)[keep]
                          - points.points(edit.identity_vertices, edit.triangles)[keep], axis=1)
    assert keep.sum() > 20 and move.max() < 0.5
    # The mouth is bigger in 3D: the lip corners moved apart by > 4 mm.
    L = model.landmark_to_vertex
    before = np.linalg.norm(edit.identity_vertices[L[54]] - edit.identity_vertices[L[48]])
    after = np.linalg.norm(edit.edited_identity_vertices[L[54]] - edit.edited_identity_vertices[L[48]])
    assert after - before > 4.0
    # No triangle flips.
    F = edit.triangles
    assert np.all(np.einsum("ij,ij->i", _normals(edit.identity_vertices, F),
                            _normals(edit.edited_identity_vertices, F)) > 0)


def test_jaw_stroke_widens_the_jaw_and_frees_only_nearby_boundary(d18, model, real_edit):
    sk, edit = real_edit
    I, Ih = edit.identity_vertices, edit.edited_identity_vertices
    released = np.array(edit.meta["released_boundary"])
    assert released.size > 0
    jaw_v = d18.landmark_vertices[40, [2, 3, 4, 12, 13, 14]]
    # Wider: the side jaw vertices move outwards (|x| grows) by more than a millimetre.
    assert np.all(np.abs(Ih[jaw_v, 0]) - np.abs(I[jaw_v, 0]) > 1.0)
    still = np.setdiff1d(model.boundary_loop, released)
    assert still.size > 0 and np.abs(Ih[still] - I[still]).max() < 1e-9


def test_boundary_fixed_without_jaw_edit(d18, model):
    L = d18.landmarks[40]
    sk = map_sketch(L, Sketch(40, (480, 480), (Stroke(L[17:22] + [0.0, -8.0]),)))
    for method in ("dt", "biharmonic", "arap"):
        edit = transfer_edit(d18, 40, sk.landmarks, sk.edited_landmarks, sk.edited, model.boundary_loop,
                             method=method)
        assert edit.meta["released_boundary"] == []
        b = model.boundary_loop
        assert np.abs(edit.edited_identity_vertices[b] - edit.identity_vertices[b]).max() < 1e-9, method


def test_translation_edit_decays_smoothly(d18, model):
    L = d18.landmarks[40]
    sk = map_sketch(L, Sketch(40, (480, 480), (Stroke(L[17:22] + [0.0, -6.0]),)))
    edit = transfer_edit(d18, 40, sk.landmarks, sk.edited_landmarks, sk.edited, model.boundary_loop)
    I = edit.identity_vertices
    brow = model.landmark_to_vertex[17:22]
    dist = np.linalg.norm(I[:, None, :] - I[brow][None, :, :], axis=2).min(axis=1)
    disp = edit.displacement
    bins = [0, 5, 10, 20, 30, 45, 60, 200]
    means = [disp[(dist >= a) & (dist < b)].mean() for a, b in zip(bins[:-1], bins[1:])]
    print("displacement (mm) by distance from the brow:", np.round(means, 3).tolist())
    assert all(a > b for a, b in zip(means, means[1:]))  # decays monotonically
    assert means[-1] < 0.1 * means[0]
    # Smooth away from the constraints (next to a pinned eye corner the field must be steep): there the
    # edit fades over no less than 10 mm, and the displacement has no local maximum.
    D = edit.edited_identity_vertices - I
    e = np.unique(np.sort(np.r_[edit.triangles[:, [0, 1]], edit.triangles[:, [1, 2]]], axis=1), axis=0)
    cons = edit.constraint_vertices
    far = np.linalg.norm(I[:, None, :] - I[cons][None, :, :], axis=2).min(axis=1) > 8.0
    ef = e[far[e[:, 0]] & far[e[:, 1]]]
    gradient = np.linalg.norm(D[ef[:, 0]] - D[ef[:, 1]], axis=1) / np.linalg.norm(I[ef[:, 0]] - I[ef[:, 1]], axis=1)
    print(f"largest displacement gradient away from constraints: {gradient.max():.3f} mm/mm")
    assert gradient.max() < disp.max() / 10.0
    larger_neighbour = np.zeros(len(I), bool)
    for a, b in ((0, 1), (1, 0)):
        np.logical_or.at(larger_neighbour, e[:, a], disp[e[:, b]] > disp[e[:, a]])
    # (Deformation transfer has no maximum principle: ripples of 1-3 % of the edit remain, their size
    # depending on the fitted identity; 2.6 % at one vertex 26 mm from the constraints on this fit.)
    interior = far & ~np.isin(np.arange(len(I)), edit.fixed_vertices) & (disp > 0.03 * disp.max())
    assert interior.sum() > 100 and larger_neighbour[interior].all()


def test_expressions_preserved_and_propagated(d18, real_edit):
    _, edit = real_edit
    Ih = edit.edited_identity_vertices
    for t in (0, 100, 150):
        # E_t is identical before and after: V^_t - I^ == V_t - I.
        np.testing.assert_allclose(d18.vertices(t, Ih) - Ih, d18.vertices(t) - d18.identity_vertices, atol=1e-12)
        # And the edit shows in every frame: V^_t - V_t = I^ - I.
        np.testing.assert_allclose(d18.vertices(t, Ih) - d18.vertices(t), Ih - d18.identity_vertices, atol=1e-12)


def _synthetic_performance(model, basis, expression, R, t, focal=600.0, size=(480, 480)):
    """A one-frame Performance holding a known model state (landmarks = exact projections)."""
    u = np.random.default_rng(5).normal(0, 0.8, model.n_identity)
    I = model.identity_mesh(u)
    L = model.landmark_to_vertex.copy()
    L[:8], L[9:17] = model.contour_right[1::2][:8], model.contour_left[1::2][:8][::-1]
    c = np.array([(size[0] - 1) / 2, (size[1] - 1) / 2])
    V = I + np.tensordot(expression, basis.shapes, 1)
    uv = project(V[L] @ R.T + t, focal, c)
    lms = np.where((L >= 0)[:, None], uv, np.nan)
    return Performance(
        landmarks=lms[None], fitted_landmarks=lms[None], valid=np.ones(1, bool), identity=u,
        expression=expression[None], rotation=R[None], translation=t[None], focal=focal, principal_point=c,
        image_size=np.array(size), residual=np.zeros((1, 68, 2)), identity_vertices=I,
        expression_basis=np.asarray(basis.shapes), triangles=model.triangles, landmark_vertices=L[None],
    )


def test_expression_sign_convention(model):
    """The same identity edit drawn on a smiling and on a neutral frame gives the same I^."""
    basis = expression_basis(model, "extended")
    names = list(basis.names)
    smile = np.zeros(basis.size)
    smile[names.index("happiness")] = 1.0
    smile[names.index("jaw_open")] = 0.5
    t = np.array([0.0, 0.0, 600.0])
    edits = {}
    L = model.landmark_to_vertex
    moved = np.r_[48:55, 17:22]
    for name, e in (("neutral", np.zeros(basis.size)), ("smiling", smile)):
        perf = _synthetic_performance(model, basis, e, R_FRONTAL, t)
        # The edit, in identity space: the upper lip 2 mm up and 1.5 mm wider, the right brow 3 mm up.
        dI = np.zeros((model.n_vertices, 3))
        dI[L[48:55]] += [0.0, 2.0, 0.0]
        dI[L[48], 0] -= 1.5
        dI[L[54], 0] += 1.5
        dI[L[17:22]] += [0.0, 3.0, 0.0]
        V_edit = perf.identity_vertices + dI + np.tensordot(e, basis.shapes, 1)
        lv = perf.landmark_vertices[0]
        target = perf.landmarks[0].copy()
        target[moved] = perf.project(V_edit[lv[moved]] @ R_FRONTAL.T + t)
        edited = np.zeros(68, bool)
        edited[moved] = True
        edits[name] = transfer_edit(perf, 0, perf.landmarks[0], target, edited, model.boundary_loop)
        # The lifted targets are the intended identity positions (the lift is exact for a frontal face).
        got = edits[name].targets[np.isin(edits[name].constraint_vertices, L[moved])]
        want = (perf.identity_vertices + dI)[np.sort(L[moved])]
        np.testing.assert_allclose(got, want, atol=1e-9)
    diff = np.abs(edits["neutral"].edited_identity_vertices - edits["smiling"].edited_identity_vertices).max()
    expr = np.linalg.norm(np.tensordot(smile, basis.shapes, 1)[L[48:55]], axis=1).max()
    print(f"I^ neutral vs smiling: {diff:.2e} mm (the smile moves the lip by {expr:.1f} mm)")
    assert diff < 1e-6 and expr > 3.0


def test_factorise_once_solve_many(d18, model, real_edit):
    _, edit = real_edit
    F = d18.triangles
    cons = Constraints(edit.constraint_faces, edit.constraint_bary)
    dt = DeformationTransfer()
    dt.prepare(d18.identity_vertices, F, cons, edit.fixed_vertices)
    a = dt.solve(edit.targets)
    np.testing.assert_allclose(a, edit.edited_identity_vertices, atol=1e-9)
    np.testing.assert_allclose(dt.backsubstitute(edit.targets), a, atol=1e-8)
    # New targets for the same constraints: only a solve, and it matches a fresh factorisation.
    new = edit.targets + np.random.default_rng(0).normal(0, 0.5, edit.targets.shape)
    fresh = DeformationTransfer()
    fresh.prepare(d18.identity_vertices, F, cons, edit.fixed_vertices)
    np.testing.assert_allclose(dt.solve(new), fresh.solve(new), atol=1e-9)


def test_barycentric_constraints(d18, model):
    I, F = d18.identity_vertices, d18.triangles
    faces = np.array([100, 2000, 4000])
    bary = np.array([[0.2, 0.3, 0.5], [1 / 3, 1 / 3, 1 / 3], [0.6, 0.2, 0.2]])
    cons = Constraints(faces, bary)
    p0 = cons.points(I, F)
    dt = DeformationTransfer()
    dt.prepare(I, F, cons, model.boundary_loop)
    out = dt.solve(p0 + [0.0, 0.0, 2.0])
    reached = cons.points(out, F) - p0
    print("barycentric constraints reached (z, mm):", np.round(reached[:, 2], 3).tolist())
    assert np.all(reached[:, 2] > 1.9) and np.abs(reached[:, :2]).max() < 0.05
    # A one-hot barycentric point is the vertex constraint.
    v = F[100, 0]
    a, b = DeformationTransfer(), DeformationTransfer()
    a.prepare(I, F, Constraints(np.array([100]), np.array([[1.0, 0, 0]])), model.boundary_loop)
    b.prepare(I, F, Constraints.at_vertices(np.array([v]), F), model.boundary_loop)
    np.testing.assert_allclose(a.solve(I[[v]] + 1.0), b.solve(I[[v]] + 1.0), atol=1e-9)


def test_singular_system_is_refused(d18):
    dt = make_solver("dt", TransferWeights(smooth=0.0, identity=0.0, landmark=1.0))
    with pytest.raises(WorkbenchError, match="singular"):
        dt.prepare(d18.identity_vertices, d18.triangles, Constraints.at_vertices(np.array([10]), d18.triangles),
                   np.zeros(0, dtype=np.int64))


def test_edit_command_and_bad_input(tmp_path, d18, real_edit, capsys, d18_fit):
    sk, _ = real_edit
    perf_path = tmp_path / "d18.perf.npz"
    d18.save(perf_path)
    from workbench.core.io import file_checksum

    sk.performance_checksum = file_checksum(perf_path)
    sketch_path = tmp_path / "sketch.json"
    sk.save(sketch_path)
    out = tmp_path / "edit.npz"
    assert main(["edit", str(perf_path), "--sketch", str(sketch_path), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    import re

    n_cons = re.search(r"constraints: (\d+) \((\d+) edited\)", text)
    assert n_cons and "factorisation" in text and "largest vertex displacement" in text
    with np.load(out) as z:
        # The report counts what the file holds: one constraint per landmark with a vertex (54-55 on d18).
        assert int(n_cons.group(1)) == len(z["constraint_vertices"]) and 50 <= len(z["constraint_vertices"]) <= 60
        assert 0 < int(n_cons.group(2)) <= int(n_cons.group(1))
        meta = json.loads(str(z["meta"]))
        assert z["edited_identity_vertices"].shape == (3448, 3) and meta["method"] == "dt"
        assert meta["performance_checksum"] == sk.performance_checksum
    obj = tmp_path / "e.obj"
    assert main(["export-mesh", str(out), "-o", str(obj)]) == 0
    from workbench.core.meshio import read_obj

    V, F = read_obj(obj)
    with np.load(out) as z:
        np.testing.assert_allclose(V, z["edited_identity_vertices"], atol=1e-5)
        np.testing.assert_array_equal(F, z["triangles"])
    # Another Performance: checksum mismatch, nothing written.
    other = tmp_path / "other.perf.npz"
    d18_fit[0].performance.meta["note"] = "another"
    d18.save(other)
    out2 = tmp_path / "edit2.npz"
    assert main(["edit", str(other), "--sketch", str(sketch_path), "-o", str(out2)]) != 0
    assert "another Performance" in capsys.readouterr().err and not out2.exists()
    # NaN in the edited landmarks.
    doc = json.loads(sketch_path.read_text())
    doc["edited_landmarks"][50][0] = float("nan")
    bad = tmp_path / "nan.json"
    bad.write_text(json.dumps(doc))
    assert main(["edit", str(perf_path), "--sketch", str(bad), "-o", str(out2)]) != 0
    assert "NaN" in capsys.readouterr().err and not out2.exists()


def test_optional_expression_transfer(d18, model, real_edit):
    from workbench.transfer.expression_transfer import transfer_expressions

    sk, edit = real_edit
    I, Ih, F, B = edit.identity_vertices, edit.edited_identity_vertices, edit.triangles, d18.expression_basis
    # Without an edit the shapes come back unchanged.
    np.testing.assert_allclose(transfer_expressions(I, I, F, B), B, atol=1e-6)
    Bh = transfer_expressions(I, Ih, F, B)
    names = list(d18.meta["expression_names"])
    L = model.landmark_to_vertex
    k = names.index("lip_stretch")
    before = np.linalg.norm(B[k][L[[48, 54]]], axis=1).mean()
    after = np.linalg.norm(Bh[k][L[[48, 54]]], axis=1).mean()
    width = np.linalg.norm(Ih[L[54]] - Ih[L[48]]) / np.linalg.norm(I[L[54]] - I[L[48]])
    print(f"lip_stretch corner offset {before:.2f} -> {after:.2f} mm; mouth {100 * (width - 1):.0f} % wider")
    # The stretch grows with the mouth. Measured: with the fit of the landmarks on their vertices the mouth
    # was 23 % wider and the stretch 14 % larger (8.25 -> 9.40 mm); with dlib's offsets and the
    # per-keyframe prior (a smoother, plausible identity) 20 % and 9 % (8.25 -> 8.98 mm).
    assert after > before * (1 + 0.4 * (width - 1))
    # Expressions that do not touch the edited parts stay as they were.
    kb = names.index("blink_left")
    np.testing.assert_allclose(Bh[kb][L[42:48]], B[kb][L[42:48]], atol=0.3)
    # Off by default: E_t is untouched in the edit result.
    assert edit.edited_expression_basis is None and edit.meta["transfer_expression"] is False


def test_expression_transfer_with_free_inner_lips(d18, model, real_edit):
    """An outer-lip edit leaves the inner lips free; the expression transfer's re-lift must drop them too
    (it used to stack 66 targets onto 60 constraints and fail)."""
    from workbench.transfer.identity_edit import reprojection_residual, transfer_edit

    sk, _ = real_edit
    edited = np.zeros(68, bool)
    edited[48:60] = True  # outer lips only
    E = np.where(edited[:, None], sk.edited_landmarks, sk.landmarks)
    edit = transfer_edit(d18, sk.frame, sk.landmarks, E, edited, model.boundary_loop, transfer_expression=True)
    res, ids = reprojection_residual(d18, edit, sk.frame)
    err = res[np.isin(ids, np.r_[48:60])].mean()
    print(f"outer-lip edit with expression transfer: t0 residual {err:.3f} px")
    assert edit.edited_expression_basis is not None and err < 0.5
