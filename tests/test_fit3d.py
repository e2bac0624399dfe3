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
