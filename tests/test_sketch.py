"""Sketch mapping (paper sec. 5): stroke files, key points, HMM + Viterbi, eq. 7, the stroke benchmark."""

from __future__ import annotations

import itertools
import json

import cv2
import numpy as np
import pytest

from workbench.cli import main
from workbench.core.errors import InputFileError
from workbench.model.landmarks import load_groups
from workbench.sketch.deform import _energy, deform_group, segment_angle_error
from workbench.sketch.sketch_edit import map_sketch
from workbench.sketch.keypoints import face_frame, normalise, resample, stroke_distance
from workbench.sketch.mapping import emission, transition_matrix, viterbi
from workbench.sketch.strokes import Sketch, Stroke, load_sketch, parse_sketch

GROUPS = load_groups()
NAMES = GROUPS.names


@pytest.fixture(scope="module")
def frame40(d18_fit):
    """Detected landmarks (68, 2) of d18 frame 40 (neutral, frontal)."""
    return d18_fit[1].landmarks[40]


def _sketch(strokes, frame=40, size=(480, 480)):
    return Sketch(frame, size, tuple(Stroke(np.asarray(s, float)) for s in strokes))


def _between_lid_and_brow(L, f, side="right"):
    """A stroke between an upper eyelid and its eyebrow: (1 - f) lid + f brow (pixels)."""
    lid = resample(L[GROUPS.indices[GROUPS.index(f"{side}_upper_eyelid")]], 24)
    brow = resample(L[GROUPS.indices[GROUPS.index(f"{side}_eyebrow")]], 24)
    return (1 - f) * lid + f * brow


# -- the stroke file ----------------------------------------------------------------------------------------------


def test_groups_are_named_as_specified():
    assert NAMES == ("jaw", "right_eyebrow", "left_eyebrow", "nose_bridge", "nose_base", "right_upper_eyelid",
                     "right_lower_eyelid", "left_upper_eyelid", "left_lower_eyelid", "upper_outer_lip",
                     "lower_outer_lip", "upper_inner_lip", "lower_inner_lip")
    idx = dict(zip(NAMES, (list(i) for i in GROUPS.indices)))
    assert idx["jaw"] == list(range(17)) and idx["right_lower_eyelid"] == [39, 40, 41, 36]
    assert idx["lower_outer_lip"] == [54, 55, 56, 57, 58, 59, 48] and idx["lower_inner_lip"] == [64, 65, 66, 67, 60]
    for a, b in [("right_upper_eyelid", "right_lower_eyelid"), ("left_upper_eyelid", "left_lower_eyelid"),
                 ("right_eyebrow", "left_eyebrow"), ("upper_outer_lip", "lower_outer_lip"),
                 ("upper_inner_lip", "lower_inner_lip"), ("upper_outer_lip", "upper_inner_lip"),
                 ("lower_outer_lip", "lower_inner_lip")]:
        assert GROUPS.is_related(a, b) and GROUPS.is_related(b, a)
    assert not GROUPS.is_related("right_eyebrow", "right_upper_eyelid")


@pytest.mark.parametrize("text, message", [
    ("{not json", "not valid JSON"),
    ('{"version": 2, "frame": 0, "image_size": [10, 10], "strokes": []}', "version 2 is not supported"),
    ('{"version": 1, "strokes": []}', "needs 'frame'"),
    ('[1, 2]', "JSON object"),
])
def test_bad_stroke_files_are_refused(tmp_path, text, message):
    p = tmp_path / "s.json"
    p.write_text(text)
    with pytest.raises(InputFileError, match=message) as info:
        load_sketch(p)
    assert str(p) in str(info.value)


def test_bad_strokes_are_rejected_with_a_reason(frame40):
    L = frame40
    doc = {"version": 1, "frame": 40, "image_size": [480, 480], "strokes": [
        {"points": L[17:22].tolist()},
        {"points": [[1.0, float("nan")], [2.0, 3.0]]},
        {"points": [[1.0, float("inf")], [2.0, 3.0]]},
        {"points": []},
        {"points": [[100.0, 100.0]]},
        {"points": [[100.0, 100.0], [100.0, 100.0]]},
        {"points": [[-50.0, -50.0], [-60.0, -40.0]]},
        {"points": L[22:27].tolist()},
    ]}
    sketch = parse_sketch(json.loads(json.dumps(doc)))  # NaN and Infinity survive Python's JSON
    edit = map_sketch(L, sketch)
    groups = [None if m.group is None else NAMES[m.group] for m in edit.matches]
    assert groups == ["right_eyebrow", None, None, None, None, None, None, "left_eyebrow"]
    reasons = [m.reason for m in edit.matches[1:7]]
    assert reasons == ["NaN or infinite coordinates"] * 2 + ["empty stroke"] + \
        ["single-point stroke (needs at least two distinct points)"] * 2 + ["stroke lies entirely outside the image"]


def test_no_strokes_changes_nothing(frame40):
    edit = map_sketch(frame40, _sketch([]))
    np.testing.assert_array_equal(edit.edited_landmarks, frame40)
    assert not edit.edited.any() and edit.matches == []


# -- key points and distance ----------------------------------------------------------------------------------------


def test_resample_by_arc_length():
    p = np.array([[0.0, 0], [1, 0], [1, 1], [1, 1]])  # an L with a repeated end point
    np.testing.assert_allclose(resample(p, 5), [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1]])


def test_distance_is_direction_free_and_scale_free(frame40):
    g = frame40[17:22]
    # Drawn backwards over the group itself: matched in reverse, key points within a pixel of the
    # landmarks (key points are equally spaced by arc length, landmarks nearly so).
    d, rev, kp = stroke_distance(g[::-1], g)
    assert rev and d < 0.5 and np.abs(kp - g).max() < 1.0
    assert stroke_distance(g, g)[0] == pytest.approx(d) and not stroke_distance(g, g)[1]
    # The same sketch on a frame scaled 2x (another resolution) gives the same normalised distance.
    s = g + [0.0, -6.0]
    o1, k1 = face_frame(frame40)
    o2, k2 = face_frame(2 * frame40)
    d1 = stroke_distance(normalise(s, o1, k1), normalise(g, o1, k1))[0]
    d2 = stroke_distance(normalise(2 * s, o2, k2), normalise(2 * g, o2, k2))[0]
    assert d1 == pytest.approx(d2) and d1 == pytest.approx(6.0 / k1, rel=0.05)  # a 6 px shift


# -- HMM ------------------------------------------------------------------------------------------------------------


def test_transition_matrix_doubles_related_pairs():
    A = transition_matrix(GROUPS)
    np.testing.assert_allclose(A.sum(1), 1.0)
    u, l = GROUPS.index("right_upper_eyelid"), GROUPS.index("right_lower_eyelid")
    b = GROUPS.index("right_eyebrow")
    assert A[l, u] == pytest.approx(2 * A[l, b])


def test_emission_cut_at_three_sigma():
    P = emission(np.array([[0.0, 0.1, 0.299, 0.301]]), 0.1)
    np.testing.assert_allclose(P[0, :3], np.exp(-np.array([0.0, 0.1, 0.299]) ** 2 / 0.02))
    assert P[0, 3] == 0.0


def test_viterbi_matches_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(20):
        G, K = 4, 4
        log_pi = np.log(rng.dirichlet(np.ones(G)))
        log_A = np.log(rng.dirichlet(np.ones(G), size=G))
        log_B = np.log(rng.random((K, G)))
        best = max(itertools.product(range(G), repeat=K),
                   key=lambda s: log_pi[s[0]] + log_B[0, s[0]] + sum(log_A[s[i - 1], s[i]] + log_B[i, s[i]]
                                                                        for i in range(1, K)))
        assert tuple(viterbi(log_pi, log_A, log_B)) == best


def test_paper_figure_5_ambiguous_stroke(frame40):
    """A stroke between brow and upper eyelid, drawn after the lower eyelid: HMM -> eyelid, geometry -> brow."""
    from workbench.sketch.mapping import load_matcher

    L = frame40
    lower = L[[39, 40, 41, 36]]
    amb = _between_lid_and_brow(L, 0.53)
    sketch = _sketch([lower, amb])
    hmm = map_sketch(L, sketch)
    geo = map_sketch(L, sketch, matcher=load_matcher("geometry", GROUPS))
    assert [NAMES[m.group] for m in hmm.matches] == ["right_lower_eyelid", "right_upper_eyelid"]
    assert NAMES[geo.matches[1].group] == "right_eyebrow"
    # Alone (no partner stroke before it) the HMM also reads it as the brow: the order is what decides.
    assert NAMES[map_sketch(L, _sketch([amb])).matches[0].group] == "right_eyebrow"


def test_rejected_stroke_between_two_valid_ones(frame40):
    L = frame40
    lower = L[[39, 40, 41, 36]]
    scribble = np.array([[150.0, 330.0], [170, 320], [160, 345], [180, 335]])  # on the right cheek
    amb = _between_lid_and_brow(L, 0.53)
    edit = map_sketch(L, _sketch([lower, scribble, amb]))
    assert edit.matches[1].group is None and "3 sigma" in edit.matches[1].reason
    assert [NAMES[edit.matches[k].group] for k in (0, 2)] == ["right_lower_eyelid", "right_upper_eyelid"]


def test_mapping_is_deterministic(frame40):
    L = frame40
    sk = _sketch([L[48:55] * 1.02, L[17:22] + [0, -5], L[27:31]])
    a, b = map_sketch(L, sk), map_sketch(L, sk)
    assert [m.group for m in a.matches] == [m.group for m in b.matches]
    np.testing.assert_array_equal(a.edited_landmarks, b.edited_landmarks)


# -- eq. 7 ----------------------------------------------------------------------------------------------------------


def test_deformation_trades_position_for_shape():
    rng = np.random.default_rng(0)
    g = np.c_[np.linspace(0, 1, 7), 0.2 * np.sin(np.linspace(0, np.pi, 7))]
    s = 1.2 * g + rng.normal(0, 0.03, g.shape)
    free, e0, _ = deform_group(s, g, weight=0.0)
    np.testing.assert_allclose(free, s)  # no prior: the landmarks go onto the stroke
    previous = segment_angle_error(s, g)
    for w in (0.01, 0.05, 0.5):
        gh, e, it = deform_group(s, g, weight=w)
        err = segment_angle_error(gh, g)
        assert err < previous  # more weight, closer to the original shape
        assert e <= _energy(s, s, np.diff(g, axis=0), w) + 1e-12  # descent from g^ = s lowers eq. 7
        assert it < 500
        previous = err
    # Converged: the energy does not drop by moving any point a little.
    gh, e, _ = deform_group(s, g, weight=0.05)
    d0 = np.diff(g, axis=0)
    for i in range(len(g)):
        for delta in ([1e-4, 0], [0, 1e-4], [-1e-4, 0], [0, -1e-4]):
            moved = gh.copy()
            moved[i] += delta
            assert _energy(moved, s, d0, 0.05) >= e - 1e-9


def test_shared_corners_and_unedited_groups(frame40):
    L = frame40
    up, low = L[[36, 37, 38, 39]], L[[39, 40, 41, 36]]
    edit_up = map_sketch(L, _sketch([up + [0, -4]]))
    assert edit_up.edited[[36, 37, 38, 39]].all() and edit_up.edited.sum() == 4
    both = map_sketch(L, _sketch([up + [0, -4], low + [0, 4]]))
    # Corners 36 and 39 belong to both lids: they take the mean of the two deformed lids.
    ups = both.edited_landmarks[[37, 38]]
    lows = both.edited_landmarks[[40, 41]]
    assert np.all(ups[:, 1] < L[[37, 38], 1] - 2) and np.all(lows[:, 1] > L[[40, 41], 1] + 2)
    assert abs(both.edited_landmarks[36, 1] - L[36, 1]) < 1.0
    untouched = np.setdiff1d(np.arange(68), [36, 37, 38, 39, 40, 41])
    np.testing.assert_array_equal(both.edited_landmarks[untouched], L[untouched])


# -- the benchmark, on fixed seeds ----------------------------------------------------------------------------------


def test_stroke_benchmark_meets_the_targets(d18_fit, model):
    from workbench.core.paths import shared_dir
    from workbench.evaluate.bench_sketch import stroke_benchmark
    from workbench.fitting.tracking import track_frames
    from workbench.fitting.fit_video import default_detector
    from workbench.video.io import open_frames

    d13 = open_frames(shared_dir() / "data" / "videos" / "liveportrait_d13.mp4")
    t13 = track_frames(d13.frames(0, 200), 200, default_detector(), model)
    frames = [d18_fit[1].landmarks[i] for i in range(0, 216, 36)] + [t13.landmarks[i] for i in range(0, 200, 50)]
    res = stroke_benchmark(frames, n_per_frame=8, seed=7)
    acc = res["accuracy"]
    print({m: {k: round(v, 3) for k, v in a.items()} for m, a in acc.items()}, res["counts"])
    assert acc["hmm"]["clean"] >= 0.99 and acc["hmm"]["noisy"] >= 0.95
    assert acc["hmm"]["ambiguous"] >= 0.90 and acc["hmm"]["invalid"] >= 0.95
    assert acc["hmm"]["ambiguous"] > acc["geometry"]["ambiguous"] + 0.1  # the order information pays off
    stroke_err, deformed_err = res["angle_error"]
    assert deformed_err < 0.6 * stroke_err  # eq. 7 keeps the group's shape under noisy strokes


# -- command line ----------------------------------------------------------------------------------------------------


def test_sketch_and_show_commands(tmp_path, d18_fit, capsys, frame40):
    perf_path = tmp_path / "d18.perf.npz"
    d18_fit[0].performance.save(perf_path)
    L = frame40
    c = L[48:68].mean(0)
    strokes = {"version": 1, "frame": 40, "image_size": [480, 480], "strokes": [
        {"points": ((L[48:55] - c) * 1.3 + c).tolist()},
        {"points": [[20.0, 20.0], [40.0, 30.0]]},
    ]}
    sp = tmp_path / "strokes.json"
    sp.write_text(json.dumps(strokes))
    out = tmp_path / "edit.json"
    assert main(["sketch", str(perf_path), "--frame", "40", "--strokes", str(sp), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "stroke 0: upper_outer_lip" in text and "runner-up" in text
    assert "stroke 1: rejected (farther than 3 sigma from every group" in text
    doc = json.loads(out.read_text())
    assert doc["version"] == 1 and doc["frame"] == 40 and len(doc["performance_checksum"]) == 16
    assert doc["mapping"][0]["group"] == "upper_outer_lip" and doc["mapping"][1]["group"] is None
    assert np.array(doc["edited_landmarks"]).shape == (68, 2) and doc["sigma"] == 0.1
    assert doc["edited"] == list(range(48, 55))
    png = tmp_path / "mapping.png"
    assert main(["show", str(perf_path), "--edit", str(out), "-o", str(png)]) == 0
    img = cv2.imread(str(png))
    assert img.shape == (480, 480, 3)
    # The lip stroke is drawn in the upper_outer_lip colour (magenta) along its path (where the
    # deformed landmarks, red dots, do not cover it).
    p = np.round(resample(np.asarray(strokes["strokes"][0]["points"]), 60)).astype(int)
    colours = img[p[:, 1], p[:, 0]].astype(int)
    assert np.mean((colours[:, 0] > 200) & (colours[:, 1] < 90) & (colours[:, 2] > 200)) > 0.4


def test_sketch_command_refuses_a_mismatch(tmp_path, d18_fit, capsys):
    perf_path = tmp_path / "d18.perf.npz"
    d18_fit[0].performance.save(perf_path)
    sp = tmp_path / "s.json"
    sp.write_text(json.dumps({"version": 1, "frame": 3, "image_size": [640, 480], "strokes": []}))
    out = tmp_path / "e.json"
    assert main(["sketch", str(perf_path), "--strokes", str(sp), "-o", str(out)]) != 0
    assert "drawn on [640, 480] frames" in capsys.readouterr().err and not out.exists()
    assert main(["sketch", str(perf_path), "--frame", "5", "--strokes", str(sp), "-o", str(out)]) != 0
    assert "drawn on frame 3" in capsys.readouterr().err


def test_builtin_demo_sketch_maps_as_documented(frame40):
    from workbench.core.paths import demo_strokes
    from workbench.sketch.mapping import load_matcher

    sketch = load_sketch(demo_strokes())
    edit = map_sketch(frame40, sketch)
    got = [None if m.group is None else NAMES[m.group] for m in edit.matches]
    assert got == ["upper_outer_lip", "lower_outer_lip", "right_eyebrow", "left_lower_eyelid",
                   "left_upper_eyelid", None]
    geo = map_sketch(frame40, sketch, matcher=load_matcher("geometry", GROUPS))
    assert NAMES[geo.matches[4].group] == "left_eyebrow"  # docs/sketch.md: the order decides
    # Bigger mouth: the deformed outer lips span wider and taller than the originals.
    lips = np.r_[48:60]
    assert np.ptp(edit.edited_landmarks[lips], axis=0).min() > 1.15 * np.ptp(frame40[lips], axis=0).min()


def test_a_sketch_edit_file_reads_back_as_a_validated_sketch_edit(tmp_path, d18_fit, frame40):
    from workbench.core.io import file_checksum
    from workbench.sketch.sketch_edit import load_sketch_edit, map_strokes

    perf = d18_fit[0].performance
    perf_path = tmp_path / "d18.perf.npz"
    perf.save(perf_path)
    L = frame40
    c = L[48:68].mean(0)
    sketch = _sketch([(L[48:55] - c) * 1.3 + c, np.array([[20.0, 20.0], [40.0, 30.0]])])
    edit = map_strokes(perf, sketch, 40, performance_path=perf_path)
    path = tmp_path / "edit.json"
    edit.save(path)
    back = load_sketch_edit(path, performance_checksum=file_checksum(perf_path))
    assert back.frame == 40 and back.performance_checksum == file_checksum(perf_path)
    assert np.abs(back.edited_landmarks - edit.edited_landmarks).max() < 1e-4  # stored to 4 decimals
    assert np.array_equal(back.edited, edit.edited) and np.flatnonzero(back.edited).tolist() == list(range(48, 55))
    assert [m.group for m in back.matches] == [m.group for m in edit.matches] == [GROUPS.index("upper_outer_lip"), None]
    assert back.matches[1].reason == edit.matches[1].reason and back.sigma == edit.sigma == 0.1
    assert len(back.sketch.strokes) == 2 and np.allclose(back.sketch.strokes[0].points, sketch.strokes[0].points)

    doc = json.loads(path.read_text())
    bad = {"67 landmarks": (dict(doc, landmarks=doc["landmarks"][:67]), r"must be \(68, 2\)"),
           "an unknown group": (dict(doc, mapping=[dict(doc["mapping"][0], group="tail")] + doc["mapping"][1:]),
                                "group 'tail' is not one of the landmark scheme's"),
           "an index past the landmarks": (dict(doc, edited=[3, 70]), "'edited' must be landmark indices 0-67"),
           "NaN": (dict(doc, edited_landmarks=[[float("nan"), 0.0]] + doc["edited_landmarks"][1:]), "NaN"),
           "a lost stroke": (dict(doc, mapping=doc["mapping"][:1]), "1 mapping entries for 2 strokes")}
    for why, (broken, message) in bad.items():
        p = tmp_path / "bad.json"
        p.write_text(json.dumps(broken))
        with pytest.raises(InputFileError, match=message) as exc:
            load_sketch_edit(p)
        assert str(p) in str(exc.value), why
    with pytest.raises(InputFileError, match="another Performance|made for"):
        load_sketch_edit(path, performance_checksum="0" * 16)
