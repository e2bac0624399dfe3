"""Fitting real footage: d18 (216 frames) and the human-annotated 300-W photo image_0010."""

from __future__ import annotations

import numpy as np

from conftest import IMAGE_0010, read_pts
from workbench.core.camera import rotation_angle
from workbench.model.landmarks import normalised_error


def test_d18_every_frame_fitted_within_target(model, d18_fit):
    result, track = d18_fit
    perf = result.performance
    assert perf.valid.all() and perf.n_frames == 216
    err = normalised_error(perf.fitted_landmarks, perf.landmarks, model.inner_landmarks)
    print(f"d18 inner-landmark NME: mean {err.mean():.4f}, max {err.max():.4f}")
    assert err.mean() <= 0.030  # target; eos fit_shape_and_pose measures 0.035 here
    assert err.max() < 0.045


def test_d18_tracking_rarely_detects(d18_fit):
    # The HOG detector runs at the first frame and for the crop checks every 6 frames only; on this easy
    # clip no check disagrees with the track, and every frame is trusted.
    _, track = d18_fit
    assert track.valid.all()
    assert track.n_detections <= 216 // 6 + 3
    assert track.n_reanchors == 0
    assert track.confidence.min() > 0.5


def test_extended_basis_beats_the_sfm_blendshapes_on_d18(model, d18_fit, d18_fit_sfm):
    ext = d18_fit[0].performance
    sfm = d18_fit_sfm.performance
    e_ext = normalised_error(ext.fitted_landmarks, ext.landmarks, model.inner_landmarks).mean()
    e_sfm = normalised_error(sfm.fitted_landmarks, sfm.landmarks, model.inner_landmarks).mean()
    print(f"d18 NME extended {e_ext:.4f} vs sfm {e_sfm:.4f}")
    assert e_ext < e_sfm


def test_d18_one_identity_and_consistent_outputs(model, d18_fit):
    perf = d18_fit[0].performance
    assert perf.identity.shape == (63,)
    np.testing.assert_allclose(perf.identity_vertices, model.identity_mesh(perf.identity))
    # D_t is exactly detected minus fitted, and the fitted jaw points are model-contour matches.
    np.testing.assert_array_equal(perf.residual, perf.landmarks - perf.fitted_landmarks)
    assert (perf.landmark_vertices[:, 17:] == np.where(model.landmark_to_vertex[17:] >= 0,
                                                       model.landmark_to_vertex[17:], -1)).all()
    assert (perf.landmark_vertices[:, :17] >= 0).all()
    # Rebuilding a frame's mesh from the stored arrays reproduces fitted_landmarks: the landmark
    # vertices plus dlib's offsets (stored in the meta), turned with the head.
    t = 100
    X = perf.camera_vertices(t)
    lv = perf.landmark_vertices[t]
    has = lv >= 0
    off = perf.landmark_offsets
    assert perf.meta["landmark_offsets_from"] == "detector dlib" and np.abs(off[17:]).max() > 1.0
    np.testing.assert_allclose(perf.project(X[lv[has]] + off[has] @ perf.rotation[t].T),
                               perf.fitted_landmarks[t, has], atol=1e-6)
    np.testing.assert_allclose(perf.landmark_points(t)[has], perf.fitted_landmarks[t, has], atol=1e-6)
    # Rotations are proper and vary smoothly (a mild head turn at 30 fps).
    assert np.allclose(np.linalg.det(perf.rotation), 1.0)
    step = rotation_angle(perf.rotation[1:], perf.rotation[:-1])
    assert np.median(step) < 1.0 and step.max() < 5.0


def test_image_0010_against_human_ground_truth(model):
    from workbench.fitting.fit_video import fit_file

    result, _ = fit_file(IMAGE_0010, model=model)
    perf = result.performance
    gt = read_pts(IMAGE_0010.with_suffix(".pts"))
    nme = normalised_error(perf.fitted_landmarks[0], gt, model.inner_landmarks)
    print(f"image_0010 NME vs 300-W ground truth: {nme:.4f}")
    assert perf.n_frames == 1 and perf.valid[0]
    assert nme <= 0.05


def _roughness(R: np.ndarray) -> float:
    """Median angle (deg) between successive frame-to-frame rotations of (T, 3, 3) rotations."""
    step = np.einsum("tij,tkj->tik", R[1:], R[:-1])
    return float(np.median(rotation_angle(step[1:], step[:-1])))


def test_two_passes_give_d18_a_smoother_head_with_the_same_2d_fit(model, d18_fit):
    """``FitOptions.two_sided`` (the default) fits d18's frames forwards and backwards and takes the mean;
    ``workbench fit --one-sided`` fits them forwards only, as a stream does. Measured: the head's roughness
    0.400 (one pass) -> 0.372 deg (two), inner NME 0.0179 both ways."""
    from workbench.fitting.fit import FitOptions, fit_landmarks
    from workbench.model.expressions import expression_basis

    two, track = d18_fit[0].performance, d18_fit[1]
    one = fit_landmarks(model, expression_basis(model, "extended"), track.landmarks, track.valid, two.image_size,
                        options=FitOptions(two_sided=False), confidence=track.confidence,
                        companion=track.companion).performance
    assert two.meta["two_sided"] and not one.meta["two_sided"]
    assert np.allclose(two.identity, one.identity)  # the identity fit has no temporal terms
    nme = [float(np.nanmean(normalised_error(p.fitted_landmarks, p.landmarks, model.inner_landmarks))) for p in (one, two)]
    assert nme[1] <= 0.025 and abs(nme[1] - nme[0]) < 0.001, nme
    assert _roughness(two.rotation) < 0.95 * _roughness(one.rotation)


def test_workbench_fit_one_sided_writes_a_one_pass_fit(tmp_path, capsys):
    from conftest import D18
    from workbench.cli import main
    from workbench.fitting.performance import load_performance

    out = tmp_path / "d18.npz"
    assert main(["fit", str(D18), "--frames", "0:30", "--one-sided", "-o", str(out)]) == 0
    perf = load_performance(out)
    assert not perf.meta["two_sided"] and perf.n_frames == 30 and perf.valid.all()
    assert perf.meta["identity_detectors"] == ["dlib", "mediapipe"]
    assert "fitted to the points of dlib and mediapipe" in capsys.readouterr().out
    assert main(["fit", str(D18), "--frames", "0:30", "--one-detector", "-o", str(out)]) == 0
    assert load_performance(out).meta["identity_detectors"] == ["dlib"]
    assert "fitted to the points of dlib\n" in capsys.readouterr().out
