"""Fitting a synthetic performance with known identity, expressions, head motion and camera.

The fitter sees the exact landmark projections plus 1 px Gaussian noise, with the options for such
landmarks (``EXACT_LANDMARKS``: no detector offsets, priors once). The
eos figures quoted below were measured by ``workbench bench fit`` (eos-py
1.5.0 ``fit_shape_and_pose`` per frame, 5 iterations, contour fitting on) on
this same sequence (seed 1); the tests do not run eos.
"""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core.camera import rotation_angle
from workbench.evaluate.synth import make_synthetic
from workbench.fitting.fit import EXACT_LANDMARKS, fit_landmarks
from workbench.model.expressions import expression_basis

EOS_IDENTITY_ERROR_MM = 2.708  # per-frame eos fits, averaged
EOS_JITTER_PX = 0.756  # still segment, frame-to-frame motion of the inner landmarks


@pytest.fixture(scope="module")
def synthetic_fit(model):
    basis = expression_basis(model, "extended")
    flat = np.full((64, 64, 3), 128.0, np.float32)  # no rendering needed here: skip the photo texture
    syn = make_synthetic(model, basis, n_frames=90, still_frames=30, noise_px=1.0, seed=1, texture=flat)
    perf = fit_landmarks(model, basis, syn.noisy_landmarks, np.ones(90, bool), syn.image_size,
                         options=EXACT_LANDMARKS).performance
    return syn, perf


def test_identity_recovered_to_half_of_eos(model, synthetic_fit):
    syn, perf = synthetic_fit
    gt = model.identity_mesh(syn.identity)
    err = np.linalg.norm(perf.identity_vertices - gt, axis=1).mean()
    prior = np.linalg.norm(model.mean - gt, axis=1).mean()
    print(f"identity error {err:.3f} mm (mean face {prior:.3f} mm, eos {EOS_IDENTITY_ERROR_MM} mm)")
    assert err <= 0.5 * EOS_IDENTITY_ERROR_MM
    assert err < 0.6 * prior  # the landmarks, not the prior, determine the face


def test_camera_and_pose_recovered(synthetic_fit):
    syn, perf = synthetic_fit
    rot = rotation_angle(perf.rotation, syn.rotation)
    print(f"rotation error median {np.median(rot):.2f} deg, max {rot.max():.2f}; focal {perf.focal:.1f} "
          f"vs {syn.focal:.1f}")
    assert np.median(rot) < 2.0 and rot.max() < 5.0
    assert abs(perf.focal - syn.focal) / syn.focal < 0.10


def test_expressions_follow_the_ground_truth(synthetic_fit):
    syn, perf = synthetic_fit
    names = list(syn.basis.names)
    for name in ("jaw_open", "happiness"):
        k = names.index(name)
        r = np.corrcoef(perf.expression[:, k], syn.expression[:, k])[0, 1]
        print(f"{name}: correlation with the ground truth {r:.3f}")
        assert r > 0.8


def test_still_head_jitters_less_than_eos(model, synthetic_fit):
    syn, perf = synthetic_fit
    inner = model.inner_landmarks
    still = slice(0, 30)
    fit_motion = np.linalg.norm(np.diff(perf.fitted_landmarks[still][:, inner], axis=0), axis=-1).mean()
    input_motion = np.linalg.norm(np.diff(syn.noisy_landmarks[still][:, inner], axis=0), axis=-1).mean()
    print(f"still-head jitter: input {input_motion:.3f} px/frame, ours {fit_motion:.3f}, eos {EOS_JITTER_PX}")
    assert fit_motion < EOS_JITTER_PX
    assert fit_motion < 0.4 * input_motion


def test_reprojection_matches_the_noise_level(model, synthetic_fit):
    syn, perf = synthetic_fit
    inner = model.inner_landmarks
    err = np.linalg.norm(perf.fitted_landmarks[:, inner] - syn.landmarks[:, inner], axis=-1).mean()
    print(f"fitted vs true landmarks: {err:.3f} px (noise 1 px per coordinate)")
    assert err < 1.0


def test_the_temporal_prior_follows_a_turning_head(model, synthetic_fit):
    """The temporal prior centred on the previous pose moved on by half its last motion (the default)
    lags a turning head less than one centred on the previous pose itself, and the still head jitters
    no more for it (seed 1, the 60 turning frames: median rotation error 0.69 against 0.83 deg)."""
    from dataclasses import replace

    syn, perf = synthetic_fit
    basis = expression_basis(model, "extended")
    plain = replace(EXACT_LANDMARKS, weights=replace(EXACT_LANDMARKS.weights, temporal_velocity=0.0))
    lagging = fit_landmarks(model, basis, syn.noisy_landmarks, np.ones(90, bool), syn.image_size,
                            options=plain).performance
    moving = slice(30, 90)
    rot = {name: np.median(rotation_angle(p.rotation[moving], syn.rotation[moving]))
           for name, p in (("velocity", perf), ("plain", lagging))}
    inner = model.inner_landmarks
    jitter = {name: np.linalg.norm(np.diff(p.fitted_landmarks[:30][:, inner], axis=0), axis=-1).mean()
              for name, p in (("velocity", perf), ("plain", lagging))}
    print(f"turning head, median rotation error: {rot}; still head jitter px: {jitter}")
    assert rot["velocity"] < 0.9 * rot["plain"]
    assert jitter["velocity"] <= 1.02 * jitter["plain"]
