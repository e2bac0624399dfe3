"""Tests of the synthetic ground-truth video generator."""

import argparse
import json

import cv2
import numpy as np
import pytest

from workbench.core.camera import head_angles, project
from workbench.evaluate import synth
from workbench.evaluate.synth import add_synth_command, make_synthetic, write_synthetic
from workbench.fitting.fit_video import default_detector
from workbench.model.expressions import expression_basis
from workbench.model.landmarks import interocular
from workbench.model.sfm import load_model
from workbench.render.raster import rasterize
from workbench.video.io import open_frames

T, SIZE, STILL = 10, (320, 320), 2


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture(scope="module")
def syn(model):
    return make_synthetic(model, expression_basis(model, "extended"), n_frames=T, size=SIZE, seed=1,
                          still_frames=STILL, noise_px=1.0)


@pytest.fixture(scope="module")
def rendered(syn):
    return [syn.render(t) for t in range(T)]


def test_ground_truth_is_consistent(model, syn):
    E = syn.basis.size
    assert syn.identity.shape == (model.n_identity,) and syn.expression.shape == (T, E)
    assert 0.6 < syn.identity.std() < 1.0
    assert np.all(syn.expression >= syn.basis.lower) and np.all(syn.expression <= syn.basis.upper)
    np.testing.assert_allclose(syn.rotation @ syn.rotation.transpose(0, 2, 1), np.tile(np.eye(3), (T, 1, 1)),
                               atol=1e-12)
    ang = head_angles(syn.rotation)
    assert np.all(np.abs(ang) <= synth.POSE_LIMITS + 1e-9)
    # The still segment: neutral, frontal, not moving; motion after it.
    np.testing.assert_array_equal(syn.expression[:STILL], 0)
    np.testing.assert_allclose(ang[:STILL], 0, atol=1e-9)
    np.testing.assert_allclose(syn.translation[1:STILL], syn.translation[:STILL - 1], atol=1e-12)
    assert np.abs(syn.expression[-1]).sum() > 0.1 and np.abs(syn.translation[-1] - syn.translation[0]).max() > 0.1
    assert syn.focal == 1.2 * max(SIZE)
    np.testing.assert_array_equal(syn.principal_point, [(SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2])
    # Fixed landmarks are the exact projections of their vertices; jaw points lie on the
    # projected outline (convex hull), ordered from the right eye's height round the chin.
    for t in (0, T - 1):
        X = syn.camera_vertices(t)
        uv = project(X, syn.focal, syn.principal_point)
        fixed = np.r_[8, 17:68]
        np.testing.assert_allclose(syn.landmarks[t, fixed], uv[syn.landmark_vertices[t, fixed]])
        hull = cv2.convexHull(uv.astype(np.float32))
        for q in syn.landmarks[t, np.r_[0:8, 9:17]]:  # the chin (8) is a fixed vertex
            assert abs(cv2.pointPolygonTest(hull, (float(q[0]), float(q[1])), True)) < 0.01
        assert np.all(np.diff(syn.landmarks[t, :9, 1]) > 0) and np.all(np.diff(syn.landmarks[t, 8:17, 1]) < 0)
        near = np.linalg.norm(uv[syn.landmark_vertices[t, :17]] - syn.landmarks[t, :17], axis=1)
        assert near.max() < 3.0  # the recorded vertex is the nearest one, a few px at most
    # The face is ~40% of the frame height, centred when frontal.
    uv0 = project(syn.camera_vertices(0), syn.focal, syn.principal_point)
    assert np.ptp(uv0[:, 1]) / SIZE[1] == pytest.approx(synth.FACE_HEIGHT_FRACTION, abs=0.03)
    np.testing.assert_allclose(0.5 * (uv0.min(0) + uv0.max(0)), syn.principal_point, atol=0.05 * SIZE[1])
    noise = syn.noisy_landmarks - syn.landmarks
    assert noise.std() == pytest.approx(1.0, abs=0.1) and abs(noise.mean()) < 0.1
    assert syn.landmark_visible[0].all()


def test_deterministic_and_seeded(model, syn):
    basis = expression_basis(model, "extended")
    again = make_synthetic(model, basis, n_frames=T, size=SIZE, seed=1, still_frames=STILL, noise_px=1.0,
                           texture=syn.texture)
    other = make_synthetic(model, basis, n_frames=T, size=SIZE, seed=2, still_frames=STILL, texture=syn.texture)
    for k in synth.GT_ARRAYS:
        np.testing.assert_array_equal(getattr(again, k), getattr(syn, k))
    assert not np.allclose(other.identity, syn.identity)
    # The 6-shape SFM basis animates the emotions it has.
    sfm = make_synthetic(model, expression_basis(model, "sfm"), n_frames=20, size=SIZE, texture=syn.texture)
    names = [sfm.basis.names[k] for k in np.flatnonzero(np.abs(sfm.expression).max(0) > 0)]
    assert names == ["happiness", "surprise"]


def test_landmarks_lie_on_the_rendered_face(syn, rendered):
    for t, (frame, mask) in enumerate(rendered):
        assert frame.shape == (SIZE[1], SIZE[0], 3) and frame.dtype == np.uint8
        # Jaw points are on the outline: allow the pixel next to the rounded position.
        near = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        x, y = np.rint(syn.landmarks[t]).astype(int).T
        assert near[y, x].all(), f"frame {t}: landmarks {np.flatnonzero(~near[y, x])} on the background"
        inner = np.arange(17, 68)
        assert mask[y[inner], x[inner]].all()
        # Away from the face the frame is the backdrop.
        far = ~cv2.dilate(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        assert np.abs(frame[far].astype(int) - syn.background[far]).max() <= 1
        assert 0.08 < mask.mean() < 0.25
    # The mouth cavity's texels lie outside the model's UV layout.
    tex = rasterize(syn.model.texcoords * 512 - 0.5, np.ones(syn.model.n_vertices), syn.model.triangles, 512, 512)
    j, i = (int(c * 512) for c in synth.MOUTH_TEXCOORD)
    assert not tex.mask[i - 8 : i + 9, j - 8 : j + 9].any()


def test_video_and_ground_truth_files(syn, rendered, tmp_path):
    video, gt = write_synthetic(syn, tmp_path / "out")
    assert video.name == "video.mp4" and gt.name == "ground_truth.npz"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["ground_truth.npz", "video.mp4"]
    src = open_frames(video)
    assert (src.frame_count, src.width, src.height) == (T, SIZE[0], SIZE[1])
    decoded = [f for _, f in src.frames()]
    assert len(decoded) == T
    mse = np.mean([(d.astype(float) - r.astype(float)) ** 2 for d, (r, _) in zip(decoded, rendered)])
    assert 10 * np.log10(255**2 / mse) > 30  # mp4v is lossy
    with np.load(gt) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data.pop("meta")))
    assert meta["format"] == "workbench.synthetic" and meta["seed"] == 1 and meta["still_frames"] == STILL
    assert meta["expression_names"] == list(syn.basis.names) and meta["model_checksum"] == syn.model.checksum
    assert set(data) == set(synth.GT_ARRAYS)
    np.testing.assert_array_equal(data["landmarks"], syn.landmarks)
    np.testing.assert_array_equal(data["rotation"], syn.rotation)
    assert float(data["focal"]) == syn.focal


def test_dlib_finds_the_frontal_face(syn, rendered):
    detector = default_detector()
    gray = cv2.cvtColor(rendered[0][0], cv2.COLOR_BGR2GRAY)
    boxes = detector.detect(gray)
    assert len(boxes) == 1
    found = detector.landmarks(gray, boxes[0])
    gt = syn.landmarks[0]
    err = np.linalg.norm(found - gt, axis=1) / interocular(gt)
    print(f"\ndlib vs ground truth on the frontal frame ({SIZE[0]}x{SIZE[1]}, interocular "
          f"{interocular(gt):.1f} px): mean {err.mean():.4f}, jaw {err[:17].mean():.4f}, "
          f"inner {err[17:].mean():.4f}, max {err.max():.4f} of the interocular distance")
    assert err.mean() < 0.1


def test_cli(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="workbench")
    add_synth_command(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["synth", "-o", str(tmp_path / "s"), "--frames", "3", "--size", "96x80",
                              "--seed", "5", "--still", "1", "--noise", "0.5"])
    assert (args.frames, args.size, args.seed, args.still, args.noise) == (3, (96, 80), 5, 1, 0.5)
    with pytest.raises(SystemExit):
        parser.parse_args(["synth", "-o", "x", "--size", "96by80"])
    assert capsys.readouterr().err.count("WIDTHxHEIGHT") == 1
    assert args.func(args) == 0
    assert "wrote" in capsys.readouterr().out
    src = open_frames(tmp_path / "s" / "video.mp4")
    assert (src.frame_count, src.width, src.height) == (3, 96, 80)


def test_synth_command_writes_video_and_ground_truth(tmp_path):
    from workbench.cli import main

    out = tmp_path / "syn"
    assert main(["synth", "-o", str(out), "--frames", "4", "--size", "160x120", "--seed", "3"]) == 0
    src = open_frames(out / "video.mp4")
    assert (src.frame_count, src.width, src.height) == (4, 160, 120)
    with np.load(out / "ground_truth.npz") as z:
        assert z["landmarks"].shape == (4, 68, 2) and z["rotation"].shape == (4, 3, 3)
