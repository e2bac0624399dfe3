"""The 3D measures of the fit (workbench/evaluate/fit3d.py, identity_plausibility): known answers."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core.camera import project, rodrigues
from workbench.evaluate.fit3d import identity_error, similarity_align, size_gauge
from workbench.fitting.fit import identity_plausibility


def test_similarity_align_undoes_a_known_similarity(model):
    X = model.identity_mesh(np.random.default_rng(1).normal(0, 1, 63))
    R = rodrigues(np.array([0.3, -0.2, 0.1]))
    Y = 0.9 * X @ R.T + np.array([5.0, -3.0, 40.0])
    aligned, s = similarity_align(Y, X)
    np.testing.assert_allclose(aligned, X, atol=1e-8)
    assert abs(s - 1 / 0.9) < 1e-10
    e = identity_error(Y, X)
    assert e["mean_mm"] < 1e-8 and abs(e["scale"] - 1 / 0.9) < 1e-10
    # A real shape difference survives the alignment.
    assert identity_error(model.mean, X)["mean_mm"] > 1.0


def test_a_larger_face_further_away_projects_to_the_same_landmarks(model):
    """Why a landmark fit's size is its prior's: the identity basis makes the mean face 5 % larger with
    1.6 sd of u, and that face 5 % further away projects its landmarks within 0.4 px (0.15 px RMS) of the
    mean face's, under a head turn too, while it is 5 % larger in 3D. dlib's errors are several pixels
    (1.4-4.6 mm on the renders, docs/fitting.md), so landmarks cannot tell the two apart."""
    g = size_gauge(model)
    assert g["fraction"] > 0.99 and 0.2 < g["u_per_percent"] < 0.5 and g["residual_mm_per_percent"] < 0.05
    u = 5.0 * g["direction"]
    assert abs(np.linalg.norm(u) - 5 * g["u_per_percent"]) < 1e-12
    big = model.identity_mesh(u)
    # 3D: the shape is the mean's, 5 % larger.
    e = identity_error(big, model.mean)
    assert abs(e["scale"] - 1 / 1.05) < 2e-3 and e["mean_mm"] < 0.2
    L = model.landmark_to_vertex[model.landmark_to_vertex >= 0]
    f, c = 1000.0, np.array([320.0, 240.0])
    R = rodrigues(np.array([0.1, 0.5, 0.05]))  # about 30 degrees of yaw
    t = np.array([10.0, -5.0, 600.0])
    near = project(model.mean[L] @ R.T + t, f, c)
    # The same camera-space face scaled by 1.05 about the camera centre: the enlarged model face, moved.
    centroid = model.mean.mean(0)
    far = project(big[L] @ R.T + (1.05 * t + R @ (0.05 * centroid + 5.0 * g["shift"])), f, c)
    err = np.linalg.norm(far - near, axis=1)
    assert err.max() < 0.5 and np.sqrt(np.mean(err**2)) < 0.2, err
    # Against that, a 5 % larger face at the same distance is off by pixels.
    assert np.linalg.norm(project(big[L] @ R.T + t, f, c) - near, axis=1).max() > 5.0


def test_identity_plausibility_in_standard_deviations(model):
    zero = identity_plausibility(model, np.zeros(63))
    assert zero["norm"] == 0 and zero["max_vertex_sigma"] == 0 and zero["beyond_3sigma"] == 0
    u = np.zeros(63)
    u[0] = 2.0
    one = identity_plausibility(model, u)
    # One component at 2 sd moves no vertex by more than 2 of its own sd along that direction.
    assert one["norm"] == 2.0 and 1.0 < one["max_vertex_sigma"] <= 2.0 + 1e-9
    wild = identity_plausibility(model, np.full(63, 4.0))
    assert wild["beyond_3sigma"] == 63 and wild["norm"] > wild["bound"] and wild["max_vertex_sigma"] > 3.0


def test_learnt_landmark_offsets_recover_a_known_detector_bias(model):
    """A 'detector' that marks each inner landmark 2 mm off its SFM vertex (a fixed 3D offset in the model
    frame): the offsets are learnt back from 40 frames of head turns, and a fit that knows them finds the
    face again, where a fit that does not bends it."""
    from types import SimpleNamespace

    from workbench.core.camera import project
    from workbench.evaluate.fit3d import learn_landmark_offsets
    from workbench.evaluate.synth import make_synthetic
    from dataclasses import replace

    from workbench.fitting.fit import EXACT_LANDMARKS, fit_landmarks
    from workbench.model.expressions import expression_basis

    basis = expression_basis(model, "extended")
    flat = np.full((64, 64, 3), 128.0, np.float32)
    syn = make_synthetic(model, basis, n_frames=40, seed=3, texture=flat, pose_limits=(40, 10, 5))
    L = model.landmark_to_vertex
    inner = [k for k in range(17, 68) if L[k] >= 0]
    truth = np.zeros((68, 3))
    truth[inner] = np.random.default_rng(5).normal(0, 2.0, (len(inner), 3))
    lms = syn.landmarks.copy()
    for t in range(syn.n_frames):
        X = syn.camera_vertices(t)[L[inner]] + truth[inner] @ syn.rotation[t].T
        lms[t, inner] = project(X, syn.focal, syn.principal_point)
    track = SimpleNamespace(landmarks=lms, valid=np.ones(syn.n_frames, bool))
    learnt = learn_landmark_offsets(model, [(syn, track)])
    assert np.abs(learnt - truth).max() < 0.2  # mm (the depth component is the least certain: 0.1 mm)
    gt = model.identity_mesh(syn.identity)
    errs = {}
    for name, off in (("none", None), ("learnt", learnt)):
        perf = fit_landmarks(model, basis, lms, track.valid, syn.image_size,
                             options=replace(EXACT_LANDMARKS, landmark_offsets=off)).performance
        errs[name] = identity_error(perf.identity_vertices, gt)["mean_mm"]
    print("identity error without / with the offsets:", errs)
    assert errs["learnt"] < 1.5 < errs["none"]


def test_a_render_tracked_by_dlib_is_fitted_closer_than_the_mean_face(model):
    """A video rendered with a real face's texture and head turns up to 40 deg, tracked by dlib (not
    given the true projections), then fitted with the shipped options. Seed 21 with image_0010 is the
    first of the bench's report renders; the shipped offsets were learnt on other renders (seeds 4, 7,
    11). Measured: 2.69 mm against the mean face's 3.31 (ratio 0.81); before dlib's offsets and the
    per-keyframe prior, 6.85 mm (2.07x the mean face). Not every render does this well: over the six
    report renders the ratio is 0.95 (docs/fitting.md).

    The rotation is judged against the same landmarks fitted with the true identity and focal length
    (measured: 1.32 / 3.19 deg median / p90 against 2.18 / 3.65 given the truth), and so is the fitted
    mesh's place in the image (``mesh_image_error``, measured 0.0269 against 0.0204 of the eye-corner
    distance given the truth; 0.0260 with dlib's identity alone)."""
    from workbench.core.paths import shared_dir
    from workbench.evaluate.bench_fit import ROTATION_GIVEN_TRUTH
    from workbench.evaluate.fit3d import rendered_case
    from workbench.model.expressions import expression_basis

    r = rendered_case(model, expression_basis(model, "extended"), seed=21,
                      texture=shared_dir() / "data" / "faces" / "eos_300w" / "image_0010.png")
    print(f"identity error {r['ours']['mean_mm']:.2f} mm, mean face {r['mean_face']['mean_mm']:.2f} mm, "
          f"|u| {r['plausibility']['norm']:.1f}, rotation median {r['rotation_deg']['median']:.1f} deg "
          f"({r['rotation_deg_given_truth']['median']:.1f} given the true identity and focal)")
    assert r["valid"] >= 85
    for k in ("median", "p90"):
        assert r["rotation_deg"][k] <= ROTATION_GIVEN_TRUTH * r["rotation_deg_given_truth"][k]
    assert r["ours"]["mean_mm"] < 0.9 * r["mean_face"]["mean_mm"]
    assert r["mesh_2d"]["given_truth"] < r["mesh_2d"]["ours"] <= 1.4 * r["mesh_2d"]["given_truth"]
    assert r["plausibility"]["norm"] <= r["plausibility"]["bound"] and r["plausibility"]["max_vertex_sigma"] <= 3.0


def test_the_temporal_sweep_on_a_tuning_render(model):
    """``workbench bench fit --temporal-sweep`` on one of its tuning renders (seed 4, image_0010, tracked
    by dlib). Forwards only, as a stream fits, the shipped share of the last motion lowers the rotation
    error against none (measured 3.02 -> 2.82 deg median, 4.44 -> 4.21 p90; docs/fitting.md, "The
    temporal prior"). Two passes (``FitOptions.two_sided``, the default) lower it further (2.60 / 3.81)."""
    from workbench.evaluate.bench_fit import TEMPORAL_TUNING_CASES, temporal_sweep
    from workbench.fitting.solver import FitWeights

    shipped = FitWeights().temporal_velocity
    out = temporal_sweep(model, gammas=(0.0, shipped), cases=TEMPORAL_TUNING_CASES[:1])
    assert out[False, 0.0].shape == out[False, shipped].shape == (1, 2)
    assert out[False, shipped][0, 0] < out[False, 0.0][0, 0] - 0.1 and out[False, shipped][0, 1] < out[False, 0.0][0, 1]
    assert out[True, shipped][0, 0] < out[False, shipped][0, 0] - 0.1
    assert out[True, shipped][0, 1] < out[False, shipped][0, 1] - 0.1


def test_d18_identity_lies_within_the_model(model, d18_fit):
    """|u| within 1.5 sqrt(K) and every vertex within the model's 3-sigma envelope (it was |u| 34.8 and a
    vertex at 16.4 sd before dlib's offsets and the per-keyframe prior)."""
    p = identity_plausibility(model, d18_fit[0].performance.identity)
    print(f"d18: |u| {p['norm']:.1f} (bound {p['bound']:.1f}), largest vertex deviation {p['max_vertex_sigma']:.1f} sd")
    assert p["norm"] <= p["bound"] and p["max_vertex_sigma"] <= 3.0 and p["beyond_3sigma"] == 0


def test_d18_two_halves_give_one_face(model, d18_fit):
    """The identities fitted from frames 0-107 and 108-215 agree within 1 mm after alignment (8.07 mm before)."""
    from workbench.evaluate.fit3d import halves_agreement
    from workbench.model.expressions import expression_basis

    result, track = d18_fit
    h = halves_agreement(model, expression_basis(model, "extended"), track, result.performance.image_size)
    print(f"d18 halves: {h['mean_mm']:.2f} mm (p95 {h['p95_mm']:.2f} mm)")
    assert h["mean_mm"] < 1.0


def test_a_face_bent_outside_the_model_is_pulled_back_and_says_so(tmp_path, model, d18_fit, capsys):
    """d18's track stretched 1.6x across (as an anamorphic video shown unstretched would be) bends the
    face outside the model at the shipped prior (measured on 60 frames: a vertex at 4.75 sd, two beyond
    3 sd). The identity fit raises its prior until the face lies within the model again (x8: 2.81 sd,
    |u| 3.3), records it, and ``workbench fit`` says so. d18 as it is needs no raise."""
    from conftest import D18
    from workbench.cli import main
    from workbench.fitting.fit import is_plausible

    perf, track = d18_fit[0].performance, d18_fit[1]
    assert perf.meta["identity_prior_factor"] == 1.0
    L = track.landmarks.copy()  # the whole video's track; the fit takes its first 60 frames
    centre = np.nanmean(L, axis=1, keepdims=True)
    L = centre + (L - centre) * np.array([1.6, 1.0])
    np.save(tmp_path / "stretched.npy", L)
    assert main(["fit", str(D18), "--frames", "0:60", "--landmarks", str(tmp_path / "stretched.npy"),
                 "-o", str(tmp_path / "s.npz")]) == 0
    assert "fitted again with the prior x8" in capsys.readouterr().out
    from workbench.fitting.performance import load_performance

    stretched = load_performance(tmp_path / "s.npz")
    assert stretched.meta["identity_prior_factor"] == 8.0 and is_plausible(model, stretched.identity)


def test_d18_identity_is_fitted_to_both_detectors_and_to_dlib_alone_without_the_second(model, d18_fit):
    """The identity and focal length come from the mean of dlib's and MediaPipe's points
    (docs/fitting.md, "Two detectors for the identity"); step 4 and the Performance keep dlib's. Where the
    second detector cannot be loaded (its weights not fetched: here a name with no plugin), the fit goes
    on with dlib alone and says why."""
    from conftest import D18
    from workbench.fitting.fit import FitOptions
    from workbench.fitting.fit_video import fit_file

    perf, track = d18_fit[0].performance, d18_fit[1]
    assert perf.meta["identity_detectors"] == ["dlib", "mediapipe"] and perf.meta["identity_companion_missing"] is None
    assert track.companion.detector == "mediapipe" and track.companion.valid.sum() >= 200
    assert np.array_equal(perf.landmarks[perf.valid], track.landmarks[track.valid])  # dlib's points, as tracked
    alone = fit_file(D18, model=model, frames=(0, 40), options=FitOptions(identity_companion="nosuch"))[0].performance
    assert alone.meta["identity_detectors"] == ["dlib"]
    assert "no plugin 'nosuch'" in alone.meta["identity_companion_missing"]


def test_tracked_by_mediapipe_the_identity_takes_dlib_as_its_companion(model):
    """The pair is dlib and MediaPipe whichever tracks: ``--detector mediapipe`` fits the identity to the
    mean of both too (on the tuning renders 0.931 -> 0.816 of the mean face's error), and step 4 keeps
    MediaPipe's points."""
    from conftest import D18
    from workbench.fitting.fit_video import companion_detector, fit_file

    assert companion_detector("mediapipe", "mediapipe")[0].name == "dlib"
    assert companion_detector("mediapipe", "dlib")[0].name == "mediapipe"
    assert companion_detector("mediapipe", None)[0].name == "mediapipe"  # None: the default, dlib
    assert companion_detector("dlib", "dlib") == (None, None) and companion_detector(None, "mediapipe") == (None, None)
    perf, track = fit_file(D18, model=model, frames=(0, 60), detector="mediapipe")
    perf = perf.performance
    assert perf.meta["identity_detectors"] == ["mediapipe", "dlib"] and perf.meta["detector"] == "mediapipe"
    assert track.companion.detector == "dlib" and track.companion.valid.sum() >= 55
    assert np.array_equal(perf.landmarks[perf.valid], track.landmarks[track.valid])  # MediaPipe's, as tracked


def test_the_mesh_image_error_is_zero_for_the_truth_and_measures_a_shift(model):
    """``mesh_image_error`` of the true frames is 0; a principal point moved by (3, 4) px moves every vertex's
    projection by 5 px, so the error is 5 px over the eye-corner distance."""
    from workbench.evaluate.fit3d import mesh_image_error
    from workbench.evaluate.synth import make_synthetic
    from workbench.model.expressions import expression_basis

    basis = expression_basis(model, "extended")
    syn = make_synthetic(model, basis, n_frames=4, seed=3)
    truth = {"identity_vertices": model.identity_mesh(syn.identity), "expression": syn.expression,
             "rotation": syn.rotation, "translation": syn.translation}
    valid = np.ones(4, bool)
    assert mesh_image_error(syn, basis, truth, syn.focal, syn.principal_point, valid) < 1e-9
    eyes = np.linalg.norm(syn.landmarks[:, 45] - syn.landmarks[:, 36], axis=1)
    moved = mesh_image_error(syn, basis, truth, syn.focal, syn.principal_point + [3.0, 4.0], valid)
    assert moved == pytest.approx(np.mean(5.0 / eyes), rel=1e-9)
