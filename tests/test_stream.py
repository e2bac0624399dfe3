"""Streaming edits (workbench/stream): an edit made on d18 applied frame by frame to d13, on real footage."""

from __future__ import annotations

import copy
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import D18, DATA

D13 = DATA / "videos" / "liveportrait_d13.mp4"


@pytest.fixture(scope="module")
def d18_edit(model, d18_fit, tmp_path_factory):
    """The demo strokes on d18 frame 40, mapped and transferred (what `workbench edit --strokes` does); saved."""
    from workbench.core.paths import demo_strokes
    from workbench.stream.editor import edit_from_strokes

    edit = edit_from_strokes(d18_fit[0].performance, demo_strokes(), model)
    path = tmp_path_factory.mktemp("stream") / "d18.identity_edit.npz"
    edit.save(path)
    return edit, path


def _no_edit(edit):
    e = copy.copy(edit)
    e.edited_identity_vertices = edit.identity_vertices.copy()
    return e


def _frames(path, n):
    from workbench.video.io import open_frames

    return [f for _, f in open_frames(path).frames(0, n)]


def test_d13_stream_with_d18_edit(model, d18_edit, tmp_path):
    """Every frame comes out, the edit shows in the face and nowhere else, a no-edit stream reproduces the input."""
    from workbench.stream.editor import StreamEditor, StreamSettings
    from workbench.stream.runner import run_stream
    from workbench.stream.sources import FileStream
    from workbench.video.encode import VideoEncoder
    from workbench.video.io import open_frames

    edit, _ = d18_edit
    n = 45
    outs = {}
    native_names = set()
    for name, e in (("edit", edit), ("none", _no_edit(edit))):
        src = FileStream(D13, max_frames=n)
        ed = StreamEditor(model, e, (src.width, src.height), StreamSettings(report_every=0))
        got, masks = [], []

        def keep(i, res, ed=ed, got=got, masks=masks):
            if i == 10:  # every stage has started by now: what `top -H` shows
                native_names.update(p.read_text().strip() for p in Path("/proc/self/task").glob("*/comm"))
            got.append(res.image)
            X, Xh = ed.meshes(res.fit)
            from workbench.render.background import face_hull_mask

            masks.append(face_hull_mask(ed._project(Xh), res.image.shape) | face_hull_mask(ed._project(X),
                                                                                            res.image.shape))

        path = tmp_path / f"{name}.mp4"
        with VideoEncoder(path, src.fps, (src.width, src.height)) as enc:
            s = run_stream(src, ed, enc, report=None, on_frame=keep)
        assert s.frames_in == n and s.dropped == 0
        assert s.frames_out == s.frames_in - s.dropped == n
        assert s.edited == n  # d13 has a face in every frame
        assert open_frames(path).frame_count == n
        assert {"landmarks", "fit", "render", "pipeline", "decode", "encode"} <= set(s.ms)
        outs[name] = (got, masks)
    assert {"wb-decode", "wb-fit", "wb-encode", "wb-raster_0", "wb-ffmpeg-log"} <= native_names, native_names
    inputs = _frames(D13, n)
    k = np.ones((9, 9), np.uint8)
    for t in (5, 25, n - 1):
        edited, none, inp = outs["edit"][0][t], outs["none"][0][t], inputs[t]
        face = outs["edit"][1][t]
        near = cv2.dilate(face.astype(np.uint8), k).astype(bool)
        diff = np.abs(edited.astype(int) - none.astype(int)).max(axis=2)
        # The demo edit (bigger mouth, raised brow and lid) changes a visible part of the face ...
        assert (diff[face] > 20).mean() > 0.05, (t, (diff[face] > 20).mean())
        # ... and nothing away from it (no background warp).
        assert np.array_equal(edited[~near], inp[~near])
        # Without an edit the face is re-rendered onto itself: face PSNR >= 40 dB (the render target).
        d = none[face].astype(float) - inp[face]
        assert 10 * np.log10(255**2 / np.mean(d**2)) > 40


def test_live_source_faster_than_pipeline_drops_and_counts(model, d18_edit):
    from workbench.stream.editor import StreamEditor, StreamSettings
    from workbench.stream.runner import run_stream
    from workbench.stream.sources import ArrayStream

    edit, _ = d18_edit
    frames = _frames(D18, 8)
    # A camera-like source that delivers frames as fast as memory allows: far faster than the pipeline.
    src = ArrayStream(frames, count=300, live=True)
    ed = StreamEditor(model, edit, (480, 480), StreamSettings(queue_size=2, report_every=0))
    depth = []
    s = run_stream(src, ed, None, report=None, on_frame=lambda i, r: depth.append(i))
    assert s.frames_in == 300
    assert s.dropped > 100
    assert s.frames_out == s.frames_in - s.dropped == len(depth)
    # The same frames read as a file (not live) wait for the pipeline: nothing dropped. Two blank frames
    # (no face) in the middle pass through unedited and are counted; tracking resumes after them.
    blank = np.full_like(frames[0], 128)
    seq = frames[:4] + [blank, blank] + frames[4:]
    got = {}
    src = ArrayStream(seq, live=False)
    s = run_stream(src, StreamEditor(model, edit, (480, 480), StreamSettings(queue_size=2, report_every=0)),
                   None, report=None, on_frame=lambda i, r: got.setdefault(i, r))
    assert s.dropped == 0 and s.frames_out == len(seq) == 10
    assert s.passed_through == 2 and s.edited == 8
    assert not got[4].face and got[4].reason and np.array_equal(got[4].image, blank)
    assert got[6].face


def test_live_latency_counts_capture_to_output_in_frames(model, d18_edit):
    """A camera at 10 fps into a sink that takes 50 ms a frame: latency is that half frame plus the pipeline."""
    import time

    from workbench.stream.editor import StreamEditor, StreamSettings
    from workbench.stream.report import final_report
    from workbench.stream.runner import run_stream
    from workbench.stream.sources import ArrayStream

    class SlowSink:
        def write(self, frame):
            time.sleep(0.05)

    edit, _ = d18_edit
    src = ArrayStream(_frames(D18, 8), count=30, fps=10, live=True)
    ed = StreamEditor(model, edit, (480, 480), StreamSettings(report_every=0))
    s = run_stream(src, ed, SlowSink(), report=None)
    assert s.dropped == 0 and s.frames_out == 30
    med, p95 = s.latency_frames
    pipeline = s.ms["pipeline"] / 100  # in frames of 100 ms
    assert 0.5 <= med <= 0.5 + pipeline + 0.3, (med, pipeline)
    assert med <= p95 < 1.5
    assert s.ms["latency"] >= 50
    assert "capture to output" in final_report(s)


def test_memory_flat_on_looped_source(model, d18_edit, tmp_path):
    """Resident memory after N frames and after 2N frames of a looped real source, encoded to H.264."""
    from workbench.stream.editor import StreamEditor, StreamSettings
    from workbench.stream.process_stats import rss_mb
    from workbench.stream.runner import run_stream
    from workbench.stream.sources import FileStream
    from workbench.video.encode import VideoEncoder

    edit, _ = d18_edit
    N = 120
    src = FileStream(D18, loops=None, max_frames=2 * N + 1)  # d18 has 216 frames: it loops once
    ed = StreamEditor(model, edit, (src.width, src.height), StreamSettings(background="warp", report_every=0))
    rss = {}

    def sample(i, res):
        if i in (N, 2 * N):
            rss[i] = rss_mb()

    with VideoEncoder(tmp_path / "loop.mp4", src.fps, (src.width, src.height)) as enc:
        s = run_stream(src, ed, enc, report=None, on_frame=sample)
    assert s.frames_out == 2 * N + 1
    assert rss[2 * N] - rss[N] < 16, rss  # MiB; a leak of one 480x480 frame per frame would be 80 MiB
    # The summary's peak is the process's high-water mark (VmHWM), which earlier tests in this process
    # set too: it can only be checked for being at least what was resident during the stream.
    assert s.peak_rss_mb >= max(rss.values()) - 1.0


def test_cli_stream_and_errors(model, d18_edit, tmp_path, capsys):
    from workbench.cli import main
    from workbench.core.errors import InputFileError
    from workbench.stream.editor import StreamEditor
    from workbench.stream.runner import stream_edit
    from workbench.stream.sources import CameraStream
    from workbench.video.io import open_frames

    edit, path = d18_edit
    out = tmp_path / "live.mp4"
    assert main(["stream", "--edit", str(path), "--input", str(D13), "-o", str(out), "--max-frames", "12"]) == 0
    text = capsys.readouterr().out
    assert "FPS" in text and "dropped" in text and "decode" in text and "encode" in text
    assert open_frames(out).frame_count == 12
    # The encoder as shipped, and as asked for: libx264 writes its settings into the stream (an SEI).
    from test_encode import _x264_options as sei

    # superfast with the live params over it (docs/stream.md, "The encoder").
    assert "crf=17.0" in sei(out) and "subme=1" in sei(out) and "mbtree=1" in sei(out)
    assert "rc_lookahead=10" in sei(out) and "deblock=1:2:2" in sei(out)
    # A preset asked for is libx264's own: ultrafast has no lookahead, and zerolatency none either.
    assert main(["stream", "--edit", str(path), "--input", str(D13), "-o", str(out), "--max-frames", "12",
                 "--preset", "ultrafast", "--crf", "30", "--tune", "zerolatency"]) == 0
    assert "crf=30.0" in sei(out) and "subme=0" in sei(out) and "sliced_threads=1" in sei(out)
    assert "mbtree=0" in sei(out) and "deblock=0" in sei(out)
    assert "capture to output" in capsys.readouterr().out
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:  # an option libx264 does not know: exit 2, its message, no traceback
        main(["stream", "--edit", str(path), "--input", str(D13), "-o", str(out), "--x264-params", "me=warp"])
    assert stop.value.code == 2 and "Error parsing option 'me = warp'" in capsys.readouterr().err
    # An input that cannot be opened, an edit from another model, no camera: errors naming the culprit.
    with pytest.raises(InputFileError, match="nothere.mp4"):
        stream_edit(path, tmp_path / "nothere.mp4", None)
    bad = copy.copy(edit)
    bad.identity_vertices = edit.identity_vertices[:-10]
    with pytest.raises(InputFileError, match="bad_edit.npz.*another face model"):
        StreamEditor(model, bad, (480, 480), edit_path="bad_edit.npz")
    if not any(__import__("pathlib").Path("/dev").glob("video*")):
        with pytest.raises(InputFileError, match="camera:0"):
            CameraStream(0)
        assert main(["stream", "--edit", str(path), "--input", "camera:0"]) == 2


def test_a_covered_face_passes_through_the_stream_unedited(model, d18_edit):
    """d18 with the lower half of the face covered on frames 20-22: those frames come out as they went in."""
    from workbench.stream.editor import StreamEditor, StreamSettings

    edit, _ = d18_edit
    frames = _frames(D18, 30)
    ed = StreamEditor(model, edit, (480, 480), StreamSettings(report_every=0))
    out = []
    for t, f in enumerate(frames):
        if t in (20, 21, 22):
            p = ed._last_points
            x0, x1 = int(p[:, 0].min()) - 10, int(p[:, 0].max()) + 10
            y0, y1 = int(p[30, 1]), int(p[:, 1].max()) + 15
            f = f.copy()
            f[y0:y1, x0:x1] = f[y0:y1, x0:x1].mean((0, 1)).astype(np.uint8)
            frames[t] = f
        a = ed.analyse(f)
        out.append((ed.compose(a), a))
    for t, (res, a) in enumerate(out):
        if t in (20, 21, 22):
            assert not res.face and "landmark confidence" in res.reason, (t, res.reason)
            assert np.array_equal(res.image, frames[t])
        elif t < 19 or t > 24:
            assert res.face and a.confidence >= 0.3, (t, a.confidence)


def test_old_pipeline_path_gives_the_new_modules_objects():
    """workbench.stream.pipeline (kept for compatibility) re-exports the objects of the modules it was split into."""
    import importlib

    import workbench.stream.pipeline as old

    homes = {"editor": ("STEPS", "FrameAnalysis", "FrameResult", "StreamEditor", "StreamSettings", "edit_from_strokes"),
             "runner": ("_END", "run_stream", "stream_edit"),
             "process_stats": ("_cpu_seconds", "_proc_status_mb", "_Reservoir", "peak_rss_mb", "rss_mb"),
             "report": ("StreamSummary", "_line", "final_report"),
             "sinks": ("_Preview", "_Tee")}
    for module, names in homes.items():
        new = importlib.import_module(f"workbench.stream.{module}")
        for name in names:
            assert getattr(old, name) is getattr(new, name), (module, name)
    assert sorted(old.__all__) == sorted(n for names in homes.values() for n in names)


class StubEditor:
    """A stream editor without model or fit: it finds no face in any frame; with ``fail_at``, its fit stage
    raises on that frame (counted from 1)."""

    def __init__(self, fail_at: int | None = None, queue_size: int = 4):
        from workbench.stream.editor import StreamSettings

        self.settings = StreamSettings(report_every=0, queue_size=queue_size)
        self.fail_at, self.n, self.closed = fail_at, 0, False

    def analyse(self, frame):
        self.n += 1
        if self.n == self.fail_at:
            raise RuntimeError(f"the fit failed on frame {self.n}")
        return frame

    def compose(self, frame):
        from workbench.stream.editor import FrameResult

        return FrameResult(frame, False, {"landmarks": 1.0}, "no face")

    def process(self, frame):
        return self.compose(self.analyse(frame))

    def close(self):
        self.closed = True


@pytest.mark.parametrize("overlap", [True, False])
def test_run_stream_builds_and_runs_a_stream_runner(monkeypatch, overlap):
    """run_stream (new and old path) is StreamRunner(...).run(): one runner per call, its summary returned."""
    from workbench.stream import runner
    from workbench.stream.pipeline import run_stream
    from workbench.stream.report import final_report
    from workbench.stream.sources import ArrayStream

    runs = []
    real_run = runner.StreamRunner.run

    def run(self):
        runs.append(self)
        return real_run(self)

    monkeypatch.setattr(runner.StreamRunner, "run", run)
    assert run_stream is runner.run_stream
    frames = [np.full((4, 6, 3), i, np.uint8) for i in range(7)]
    ed, lines, seen = StubEditor(), [], []
    s = run_stream(ArrayStream(frames, live=False), ed, None, report=lines.append, warmup=2, overlap=overlap,
                   on_frame=lambda i, r: seen.append((i, int(r.image[0, 0, 0]))))
    assert len(runs) == 1 and isinstance(runs[0], runner.StreamRunner) and runs[0].summary is s
    assert runs[0].editor is ed and runs[0].overlap is overlap and ed.closed
    assert (s.frames_in, s.frames_out, s.dropped, s.edited, s.passed_through) == (7, 7, 0, 0, 7)
    assert seen == [(i, i) for i in range(7)]
    assert s.ms["landmarks"] == s.ms["pipeline"] == 1.0
    assert lines == [final_report(s)]


@pytest.mark.parametrize("overlap", [True, False])
def test_an_editor_error_ends_the_stream_with_that_error(overlap):
    """A failing fit stage raises its error from run_stream, every time: it once hung in about 3 runs of 4
    (the fit thread and the shutdown both drained the input queue, and one of them lost the end marker)."""
    import threading

    from workbench.stream.runner import run_stream
    from workbench.stream.sources import ArrayStream

    frames = [np.full((4, 6, 3), i, np.uint8) for i in range(40)]
    for _ in range(12):
        outcome = []

        def go():
            try:
                run_stream(ArrayStream(frames, live=False), StubEditor(fail_at=3, queue_size=2), None, report=lambda line: None,
                           warmup=0, overlap=overlap)
            except RuntimeError as exc:
                outcome.append(str(exc))

        t = threading.Thread(target=go, daemon=True)
        t.start()
        t.join(timeout=20)
        assert not t.is_alive(), "run_stream hung after an editor error"
        assert outcome == ["the fit failed on frame 3"]


def test_flicker_is_zero_for_a_constant_change_and_grows_with_noise():
    from workbench.evaluate.stream_quality import flicker_rms

    rng = np.random.default_rng(0)
    inputs = [rng.integers(0, 200, (40, 50, 3)).astype(np.uint8) for _ in range(6)]
    masks = {i: np.ones((40, 50), bool) for i in range(6)}
    assert flicker_rms(inputs, inputs, masks) == 0.0
    shifted = [f + 10 for f in inputs]  # the same change in every frame: steady
    assert flicker_rms(shifted, inputs, masks) == 0.0
    noisy = [np.clip(f + rng.normal(0, 2, f.shape), 0, 255).astype(np.uint8) for f in inputs]
    # independent noise of sd 2 per frame: the difference of two has sd 2 sqrt(2), less the rounding
    assert 2.4 < flicker_rms(noisy, inputs, masks) < 3.0
    assert np.isnan(flicker_rms(noisy, inputs, {0: masks[0]}))


def test_stream_quality_of_the_shipped_stream_on_d18(tmp_path, model):
    """The measures of ``bench runtime --quality`` on 40 frames of d18 (lossless in), with their bounds."""
    from workbench.evaluate.bench_transfer import edited_video
    from workbench.evaluate.stream_quality import stream_quality
    from workbench.video.encode import VideoEncoder

    v = edited_video("liveportrait_d18.mp4", model)
    clip = tmp_path / "d18_40.mp4"
    with VideoEncoder(clip, 30.0, (480, 480), lossless=True) as enc:
        for f in _frames(D18, 40):
            enc.write(f)
    r = stream_quality(model, v, clip, v["perf"].focal, tmp_path, content=False)
    print(r)
    assert r["frames"] == 40
    assert r["round_trip_psnr_db"] > 38 and r["round_trip_ciede2000"] < 1.6
    assert r["flow_jump_px"] < 0.8 and r["flow_jump_p95_px"] < 2.5
    assert 0 < r["flicker_rms"] < 4.0
    assert r["nme"] < 0.025
    # Before the encoder: the pipeline alone, a lossless copy of the same frames.
    exact = r["lossless"]
    assert exact["round_trip_psnr_db"] > r["round_trip_psnr_db"] + 5 and exact["round_trip_psnr_db"] > 45
    assert exact["flicker_rms"] < r["flicker_rms"]
    assert abs(exact["flow_jump_px"] - r["flow_jump_px"]) < 0.1
    assert list(tmp_path.glob("*quality*")) == []  # the measured streams are removed


def test_bench_before_runs_the_revisions_own_code(tmp_path):
    """``--before``'s streams import the workbench of the revision's worktree, not of this checkout (whose
    ``workbench/`` in the working directory would come first without ``-P``)."""
    import subprocess

    from workbench.evaluate.bench_runtime import tree_python

    root = Path(__file__).resolve().parents[1]
    tree = tmp_path / "tree"
    subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", "-f", str(tree), "HEAD"], check=True,
                   capture_output=True)
    try:
        py, env = tree_python(tree)
        got = subprocess.run([*py, "-c", "import workbench, workbench_plugins; print(workbench.__file__); "
                              "print(workbench_plugins.__file__)"], cwd=root, env=env, capture_output=True,
                             text=True, check=True).stdout.split()
        assert all(Path(p).resolve().is_relative_to(tree.resolve()) for p in got), got
    finally:
        subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(tree)], capture_output=True)


def test_the_rate_on_the_issue_day_is_ours_over_the_starting_code_times_its_rate_that_day():
    """``--before 32ffc61`` (the code issue 20's "before" figures were measured with) adds the rates normalised
    to that day's machine: the median per-round ratio ours / before, times the issue's figure."""
    from workbench.evaluate.bench_runtime import LIVE_BEFORE, LIVE_BEFORE_REV, LIVE_TARGETS, _checkout, _normalised_cell

    _checkout(LIVE_BEFORE_REV)  # a commit of this checkout
    fps = {"live_before": LIVE_BEFORE[720], "live_target": LIVE_TARGETS[720]}
    rounds = {"before": [66.1, 60.0, 70.0], "ours": [97.1, 90.0, 100.0]}  # ratios 1.469, 1.500, 1.429
    assert _normalised_cell(rounds, fps, 0) == f"{1.469 * 49.2:.1f} (MISSED)"
    assert _normalised_cell({"before": [30.0], "ours": [61.0]}, fps, 1) == f"{61 / 30 * 29.9:.1f} (met)"


def test_bench_before_refuses_a_revision_that_is_not_one(capsys):
    """``bench runtime --before REV`` checks the revision out with git: a wrong one is a clear error (exit 2)."""
    from workbench.cli import main

    rc = main(["bench", "runtime", "--heights", "360", "--frames", "5", "--no-eos", "--before", "no-such-rev-0000"])
    err = capsys.readouterr().err
    assert rc == 2 and "--before no-such-rev-0000" in err and "Traceback" not in err


def test_a_paced_source_counts_the_periods_its_reader_was_late_for():
    import time

    from workbench.stream.sources import ArrayStream

    src = ArrayStream([np.zeros((8, 8, 3), np.uint8)], count=5, fps=100, live=True)  # a frame every 10 ms
    src.read()
    src.read()  # on time: it waits
    assert src.late == 0 and src.last_wait > 0
    time.sleep(0.045)  # the reader comes 3.5 periods after the frame was due
    src.read()
    assert 3 <= src.late <= 4 and src.last_wait == 0


def test_the_warm_up_changes_no_frame_and_leaves_the_stream_state_as_it_was(model, d18_edit):
    """StreamEditor.warm_up (run_stream calls it before the source starts, so that a live source's first
    frames are not late) runs a synthetic face through the fit, mean isomap, anchors and render; afterwards
    the editor's state is as new, and 12 frames of d13 with the background warp come out bit-identical to
    an editor that was not warmed up."""
    from workbench.stream.editor import StreamEditor, StreamSettings

    edit, _ = d18_edit
    frames = _frames(D13, 12)
    size = frames[0].shape[1::-1]
    settings = StreamSettings(background="warp", report_every=0)
    cold, warm = StreamEditor(model, edit, size, settings), StreamEditor(model, edit, size, settings)
    warm.warm_up()
    assert warm.fitter.previous is None and warm.renderer is None and warm._mean is None
    assert warm.anchors.tracker is None and warm.frames == warm.edited == 0
    try:
        for f in frames:
            a, b = cold.process(f), warm.process(f)
            assert a.face and b.face
            assert np.array_equal(a.image, b.image)
            assert np.abs(a.image.astype(int) - f).max() > 0  # the edit is there
    finally:
        cold.close()
        warm.close()
