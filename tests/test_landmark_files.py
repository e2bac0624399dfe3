"""Fitting another tracker's landmarks: OpenFace 2.0 CSV, .npy, a folder of iBUG .pts (docs/formats.md)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import D18
from workbench.core.errors import InputFileError
from workbench.fitting.landmark_files import read_landmark_track


def write_openface_csv(path, landmarks, confidence, success, *, faces=1, points=68):
    """The columns OpenFace 2.0's FeatureExtraction writes (a subset: pose and AUs left out), with its
    ", " separators; ``faces`` > 1 adds a second face per frame (face_id 1), shifted."""
    landmarks = landmarks[:, :points]
    head = ["frame", "face_id", "timestamp", "confidence", "success"] + [f"x_{i}" for i in range(points)] + \
        [f"y_{i}" for i in range(points)] + ["p_scale"]
    lines = [", ".join(head)]
    for t in range(len(landmarks)):
        for face in range(faces):
            L = np.nan_to_num(landmarks[t]) + 40.0 * face
            ok = int(success[t])
            vals = [str(t + 1), str(face), f"{t / 25:.3f}", repr(float(confidence[t])), str(ok)]
            vals += [repr(float(v)) if ok else "0" for v in L[:, 0]] + [repr(float(v)) if ok else "0" for v in L[:, 1]]
            lines.append(", ".join(vals + ["1.0"]))
    path.write_text("\n".join(lines) + "\n")


def test_an_openface_csv_of_dlibs_landmarks_fits_exactly_as_the_dlib_fit(d18_fit, model, tmp_path):
    """Another tracker's track is fitted with its points alone, so it is compared with dlib's fit with no
    second detector for the identity (FitOptions.identity_companion None)."""
    from workbench.fitting.fit import FitOptions
    from workbench.fitting.fit_video import fit_file

    track = d18_fit[1]
    result = fit_file(D18, model=model, options=FitOptions(identity_companion=None))[0]
    csv_path = tmp_path / "d18_openface.csv"
    write_openface_csv(csv_path, track.landmarks, track.confidence, track.valid, faces=2)
    imported, itrack = fit_file(D18, model=model, landmarks=csv_path)
    a, b = result.performance, imported.performance
    assert itrack.detector_name == "openface" and b.meta["correspondences_of"] == "dlib"
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_allclose(b.landmarks, a.landmarks, atol=0, equal_nan=True)
    np.testing.assert_allclose(b.identity, a.identity, atol=1e-12)
    np.testing.assert_allclose(b.fitted_landmarks, a.fitted_landmarks, atol=1e-9, equal_nan=True)


def test_failed_frames_of_the_other_tracker_are_not_fitted_and_are_reported(d18_fit, tmp_path):
    _, track = d18_fit
    success = track.valid.copy()
    success[[5, 6, 100]] = False
    csv_path = tmp_path / "failed.csv"
    write_openface_csv(csv_path, track.landmarks, track.confidence, success)
    out = tmp_path / "d18.perf.npz"
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "fit", str(D18), "--landmarks", str(csv_path), "-o",
                        str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "frame 5: the openface track marks it as failed" in r.stdout and "frame 100:" in r.stdout
    from workbench.fitting.performance import load_performance

    perf = load_performance(out)
    assert not perf.valid[[5, 6, 100]].any() and perf.valid[7] and np.isnan(perf.fitted_landmarks[5]).all()


def test_npy_and_pts_tracks_read_as_the_landmarks_they_hold(d18_fit, model, tmp_path):
    _, track = d18_fit
    L = track.landmarks.copy()
    L[3] = np.nan
    np.save(tmp_path / "t.npy", L)
    got = read_landmark_track(tmp_path / "t.npy", 216, (480, 480), model)
    assert got.detector_name == "npy" and not got.valid[3] and got.valid[4]
    np.testing.assert_array_equal(got.landmarks[4], L[4])
    folder = tmp_path / "pts"
    folder.mkdir()
    for t in range(216):
        P = np.nan_to_num(L[t]) + 0.5  # .pts counts from the top-left pixel's corner
        (folder / f"frame_{t:04d}.pts").write_text("version: 1\nn_points: 68\n{\n"
                                                   + "\n".join(f"{float(x)!r} {float(y)!r}" for x, y in P) + "\n}\n")
    got = read_landmark_track(folder, 216, (480, 480), model, frames=(10, 20))
    assert got.detector_name == "pts" and got.landmarks.shape == (10, 68, 2)
    np.testing.assert_allclose(got.landmarks, L[10:20], atol=1e-12)
    assert got.confidence.shape == (10,) and (got.confidence > 0).all()


@pytest.mark.parametrize("case, message", [
    ("frames", "has landmarks for 215 frames but the video has 216"),
    ("points", "holds an array of shape (216, 67, 2)"),
    ("columns", "is not an OpenFace landmark CSV: it lacks the columns x_67, y_67"),
    ("normalised", "landmarks lie far outside the 480x480 video"),
])
def test_a_track_that_does_not_match_the_video_is_refused_with_the_reason(d18_fit, tmp_path, case, message):
    _, track = d18_fit
    L = np.nan_to_num(track.landmarks)
    if case == "frames":
        path = tmp_path / "short.npy"
        np.save(path, L[:215])
    elif case == "points":
        path = tmp_path / "p67.npy"
        np.save(path, L[:, :67])
    elif case == "normalised":
        path = tmp_path / "unit.npy"
        np.save(path, L / 480.0 * 1000.0 + 5000.0)
    else:
        path = tmp_path / "bad.csv"
        write_openface_csv(path, L, track.confidence, track.valid, points=67)
    out = tmp_path / "out.perf.npz"
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "fit", str(D18), "--landmarks", str(path), "-o",
                        str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and message in r.stderr and str(path) in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not out.exists()
    with pytest.raises(InputFileError):
        read_landmark_track(path, 216, (480, 480), None)
