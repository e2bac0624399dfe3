"""The 3D measures of the fit (workbench/evaluate/fit3d.py, identity_plausibility): known answers."""

from __future__ import annotations

import numpy as np

from workbench.core.camera import rodrigues
from workbench.evaluate.fit3d import identity_error, similarity_align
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
