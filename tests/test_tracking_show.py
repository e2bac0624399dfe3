"""Tracking through frames without a face, and the debug overlay."""

from __future__ import annotations

import cv2
import numpy as np

from conftest import D18
from workbench.cli import main
from workbench.video.io import open_frames


def _gap_video(path):
    """d18 frames 0-9, five blank frames, d18 frames 10-19 (MJPG AVI)."""
    src = open_frames(D18)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (src.width, src.height))
    frames = [f for _, f in src.frames(0, 20)]
    for f in frames[:10] + [np.full_like(frames[0], 128)] * 5 + frames[10:]:
        w.write(f)
    w.release()


def test_frames_without_a_face_are_marked_and_the_run_goes_on(tmp_path, model):
    from workbench.fitting.fit_video import fit_file

    video = tmp_path / "gap.avi"
    _gap_video(video)
    result, track = fit_file(video, model=model)
    perf = result.performance
    expected = np.r_[np.ones(10, bool), np.zeros(5, bool), np.ones(10, bool)]
    np.testing.assert_array_equal(perf.valid, expected)
    assert set(track.reasons) == set(range(10, 15))
    assert all(r == "no face detected" for r in track.reasons.values())
    assert np.isnan(perf.landmarks[10:15]).all() and np.isnan(perf.fitted_landmarks[10:15]).all()
    # The face is found again after the gap and fitted as well as before it.
    from workbench.model.landmarks import normalised_error

    err = normalised_error(perf.fitted_landmarks, perf.landmarks, model.inner_landmarks)
    assert np.nanmax(err[15:]) < 0.04


def test_show_draws_landmarks_and_mesh(tmp_path, d18_fit, capsys):
    perf = d18_fit[0].performance
    p = tmp_path / "d18.perf.npz"
    perf.save(p)
    png = tmp_path / "f40.png"
    assert main(["show", str(p), "--frame", "40", "-o", str(png)]) == 0
    img = cv2.imread(str(png))
    orig = open_frames(D18).read(40)
    assert img.shape == orig.shape
    # Every fitted landmark's pixel is drawn red, every detected one green (BGR).
    for q in np.round(perf.landmarks[40]).astype(int):
        b, g, r = img[q[1], q[0]].astype(int)
        assert g > 150 and r < 120 and b < 120
    fitted = perf.fitted_landmarks[40][np.isfinite(perf.fitted_landmarks[40, :, 0])]
    red = [img[q[1], q[0]] for q in np.round(fitted).astype(int)]
    assert np.mean([p[2] > 150 and p[1] < 150 for p in red]) > 0.5  # others are covered by green dots
    # The wireframe changes pixels across the face, not outside it.
    diff = np.abs(img.astype(int) - orig.astype(int)).sum(2) > 30
    x0, y0 = np.nanmin(perf.fitted_landmarks[40], 0).astype(int)
    x1, y1 = np.nanmax(perf.fitted_landmarks[40], 0).astype(int)
    assert diff[y0:y1, x0:x1].mean() > 0.3
    assert diff[:, : max(x0 - 60, 1)].mean() < 0.01


def test_show_writes_a_video(tmp_path, d18_fit):
    p = tmp_path / "d18.perf.npz"
    d18_fit[0].performance.save(p)
    out = tmp_path / "overlay.mp4"
    assert main(["show", str(p), "--frames", "0:12", "-o", str(out)]) == 0
    src = open_frames(out)
    assert src.frame_count == 12 and (src.width, src.height) == (480, 480)
