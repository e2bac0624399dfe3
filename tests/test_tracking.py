"""Landmarks that stay on the face: no drift against fresh detection, a confidence per frame, a second detector.

Real clips from ../shared/data/videos and the human-annotated 300-W image; the
MediaPipe weights are fetched by ``workbench models fetch mediapipe`` (the
fixture runs the same code, which verifies their checksums).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from conftest import D18, DATA, IMAGE_0010, read_pts
from workbench.fitting.confidence import INNER, confidence_terms, landmark_confidence, nonrigid_motion
from workbench.fitting.tracking import reference_shape, track_frames
from workbench.fitting.performance import LOW_CONFIDENCE
from workbench.model.landmarks import normalised_error
from workbench.video.io import open_frames

D12 = DATA / "videos" / "liveportrait_d12.mp4"


@pytest.fixture(scope="module")
def mediapipe():
    from workbench.fitting.fit_video import default_detector
    from workbench_plugins.mediapipe_weights import fetch

    fetch()  # a no-op when the verified files are there (CI fetches them in .ci/run)
    return default_detector("mediapipe")


def test_d12_tracked_landmarks_agree_with_fresh_detection(model):
    """The hard clip: head turns, smiles, glasses. The earlier tracker was off on 38-43 % of its frames."""
    from workbench.fitting.fit_video import default_detector

    frames = [f for _, f in open_frames(D12).frames(0, 183)]
    track = track_frames(enumerate(frames), len(frames), default_detector(), model)
    from workbench.evaluate.bench_track import fresh_track

    fresh = fresh_track(default_detector(upsample=1), frames, step=2)
    err = normalised_error(track.landmarks, fresh, INNER)
    err = err[np.isfinite(err)]
    print(f"d12 tracked vs fresh (every 2nd frame, {err.size}): median {np.median(err):.4f}, "
          f"off by > 0.05 on {100 * np.mean(err > 0.05):.1f} %, {track.n_reanchors} re-anchors")
    assert track.valid.all() and err.size >= 90
    assert np.median(err) <= 0.02
    assert np.mean(err <= 0.05) >= 0.95
    assert track.n_reanchors > 0  # the checks did catch drift here


def test_confidence_flags_a_covered_face(model):
    """d18 with the lower half of the face covered by a flat patch on frames 20-22."""
    from workbench.fitting.fit_video import default_detector

    frames = [f for _, f in open_frames(D18).frames(0, 40)]
    clean = track_frames(enumerate(frames), len(frames), default_detector(), model)
    covered = [f.copy() for f in frames]
    for t in (20, 21, 22):
        p = clean.landmarks[t]
        x0, x1 = int(p[:, 0].min()) - 10, int(p[:, 0].max()) + 10
        y0, y1 = int(p[30, 1]), int(p[:, 1].max()) + 15
        covered[t][y0:y1, x0:x1] = covered[t][y0:y1, x0:x1].mean((0, 1)).astype(np.uint8)
    track = track_frames(enumerate(covered), len(covered), default_detector(), model)
    low = ~track.valid | (track.confidence < LOW_CONFIDENCE)
    print("confidence around the cover:", np.round(track.confidence[17:26], 2).tolist())
    assert low[20:23].all()
    assert not low[:18].any() and not low[26:].any()
    assert clean.confidence.min() >= LOW_CONFIDENCE


def test_confidence_flags_shifted_landmarks(d18_fit, model):
    """The failure the issue saw: one frame's mouth points moved onto the chin."""
    track = d18_fit[1]
    L = track.landmarks.copy()
    k = 100
    L[k, 48:68, 1] += 0.3 * np.linalg.norm(L[k, 45] - L[k, 36])
    ref = reference_shape(model)
    before = landmark_confidence(track.landmarks, track.valid, ref)
    after = landmark_confidence(L, track.valid, ref)
    terms = confidence_terms(L, track.valid, track.checked, track.agreement, track.reanchored, ref)
    assert before.min() >= LOW_CONFIDENCE
    assert after[k] < 0.05 and terms["motion"][k] > 0.05
    # Only the frame and its two neighbours (whose second difference sees it) change.
    others = np.r_[0:k - 1, k + 2:len(L)]
    np.testing.assert_allclose(after[others], before[others])


def test_nonrigid_motion_ignores_head_motion():
    """A shape that moves, turns and scales fast has no non-rigid motion; a sliding mouth has."""
    from workbench.model.sfm import load_model

    ref = reference_shape(load_model())
    T = 12
    L = np.empty((T, 68, 2))
    for t in range(T):
        a = 0.2 * np.sin(t)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        L[t] = (1 + 0.1 * np.cos(2 * t)) * ref @ R.T + [40.0 * t, 15.0 * (t % 3)]
    assert nonrigid_motion(L).max() < 1e-9 and nonrigid_motion(L, causal=True).max() < 1e-9
    L[6, 48:68] += [0.0, 8.0]
    m = nonrigid_motion(L)
    assert m[6] > 0.02 and np.argmax(m) == 6


def test_low_confidence_frames_render_unedited(tmp_path, model, d18_fit, d18_bench_edit):
    from workbench.render.compose import RenderSettings
    from workbench.render.video_render import render_video

    perf = d18_fit[0].performance
    low = [3, 4, 9]
    import copy

    p = copy.copy(perf)
    p.confidence = perf.confidence.copy()
    p.confidence[low] = 0.1
    src = open_frames(D18)
    out = tmp_path / "low.mp4"
    summary = render_video(src, p, out, texcoords=model.texcoords, edit=d18_bench_edit[1],
                           settings=RenderSettings(mode="direct"), background="none", lossless=True, frames=(0, 12))
    assert sorted(summary.passed_through) == low
    assert all("landmark confidence 0.10" in why for why in summary.passed_through.values())
    rendered = [f for _, f in open_frames(out).frames(0, 12)]
    original = [f for _, f in src.frames(0, 12)]
    for t in range(12):
        diff = np.abs(rendered[t].astype(int) - original[t].astype(int)).max()
        if t in low:
            assert diff <= 2  # lossless H.264 in YUV: colour conversion only
        else:
            assert diff > 20  # the edit is there


def test_version_1_performance_files_still_load(tmp_path, d18_fit):
    import json

    from workbench.fitting.performance import ARRAYS, load_performance

    perf = d18_fit[0].performance
    path = tmp_path / "v1.perf.npz"
    meta = dict(perf.meta, format="workbench.performance", version=1)
    meta.pop("confidence_threshold", None)
    np.savez_compressed(path, meta=np.array(json.dumps(meta)), **{k: np.asarray(getattr(perf, k)) for k in ARRAYS})
    old = load_performance(path)
    np.testing.assert_array_equal(old.confidence, perf.valid.astype(float))
    assert old.trusted.all() == perf.valid.all()
    new = tmp_path / "v2.perf.npz"
    perf.save(new)
    np.testing.assert_allclose(load_performance(new).confidence, perf.confidence)


def test_fit_prints_the_confidence_and_picks_trusted_frames(tmp_path, capsys, d18_fit):
    import copy

    from workbench.cli import confidence_report
    from workbench.gui.project import most_frontal_frame

    perf = d18_fit[0].performance
    best = most_frontal_frame(perf)
    p = copy.copy(perf)
    p.confidence = perf.confidence.copy()
    p.confidence[best] = 0.0
    assert most_frontal_frame(p) != best and p.trusted[most_frontal_frame(p)]
    text = confidence_report(p, d18_fit[1])
    assert "1 frames below 0.30" in text and f": {best}" in text and "median" in text


def test_mediapipe_meets_its_ground_truth_nme_on_300w(mediapipe):
    """The second detector, on the human-annotated 300-W image: inner-51 NME <= 0.05, all 68 <= 0.06."""
    img = cv2.imread(str(IMAGE_0010))
    truth = read_pts(IMAGE_0010.with_suffix(".pts"))
    boxes = mediapipe.detect(img)
    assert len(boxes) >= 1
    k = int(np.argmin(np.linalg.norm((boxes[:, :2] + boxes[:, 2:]) / 2 - truth.mean(0), axis=1)))
    p = mediapipe.landmarks(img, boxes[k])
    inner, every = normalised_error(p, truth, INNER), normalised_error(p, truth, np.arange(68))
    print(f"mediapipe on 300-W image_0010: inner {inner:.4f}, all 68 {every:.4f}")
    assert inner <= 0.05 and every <= 0.06


def test_mediapipe_tracks_d18_and_fits(model, mediapipe):
    from workbench.fitting.fit_video import fit_file

    result, track = fit_file(D18, model=model, detector=mediapipe, frames=(0, 60))
    perf = result.performance
    assert perf.valid.all() and perf.meta["detector"] == "mediapipe"
    nme = normalised_error(perf.fitted_landmarks, perf.landmarks, model.inner_landmarks)
    assert np.nanmean(nme) < 0.04
    assert track.confidence.min() >= LOW_CONFIDENCE


def test_mapping_rows_are_convex_combinations():
    from workbench_plugins.mediapipe_landmarks import load_mapping

    W = load_mapping()
    assert W.shape == (68, 468) and (W >= 0).all()
    np.testing.assert_allclose(W.sum(1), 1.0, atol=1e-5)
    assert ((W > 0).sum(1) <= 6).all()


def test_weights_with_a_wrong_checksum_are_refused(tmp_path, mediapipe, capsys):
    import shutil

    from workbench.cli import main
    from workbench_plugins.mediapipe_weights import model_paths

    for name, path in model_paths().items():
        shutil.copy(path, tmp_path / name)
    with open(tmp_path / "face_landmark.tflite", "r+b") as fh:
        fh.seek(1000)
        fh.write(b"\0" * 16)
    from workbench.core.errors import WorkbenchError

    with pytest.raises(WorkbenchError, match="checksum differs"):
        model_paths(tmp_path)
    rc = main(["models", "fetch", "mediapipe", "--dir", str(tmp_path / "elsewhere"), "--wheel",
               str(tmp_path / "face_landmark.tflite")])
    assert rc == 2 and "SHA-256 differs" in capsys.readouterr().err


def test_a_plugin_with_the_two_argument_protocol_still_tracks(model):
    """A detector written before ``previous`` was added: landmarks(image, box) is called without it."""
    from workbench.fitting.fit_video import default_detector

    inner = default_detector()

    class Old:
        name = "old"

        def detect(self, image):
            return inner.detect(image)

        def landmarks(self, image, box):
            return inner.landmarks(image, box)

    frames = [f for _, f in open_frames(D18).frames(0, 20)]
    track = track_frames(enumerate(frames), len(frames), Old(), model)
    ref = track_frames(enumerate(frames), len(frames), inner, model)
    assert track.valid.all()
    np.testing.assert_allclose(track.landmarks, ref.landmarks)


def test_performance_fields_that_change_behaviour_are_typed_and_survive_a_file(tmp_path, d18_fit):
    import dataclasses

    from workbench.fitting.performance import load_performance

    perf = d18_fit[0].performance
    assert perf.first_frame == 0 and perf.confidence_threshold == 0.3 and perf.landmark_offsets.shape == (68, 3)
    assert not {"first_frame", "confidence_threshold", "landmark_offsets"} & set(perf.meta)
    cut = dataclasses.replace(perf, first_frame=40, confidence_threshold=0.5)
    path = tmp_path / "p.perf.npz"
    cut.save(path)
    back = load_performance(path)
    assert (back.first_frame, back.confidence_threshold) == (40, 0.5)
    np.testing.assert_array_equal(back.landmark_offsets, perf.landmark_offsets)
    assert back.trusted.sum() == (perf.valid & (perf.confidence >= 0.5)).sum()
    # Older code that passes them as meta entries still builds the same Performance.
    old = dataclasses.replace(perf, first_frame=None, confidence_threshold=None, landmark_offsets=None,
                              meta=dict(perf.meta, first_frame=7, landmark_offsets=perf.landmark_offsets.tolist()))
    assert old.first_frame == 7 and "first_frame" not in old.meta
    np.testing.assert_array_equal(old.landmark_offsets, perf.landmark_offsets)


def test_a_scaled_performance_projects_its_meshes_onto_its_scaled_landmarks(d18_fit):
    perf = d18_fit[0].performance
    t = 100
    for k, size, offset in ((0.5, None, (0.0, 0.0)), (1.5, (1280, 720), (100.0, 0.0))):
        p = perf.scaled(k, image_size=size, offset=offset)
        assert tuple(p.image_size) == (size or (240, 240))
        # The same meshes, seen by the scaled camera, land on the scaled fitted landmarks.
        np.testing.assert_allclose(p.landmark_points(t), p.fitted_landmarks[t], atol=1e-9, equal_nan=True)
        np.testing.assert_allclose(p.fitted_landmarks[t], (perf.fitted_landmarks[t] + 0.5) * k - 0.5 + offset,
                                   atol=1e-9)
        np.testing.assert_allclose(p.residual, p.landmarks - p.fitted_landmarks, atol=1e-9, equal_nan=True)
    assert perf.scaled(1.0).focal == perf.focal


def test_a_smoothed_performance_keeps_the_motion_and_removes_jitter(d18_fit):
    perf = d18_fit[0].performance
    s = perf.smoothed(1.5)
    assert s is not perf and perf.smoothed(0) is perf
    # Frame-to-frame translation jumps (jitter) shrink; the mean pose over the clip does not move.
    jump = lambda p: np.median(np.linalg.norm(np.diff(p.translation[p.trusted], axis=0), axis=1))
    assert jump(s) < 0.8 * jump(perf)
    np.testing.assert_allclose(s.translation[s.trusted].mean(0), perf.translation[perf.trusted].mean(0), atol=0.2)
    R = s.rotation[s.trusted]
    np.testing.assert_allclose(np.einsum("tij,tkj->tik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)


def test_rows_of_a_performance_are_its_frames_and_match_the_footage_and_the_smoothing(d18_fit):
    """A chunk's rows: the same meshes at the same video frames, the footage check still passes, and with
    the smoothing radius on both sides (batch.chunks.chunk_rows) the chunk's smoothed poses are the whole's."""
    from workbench.batch.chunks import chunk_rows
    from workbench.fitting.performance import check_match
    from workbench.video.io import open_frames

    perf = d18_fit[0].performance
    part = perf.rows(100, 150)
    assert part.n_frames == 50 and part.first_frame == 100
    np.testing.assert_array_equal(part.camera_vertices(7), perf.camera_vertices(107))
    assert check_match(open_frames(perf.meta["video"]), part) == 100
    rows, a, b = chunk_rows(perf, 100, 150, 10, 1.5)
    whole, chunk = perf.smoothed(1.5), rows.smoothed(1.5)
    np.testing.assert_allclose(chunk.rotation[a - 10:b], whole.rotation[90:150], atol=1e-12)
    np.testing.assert_allclose(chunk.translation[a - 10:b], whole.translation[90:150], atol=1e-12)


def test_a_photo_s_small_faces_are_found_as_dlib_s_own_example_finds_them(model):
    """dlib_examples/2008_004176.jpg (480x438) has 7 faces of 20-30 px between the eyes, too small for
    the HOG detector at the photo's size (it finds none). A single image is looked at again at twice its
    size: all 7 are found, as dlib's example found them at upsample 1 (``testing_with_face_landmarks.xml``),
    and the largest face's 68 points are within 0.5 px of the points that example wrote (measured 0.16 px;
    on 2008_002470 0.22 px, 2008_007676 0.40 px, and 1.68 px on 2007_007763, whose eyes are 17 px apart)."""
    import xml.etree.ElementTree as ET

    from workbench.fitting.fit_video import default_detector

    folder = DATA / "faces" / "dlib_examples"
    image = cv2.imread(str(folder / "2008_004176.jpg"))
    track = track_frames(iter([(0, image)]), 1, default_detector(), model)
    assert track.valid[0] and track.faces_found == 7
    root = ET.parse(folder / "testing_with_face_landmarks.xml").getroot()
    faces = [np.array([[float(p.get("x")), float(p.get("y"))] for p in sorted(b.iter("part"), key=lambda p: p.get("name"))])
             for im in root.iter("image") if im.get("file") == "2008_004176.jpg" for b in im.iter("box")]
    assert len(faces) == 7
    assert min(np.linalg.norm(track.landmarks[0] - f, axis=1).mean() for f in faces) < 0.5
    # A video's frames are not enlarged: a frame without a face costs one detection.
    video = track_frames(iter([(0, image), (1, image)]), 2, default_detector(), model)
    assert not video.valid.any()


def test_a_second_detector_is_tracked_on_the_same_decoded_frames(model, mediapipe):
    """The identity's companion (FitOptions.identity_companion) rides on the first detector's decode: each
    frame is decoded once, and the companion's points are those of its own pass, where both agree."""
    from workbench.fitting.fit_video import default_detector
    from workbench.fitting.tracking import COMPANION_AGREEMENT_NME

    frames = [f for _, f in open_frames(D18).frames(0, 60)]
    given = []

    def decoded():
        for i, f in enumerate(frames):
            given.append(i)
            yield i, f

    ticks = []
    both = track_frames(decoded(), len(frames), default_detector(), model, companion=mediapipe,
                        progress=lambda: ticks.append(1))
    alone = track_frames(enumerate(frames), len(frames), default_detector(), model)
    own = track_frames(enumerate(frames), len(frames), mediapipe, model)
    c = both.companion
    assert given == list(range(60)) and len(ticks) == 60
    np.testing.assert_array_equal(both.landmarks, alone.landmarks)  # the first tracker is untouched
    assert c.detector == "mediapipe" and c.valid.sum() >= 55 and c.seconds > 0
    np.testing.assert_array_equal(c.landmarks[c.valid], own.landmarks[c.valid])
    assert np.isnan(c.landmarks[~c.valid]).all()
    agree = normalised_error(c.landmarks[c.valid], both.landmarks[c.valid], model.inner_landmarks)
    assert agree.max() <= COMPANION_AGREEMENT_NME
    assert (c.valid == (own.valid & both.valid)).all()  # on d18 the two never disagree by that much
    half = both.rows(10, 40)
    assert half.companion.landmarks.shape == (30, 68, 2) and half.companion.seconds == c.seconds
