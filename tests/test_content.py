"""Content Distance (paper sec. 9.3) with dlib's face-recognition ResNet standing in for OpenFace."""

from __future__ import annotations

import argparse
import csv

import cv2
import numpy as np
import pytest

from conftest import D18, DATA
from workbench.core.errors import WorkbenchError
from workbench.evaluate.content import (SAME_PERSON_THRESHOLD, FaceEmbedder, add_evaluate_command,
                                        content_distance, plot_curves, write_curves)
from workbench.video.io import open_frames

OBAMA = DATA / "portraits" / "face_recognition_obama.jpg"


@pytest.fixture(scope="module")
def embedder():
    return FaceEmbedder()


@pytest.fixture(scope="module")
def d18_frames():
    """d18 frames 0-29."""
    return [f for _, f in open_frames(D18).frames(0, 30)]


def _parser():
    p = argparse.ArgumentParser(prog="workbench")
    add_evaluate_command(p.add_subparsers(dest="command", required=True))
    return p


def test_same_image_gives_the_same_embedding(embedder, d18_frames):
    a = embedder.embed(d18_frames[0])
    b = embedder.embed(d18_frames[0].copy())
    assert a.shape == (128,) and np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, b)


def test_same_person_is_near_and_another_person_far(embedder, d18_frames):
    e0, e10 = embedder.embed(d18_frames[0]), embedder.embed(d18_frames[10])
    other = embedder.embed(cv2.imread(str(OBAMA)))
    assert other is not None
    assert np.linalg.norm(e0 - e10) < SAME_PERSON_THRESHOLD
    assert np.linalg.norm(e0 - other) > SAME_PERSON_THRESHOLD


def test_given_landmarks_replace_the_detector(embedder, d18_frames):
    from workbench_plugins.dlib_landmarks import DlibLandmarkDetector

    det = DlibLandmarkDetector()
    gray = cv2.cvtColor(d18_frames[10], cv2.COLOR_BGR2GRAY)
    pts = det.landmarks(gray, det.detect(gray)[0])
    with_points = embedder.embed(d18_frames[10], pts)
    # The box from the landmarks differs a little from the detector's; the descriptor barely moves.
    assert np.linalg.norm(with_points - embedder.embed(d18_frames[10])) < 0.15
    assert embedder.embed(d18_frames[10], np.full((68, 2), np.nan)) is None


def test_content_distance_of_the_first_30_frames(embedder, d18_frames):
    curve = content_distance(iter(d18_frames), embedder=embedder)
    assert curve.shape == (30,)
    assert curve[0] == 0.0
    assert np.all(np.isfinite(curve))
    # Same actor throughout: well below the same-person threshold.
    assert 0 < curve[1:].max() < SAME_PERSON_THRESHOLD


def test_a_frame_without_a_face_gives_nan(embedder, d18_frames):
    blank = np.full_like(d18_frames[0], 128)
    assert embedder.embed(blank) is None
    curve = content_distance([d18_frames[0], blank, d18_frames[1]], embedder=embedder)
    assert curve[0] == 0.0 and np.isnan(curve[1]) and np.isfinite(curve[2])
    # NaN landmarks count as no face; with no face in the first frame the curve is undefined.
    lm = np.full((2, 68, 2), np.nan)
    assert np.isnan(content_distance([d18_frames[0], d18_frames[1]], embedder=embedder, landmarks=lm)).all()


def test_csv_and_png(tmp_path):
    curves = {"ours": np.array([0.0, 0.1, np.nan, 0.3]), "2D warping": np.array([0.0, 0.2, 0.5])}
    png, table = tmp_path / "c.png", tmp_path / "c.csv"
    write_curves(curves, png, table)
    rows = list(csv.reader(open(table)))
    assert rows[0] == ["frame", "ours", "2D warping"]
    assert len(rows) == 5 and [r[0] for r in rows[1:]] == ["0", "1", "2", "3"]
    assert float(rows[2][1]) == pytest.approx(0.1) and float(rows[3][2]) == pytest.approx(0.5)
    assert rows[3][1] == "nan" and rows[4][2] == ""
    img = cv2.imread(str(png))
    assert img is not None and img.shape == (540, 960, 3)
    assert (img < 250).any(axis=2).mean() > 0.01  # something is drawn on the white canvas
    # Both curves' colours appear (matplotlib's first two tab10 colours, BGR).
    for bgr in [(180, 119, 31), (14, 127, 255)]:
        assert (np.abs(img.astype(int) - bgr).sum(2) < 30).sum() > 200
    # No file left under a temporary name.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.csv", "c.png"]


def test_plot_of_all_nan_and_empty_curves_does_not_fail():
    assert plot_curves({"none": np.full(5, np.nan), "empty": np.zeros(0)}).shape == (540, 960, 3)


def test_cli_on_a_short_clip(tmp_path, capsys):
    clip = tmp_path / "clip.avi"
    src = open_frames(D18)
    w = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 30, (src.width, src.height))
    for _, f in src.frames(0, 21):
        w.write(f)
    w.release()
    out = tmp_path / "out" / "curves.png"
    args = _parser().parse_args(["evaluate", "content-distance", str(clip), str(clip), "--labels", "a", "b",
                                 "-o", str(out), "--csv", str(tmp_path / "t.csv")])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "mean distance" in text and "a " in text
    rows = list(csv.reader(open(tmp_path / "t.csv")))
    assert rows[0] == ["frame", "a", "b"] and len(rows) == 22
    assert rows[1][1:] == ["0.000000", "0.000000"] and rows[5][1] == rows[5][2]
    assert out.exists()
    # The number of frames without a face is reported (0 here) on each label's line.
    line = next(s for s in text.splitlines() if s.startswith("a "))
    assert line.split()[1] == "21" and line.split()[-1] == "0"


def test_cli_rejects_a_wrong_number_of_labels(tmp_path):
    args = _parser().parse_args(["evaluate", "content-distance", str(D18), "--labels", "a", "b",
                                 "-o", str(tmp_path / "c.png")])
    with pytest.raises(WorkbenchError):
        args.func(args)
