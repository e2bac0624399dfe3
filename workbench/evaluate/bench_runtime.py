"""``workbench bench runtime``: the paper's Table 2 (sec. 9.1) on real footage, ours beside the paper's.

For each video (d13, d18) the bench fits it (one identity), maps the bench
sketch on its most frontal frame (:func:`workbench.evaluate.bench_transfer.demo_edit`:
bigger mouth, raised brow, wider jaw) and transfers it, as a user would
before streaming. Then, at 360p, 480p, 720p and 1080p (the first frames
scaled to each height and padded to 16:9, :func:`bench_render.scaled_frame`):

* **the per-frame pipeline as it streams** (:class:`workbench.stream.editor.StreamEditor`
  run by :func:`workbench.stream.runner.run_stream`, frames from memory, no
  output), ``--repeats`` times, without and with the background warp, in
  steady state (the mean isomap's refinements on a worker thread in a
  stream's first minutes left out): per-step medians of *model fitting*
  (landmark tracking + the per-frame fit with the identity known),
  *rendering* and *BG opt.* (the background warp) from a run with the
  pipeline in one thread, and the FPS achieved both ways (one pipeline
  thread; two, as ``workbench stream`` runs: landmarks and fit of the next
  frame while this one is rendered);
* *sketch matching* (:func:`bench_sketch.sketch_time`, 6 strokes mapped and
  deformed) and *deformation transfer* (one solve after factorisation,
  :func:`bench_transfer.solve_times`), which a stream does once per edit but
  the paper's FPS counts per frame; "FPS, paper's accounting" is
  1000 / (fitting + sketch + transfer + rendering [+ BG]), as in the paper;
* the practical floor: H.264 decode of the same scaled clip alone, and one
  ``cv2.remap`` of a full frame;
* the end-to-end stream: H.264 file in, H.264 file out, decode and encode in
  their own threads (and ffmpeg's process), on this machine's cores;
* peers in the same run: eos-py's ``fit_shape_and_pose`` per frame on the
  landmarks the stream tracked (speed and landmark error beside ours), and
  the 2D MLS baseline's warp (:func:`bench_render.speed`, which also gives the
  offline renderer's render and background times as a cross-check).

Every cell is the median over the runs of both videos, with the spread
(min-max); the JSON (``--json``) keeps each video's numbers too. Peak
resident memory is printed; ``--long-minutes M`` also streams an M-minute
1080p H.264 video made by looping d13 and reports the resident memory
minute by minute.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np

from workbench.evaluate.bench_fit import PAPER_FIT_MS
from workbench.evaluate.bench_render import PAPER_BG_MS, PAPER_FPS, PAPER_FPS_BG, PAPER_RENDER_MS
from workbench.evaluate.bench_transfer import PAPER_MS as PAPER_TRANSFER_MS
from workbench.evaluate.bench_transfer import edited_video

PAPER_SKETCH_MS = {360: 1.4, 480: 1.4, 720: 1.8, 1080: 2.1}
HEIGHTS = (360, 480, 720, 1080)
VIDEOS = ("liveportrait_d13.mp4", "liveportrait_d18.mp4")
#: ../shared/docs/targets.md: per-step ms and FPS targets at 720p and 1080p.
TARGETS = {
    720: {"model fitting": 8, "sketch matching": 1, "deformation transfer": 2, "rendering": 8, "BG opt.": 10,
          "fps": 40, "fps_bg": 25},
    1080: {"model fitting": 9, "sketch matching": 1, "deformation transfer": 2, "rendering": 14, "BG opt.": 14,
           "fps": 25, "fps_bg": 16},
}
#: ../shared/docs/targets.md, "End to end, live": FPS file in, H.264 out, without / with the background warp,
#: and what the landed code measured before the work (2-core AMD EPYC, 2026-12-18).
LIVE_TARGETS = {720: (90, 60), 1080: (45, 30)}
LIVE_BEFORE = {720: (49.2, 29.9), 1080: (28.7, 20.8)}
#: The landed code those figures were measured with. ``--before`` it gives the rates normalised to the
#: machine of that day (ours / before in turn x :data:`LIVE_BEFORE`): this shared machine's speed drifts
#: by 1.3x and more within minutes, which the absolute rates carry and the normalised ones cancel.
LIVE_BEFORE_REV = "32ffc61"
#: The threads of the end-to-end CPU budget (:class:`workbench.stream.runner.StreamRunner`'s split).
BUDGET = ("decode", "landmarks+fit", "render+bg", "encode", "encoder_process", "other")
STEPS = ("model fitting", "sketch matching", "deformation transfer", "rendering", "BG opt.")
PAPER = {"model fitting": PAPER_FIT_MS, "sketch matching": PAPER_SKETCH_MS,
         "deformation transfer": PAPER_TRANSFER_MS, "rendering": PAPER_RENDER_MS, "BG opt.": PAPER_BG_MS}


#: The output encoder's settings for the streams of this run (``--preset``, ``--crf``, ``--tune``; empty:
#: as shipped, :class:`workbench.stream.editor.StreamSettings`'s defaults).
ENCODER: dict = {}


def _settings(**kw):
    """The stream's settings for a run of this bench: ``kw`` and the encoder of :data:`ENCODER`."""
    from workbench.stream.editor import StreamSettings

    return StreamSettings(**{**ENCODER, **kw})


def scaled_focal(perf, h: int | None) -> float:
    """The focal length (px) of ``perf``'s camera for its frames scaled to ``h`` lines (None: as they are)."""
    native = int(perf.image_size[1])
    return perf.focal * (h or native) / native


def machine() -> dict:
    """What the numbers were measured on."""
    model_name = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model_name = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import numba

    return {"cpu": model_name, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "opencv": cv2.__version__, "numba": numba.__version__,
            "date": time.strftime("%Y-%m-%d %H:%M"), "load_average_start": list(os.getloadavg()),
            "paper": "Intel Core i7-6700K, 4.0 GHz, 4 cores (Zhao et al. 2019, Table 2)"}


def _spread(values) -> dict:
    v = np.asarray([x for x in values if np.isfinite(x)], float)
    if not v.size:
        return {"median": float("nan"), "min": float("nan"), "max": float("nan"), "n": 0}
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()), "n": int(v.size)}


def _pipeline_runs(v: dict, frames: list, h: int, model, repeats: int, peer) -> dict:
    """Stream the scaled frames through the per-frame pipeline, without and with the background warp."""
    from workbench.model.landmarks import normalised_error
    from workbench.stream.editor import StreamEditor, StreamSettings
    from workbench.stream.runner import run_stream
    from workbench.stream.sources import ArrayStream

    perf, edit = v["perf"], v["edit"]
    focal = scaled_focal(perf, h)  # the video's camera, scaled with the frames
    size = frames[0].shape[1::-1]
    out = {"fit_ms": [], "landmarks_ms": [], "solve_ms": [], "render_ms": [], "bg_ms": [], "fps": [], "fps_bg": [],
           "fps_serial": [], "fps_bg_serial": [], "pipeline_ms": [], "pipeline_bg_ms": [], "cpu_ms": [],
           "cpu_bg_ms": [], "load": []}
    tracked, fitted = [], []
    for rep in range(repeats):
        for bg in ("none", "warp"):
            for overlap in (False, True):
                # Steady state: the mean isomap from the first frame only. A stream folds 11 more frames into
                # it on a worker thread over its first minutes (about 130 ms of CPU each at 512x512, 0.5 ms
                # per frame over the first 7 minutes); the end-to-end runs below include them.
                ed = StreamEditor(model, edit, size, StreamSettings(background=bg, focal=focal, report_every=0,
                                                                    mean_frames=1))

                def keep(i, res):
                    if rep == 0 and bg == "none" and res.face and len(tracked) < 30 and i % 3 == 0:
                        tracked.append(res.landmarks.copy())
                        fitted.append(res.fit.fitted_landmarks.copy())

                s = run_stream(ArrayStream(frames), ed, None, report=None, on_frame=keep, overlap=overlap)
                sfx = "" if overlap else "_serial"
                if not overlap:
                    # Per-step times from the one-thread run: with two pipeline threads each step's wall
                    # time also holds the time it waits for the other (the frame rate is what overlaps).
                    if bg == "none":
                        out["landmarks_ms"].append(s.ms.get("landmarks", np.nan))
                        out["solve_ms"].append(s.ms.get("fit", np.nan))
                        out["fit_ms"].append(s.ms.get("landmarks", np.nan) + s.ms.get("fit", np.nan))
                        out["render_ms"].append(s.ms.get("render", np.nan))
                        out["pipeline_ms"].append(s.ms.get("pipeline", np.nan))
                    else:
                        out["bg_ms"].append(s.ms.get("background", np.nan))
                        out["pipeline_bg_ms"].append(s.ms.get("pipeline", np.nan))
                else:
                    cpu = 1000 * s.cpu.get("total", np.nan) / max(s.frames_out, 1)  # all threads, per frame
                    out["cpu_ms" if bg == "none" else "cpu_bg_ms"].append(cpu)
                    out["load"].append(os.getloadavg()[0])
                out[("fps" if bg == "none" else "fps_bg") + sfx].append(s.fps)
    L = np.array(tracked)
    out["ours_nme"] = float(np.nanmean(normalised_error(np.array(fitted), L, model.inner_landmarks)))
    if peer is not None:
        fits = [peer.fit(l, tuple(size)) for l in L]
        out["eos_ms"] = [1000 * f.seconds for f in fits]
        out["eos_nme"] = float(np.mean([normalised_error(f.fitted_landmarks, l, model.inner_landmarks)
                                        for f, l in zip(fits, L)]))
    return out


def _scaled_clip(v: dict, frames: list, h: int, out_dir: Path) -> Path:
    """The scaled frames as an H.264 file (what a 16:9 source of that size would deliver)."""
    from workbench.video.encode import VideoEncoder

    path = out_dir / f"{Path(v['name']).stem}_{h}p.mp4"
    if not path.exists():
        with VideoEncoder(path, 30.0, frames[0].shape[1::-1]) as enc:
            for f in frames:
                enc.write(f)
    return path


def decode_ms(path: Path) -> float:
    """Median ms per frame to decode an H.264 file with OpenCV (the floor under any streaming)."""
    cap = cv2.VideoCapture(str(path))
    times = []
    while True:
        t0 = time.perf_counter()
        ok, _ = cap.read()
        if not ok:
            break
        times.append(time.perf_counter() - t0)
    cap.release()
    return 1000 * float(np.median(times[2:] if len(times) > 4 else times))


def encode_ms(frames: list, out_dir: Path) -> float:
    """CPU ms per frame of the H.264 encoder alone at the stream's shipped settings (our conversion and
    pipe, and ffmpeg's process), frames from memory: the floor under any output."""
    import resource

    from workbench.video.encode import VideoEncoder

    h, w = frames[0].shape[:2]
    c0, r0 = time.process_time(), resource.getrusage(resource.RUSAGE_CHILDREN)
    with VideoEncoder(out_dir / f"encode_only_{h}p.mp4", 30.0, (w, h), **_settings().encoder_options()) as enc:
        for f in frames:
            enc.write(f)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    child = r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime
    return 1000 * (time.process_time() - c0 + child) / len(frames)


def remap_ms(frame: np.ndarray, repeats: int = 20) -> float:
    """Median ms of one bilinear ``cv2.remap`` of a whole frame (a dense warp's floor)."""
    h, w = frame.shape[:2]
    mx, my = np.meshgrid(np.arange(w, dtype=np.float32) + 0.3, np.arange(h, dtype=np.float32) + 0.2)
    cv2.remap(frame, mx, my, cv2.INTER_LINEAR)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cv2.remap(frame, mx, my, cv2.INTER_LINEAR)
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times))


def _file_stream(v: dict, clip: Path, h: int, model, out: Path, background: str, *, realtime: bool = False,
                 frames: int | None = None, report_every: float = 0.0):
    """Stream ``clip`` (scaled to ``h`` lines) with the bench edit into the H.264 file ``out`` (the encoder of
    :data:`ENCODER`); ``realtime``: played as a camera, looped to ``frames``.

    Returns ``(summary, fps)``: the :class:`~workbench.stream.report.StreamSummary` and the source's frame rate.
    """
    from workbench.stream.editor import StreamEditor
    from workbench.stream.runner import run_stream
    from workbench.stream.sources import FileStream
    from workbench.video.encode import VideoEncoder

    focal = scaled_focal(v["perf"], h)
    src = FileStream(clip, realtime=True, loops=None, max_frames=frames) if realtime else FileStream(clip)
    ed = StreamEditor(model, v["edit"], (src.width, src.height),
                      _settings(background=background, focal=focal, report_every=report_every))
    with VideoEncoder(out, src.fps, (src.width, src.height), **ed.settings.encoder_options()) as enc:
        return run_stream(src, ed, enc, report=(lambda line: None) if report_every else None), src.fps


def end_to_end(v: dict, clip: Path, h: int, model, out_dir: Path, background: str) -> dict:
    """H.264 in, H.264 out: the whole stream with decode and encode in their own threads."""
    s, _ = _file_stream(v, clip, h, model, out_dir / f"{clip.stem}_stream_{background}.mp4", background)
    wall = max(s.seconds, 1e-9)
    return {"fps": s.fps, "decode_ms": s.ms.get("decode"), "encode_ms": s.ms.get("encode"),
            "cpu_ms": {k: 1000 * v / max(s.frames_out, 1) for k, v in s.cpu.items()},
            "cpu_s": s.cpu, "cores_busy": (s.cpu.get("total", 0) + s.cpu.get("encoder_process", 0)) / wall,
            "frames": s.frames_out, "dropped": s.dropped, "rss_start_mb": s.rss_mb[0][1], "rss_end_mb": s.rss_mb[-1][1]}


#: ../shared/docs/targets.md, live: at 1080p30 with the background, no frame dropped and p95 latency <= 3 frames.
LIVE_LATENCY_TARGET = {"dropped": 0, "p95_frames": 3.0}


#: Runs one stream of a revision's code, in a subprocess with that revision first on ``PYTHONPATH``: the
#: same few public names in every revision since the stream had settings (``stream_edit``, ``StreamSettings``).
_AB_DRIVER = """
import json, sys
from workbench.stream.editor import StreamSettings
from workbench.stream.runner import stream_edit
edit, clip, out, focal, bg, enc = sys.argv[1:7]
s = stream_edit(edit, clip, out, settings=StreamSettings(background=bg, focal=float(focal), report_every=0,
                                                         **json.loads(enc)), report=None)
print(json.dumps({"fps": s.fps, "cpu_ms": 1000 * (s.cpu["total"] + s.cpu.get("encoder_process", 0)) / s.frames_out,
                  "code": __import__("workbench").__file__}))
"""


def tree_python(tree: Path) -> tuple[list, dict]:
    """The command prefix and environment of a Python that imports ``workbench`` (and its plugins) from
    the source tree ``tree``: ``-P`` keeps the working directory off ``sys.path``, where a checkout's own
    ``workbench/`` would otherwise come before ``PYTHONPATH`` (and an editable install after it)."""
    import sys

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), str(tree / "plugins")]))
    return [sys.executable, "-P"], env


def _checkout(rev: str) -> Path:
    """The root of this git checkout of the workbench, where ``rev`` is a commit.

    Raises
    ------
    WorkbenchError
        There is no git, this package is not a git checkout, or ``rev`` is not a commit of it.
    """
    import shutil

    from workbench.core.errors import WorkbenchError

    root = Path(__file__).resolve().parents[2]
    if shutil.which("git") is None or not (root / ".git").exists():
        raise WorkbenchError(f"--before needs git and a git checkout of the workbench ({root} is not one)")
    if subprocess.run(["git", "-C", str(root), "rev-parse", "--verify", "--quiet", rev + "^{commit}"],
                      capture_output=True).returncode:
        raise WorkbenchError(f"--before {rev}: not a revision of {root}")
    return root


#: Rounds of ``--before``: each runs the revision's stream and ours once per height and background setting.
AB_ROUNDS = 3


def before_run(rev: str, args, model, out_dir: Path, rounds: int = AB_ROUNDS, log=print) -> dict:
    """The end-to-end stream of git revision ``rev`` of this checkout against ours, in interleaved rounds.

    The revision is checked out into a temporary git worktree. For each height and each background
    setting, its stream and ours (each a subprocess, with its tree first on ``PYTHONPATH``: the same
    start-up for both) run ``rounds`` times in turn, in the order before, ours, ours, before, ...,
    on the scaled clip of the first video with the bench edit, file in and H.264 out. This machine's
    speed drifts by up to 2x within minutes; a ratio within a round, and its median over the rounds,
    holds where the two benches' absolute rates, minutes apart, did not.

    Returns
    -------
    dict
        ``"rev"``, and ``"720p"`` etc. -> ``{"none" | "warp": {"before": [fps...], "ours": [fps...],
        "before_cpu_ms": [...], "ours_cpu_ms": [...]}}`` (CPU of all threads and the encoder, per frame).

    Raises
    ------
    WorkbenchError
        This package is not a git checkout, or ``rev`` is not a revision of it.
    """
    import tempfile

    from workbench.core.errors import WorkbenchError

    root = _checkout(rev)
    name = args.videos[0]
    v = edited_video(name, model)
    edit_path = out_dir / "ab_edit.npz"
    v["edit"].save(edit_path)
    commit = subprocess.run(["git", "-C", str(root), "rev-parse", rev + "^{commit}"], capture_output=True,
                            text=True).stdout.strip()
    out = {"rev": rev, "commit": commit, "video": name, "rounds": rounds}
    with tempfile.TemporaryDirectory(prefix="wb-before-") as tmp:
        tree = Path(tmp) / "tree"
        made = subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", "-f", str(tree), rev],
                              capture_output=True, text=True)
        if made.returncode:
            raise WorkbenchError(f"--before {rev}: {made.stderr.strip() or 'git worktree add failed'}")
        try:
            trees = {"before": tree, "ours": root}
            for h in args.heights:
                clip = out_dir / f"{Path(name).stem}_{h}p.mp4"
                focal = scaled_focal(v["perf"], h)
                cell = out[f"{h}p"] = {}
                for bg in ("none", "warp"):
                    r = cell[bg] = {"before": [], "ours": [], "before_cpu_ms": [], "ours_cpu_ms": []}
                    for k in range(rounds):
                        for who in (("before", "ours") if k % 2 == 0 else ("ours", "before")):
                            py, env = tree_python(trees[who])
                            enc = json.dumps(ENCODER if who == "ours" else {})
                            run = subprocess.run([*py, "-c", _AB_DRIVER, str(edit_path), str(clip),
                                                  str(Path(tmp) / f"{who}.mp4"), str(focal), bg, enc],
                                                 env=env, capture_output=True, text=True)
                            if run.returncode:
                                raise WorkbenchError(f"--before {rev}: the {who} stream failed: "
                                                     + (run.stderr.strip().splitlines() or ["?"])[-1])
                            got = json.loads(run.stdout.strip().splitlines()[-1])
                            if not Path(got["code"]).resolve().is_relative_to(trees[who].resolve()):
                                raise WorkbenchError(f"--before {rev}: the {who} stream ran {got['code']}, "
                                                     f"not the code in {trees[who]}")
                            r[who].append(got["fps"])
                            r[who + "_cpu_ms"].append(got["cpu_ms"])
                    ratio = np.array(r["ours"]) / np.array(r["before"])
                    log(f"  {h}p {bg}: before {np.median(r['before']):.1f}, ours {np.median(r['ours']):.1f} FPS "
                        f"(ours/before per round {', '.join(f'{x:.2f}' for x in ratio)})")
        finally:
            subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(tree)], capture_output=True)
    return out


def live_run(v: dict, clip: Path, h: int, model, out_dir: Path, background: str, frames: int) -> dict:
    """The clip (30 fps) played as a camera (``--realtime``): capture-to-output latency and drops.

    The clip is looped to ``frames`` frames; the output is H.264 as shipped. Latency runs from the source
    delivering a frame to the encoder having taken it (:attr:`StreamSummary.latency_frames`). Frames count
    as lost when the input queue drops them and when the reader itself was too late for a frame's period
    (``source_late``: a camera would have dropped those).
    """
    # Reports once a second (not printed): each one samples the resident memory.
    s, fps = _file_stream(v, clip, h, model, out_dir / f"{clip.stem}_live_{background}.mp4", background,
                          realtime=True, frames=frames, report_every=1.0)
    rss = [r for _, r in s.rss_mb]
    return {"fps_in": fps, "frames_in": s.frames_in, "frames_out": s.frames_out, "dropped": s.dropped,
            "source_late": s.source_late,
            "latency_median_frames": s.latency_frames[0], "latency_p95_frames": s.latency_frames[1],
            "latency_median_ms": s.ms.get("latency"), "fps": s.fps,
            "rss_start_mb": rss[0], "rss_max_mb": max(rss), "rss_end_mb": rss[-1]}


def live(model, heights=(720, 1080), videos=VIDEOS[:1], n_frames: int = 90, frames: int = 600,
         out_dir: Path = Path("out/bench_runtime"), log=print) -> dict:
    """:func:`live_run` for each video and height, without and with the background warp."""
    from workbench.evaluate.bench_render import scaled_frame
    from workbench.video.io import open_frames

    doc = {}
    for name in videos:
        v = edited_video(name, model)
        raw = [f for _, f in open_frames(v["video"]).frames(0, n_frames)]
        for h in heights:
            clip = _scaled_clip(v, [scaled_frame(f, h) for f in raw], h, out_dir)
            for bg in ("none", "warp"):
                r = live_run(v, clip, h, model, out_dir, bg, frames)
                doc[f"{name} {h}p {bg}"] = r
                log(f"  live {name} {h}p bg {bg}: {r['frames_in']} frames in at {r['fps_in']:g} fps, "
                    f"{r['dropped']} dropped, {r['source_late']} periods late at the source, "
                    f"latency {r['latency_median_frames']:.2f} frames median, "
                    f"{r['latency_p95_frames']:.2f} p95")
    return doc


def format_live(doc: dict) -> str:
    """The live table: per clip, height and background, drops and latency against the 1080p30 targets."""
    lines = [f"{'live (--realtime), 30 fps in, H.264 out':44s}{'in':>6s}{'dropped':>9s}{'late':>6s}{'latency median':>16s}"
             f"{'p95 (frames)':>14s}{'RSS start/max/end MiB':>24s}"]
    for key, r in doc.items():
        ok = ""
        if "1080p warp" in key:
            met = r["dropped"] + r.get("source_late", 0) <= LIVE_LATENCY_TARGET["dropped"] and \
                r["latency_p95_frames"] <= LIVE_LATENCY_TARGET["p95_frames"]
            ok = "  target 0 dropped, p95 <= 3: " + ("met" if met else "MISSED")
        lines.append(f"  {key:42s}{r['frames_in']:6d}{r['dropped']:9d}{r.get('source_late', 0):6d}"
                     f"{r['latency_median_frames']:16.2f}"
                     f"{r['latency_p95_frames']:14.2f}{r['rss_start_mb']:10.0f}/{r['rss_max_mb']:.0f}/{r['rss_end_mb']:.0f}"
                     f"{ok}")
    return "\n".join(lines)


def quality(model, out_dir: Path, frames: int = 120, log=print) -> dict:
    """:func:`workbench.evaluate.stream_quality.stream_quality` on d18 (480x480, every frame) and on d13
    scaled to 1080p (``frames`` frames): lossless clips in, the stream as shipped."""
    from workbench.evaluate.bench_render import scaled_frame
    from workbench.evaluate.stream_quality import stream_quality
    from workbench.video.encode import VideoEncoder
    from workbench.video.io import open_frames

    doc = {}
    for name, h, n in (("liveportrait_d18.mp4", None, None), ("liveportrait_d13.mp4", 1080, frames)):
        v = edited_video(name, model)
        perf = v["perf"]
        clip = out_dir / f"{Path(name).stem}_{h or 'native'}_lossless.mp4"
        if not clip.exists():
            src = [f if h is None else scaled_frame(f, h) for _, f in open_frames(v["video"]).frames(0, n)]
            with VideoEncoder(clip, 30.0, src[0].shape[1::-1], lossless=True) as enc:
                for f in src:
                    enc.write(f)
        focal = scaled_focal(perf, h)
        doc[f"{name} {h or 'native'}"] = r = stream_quality(model, v, clip, focal, out_dir)
        log(f"  quality {name} {h or 'native'}: "
            + ", ".join(f"{k} {x:.4g}" for k, x in r.items() if not isinstance(x, dict)))
    return doc


def format_quality(doc: dict) -> str:
    """The stream-quality table (:mod:`workbench.evaluate.stream_quality`): each clip as shipped, and its
    stream's frames before the encoder (lossless) beneath."""
    keys = ("round_trip_psnr_db", "round_trip_ciede2000", "flow_jump_px", "flow_jump_p95_px", "flicker_rms",
            "content_distance", "nme")
    lines = [f"{'stream quality, as shipped':36s}" + "".join(f"{k:>21s}" for k in keys)]
    for name, r in doc.items():
        lines.append(f"  {name:34s}" + "".join(f"{r[k]:21.4f}" for k in keys))
        if "lossless" in r:
            lines.append(f"    {'before the encoder (lossless)':32s}"
                         + "".join(f"{r['lossless'][k]:21.4f}" if k in r["lossless"] else f"{'':21s}" for k in keys))
    return "\n".join(lines)


def measure(model, *, heights=HEIGHTS, videos=VIDEOS, n_frames: int = 90, repeats: int = 3, peer=None,
            out_dir: Path = Path("out/bench_runtime"), log=print) -> dict:
    """All measurements of the runtime table (see the module docstring); the JSON document."""
    from workbench.evaluate.bench_render import scale_points, scaled_frame
    from workbench.evaluate.bench_render import speed as render_speed
    from workbench.evaluate.bench_sketch import sketch_time
    from workbench.evaluate.bench_transfer import solve_times
    from workbench.stream.process_stats import peak_rss_mb
    from workbench.video.io import open_frames

    out_dir.mkdir(parents=True, exist_ok=True)
    doc = {"machine": machine(), "settings": {"frames": n_frames, "repeats": repeats, "videos": list(videos),
                                              "heights": list(heights)}, "videos": {}}
    for name in videos:
        t_v = time.perf_counter()
        v = edited_video(name, model)
        perf, edit = v["perf"], v["edit"]
        raw = [f for _, f in open_frames(v["video"]).frames(0, n_frames)]
        size = tuple(int(x) for x in perf.image_size)
        solve = 1000 * solve_times(edit, 50)[0]
        offline = {r["height"]: r for r in render_speed(perf, edit, v["video"], model, heights=heights,
                                                        n_frames=min(30, n_frames))}
        per_h = {}
        for h in heights:
            frames = [scaled_frame(f, h) for f in raw]
            r = _pipeline_runs(v, frames, h, model, repeats, peer)
            lm = scale_points(perf.landmarks[v["t0"]], h, size)
            r["sketch_ms"] = [sketch_time(lm, repeats=100, seed=k) for k in range(repeats)]
            r["transfer_ms"] = [float(np.median(solve))]
            r["baseline_2d_ms"] = offline[h]["baseline_2d_ms"]
            r["offline_render_ms"] = offline[h]["render_ms"]
            r["offline_bg_ms"] = offline[h]["background_ms"]
            clip = _scaled_clip(v, frames, h, out_dir)
            r["decode_ms"] = [decode_ms(clip) for _ in range(repeats)]
            r["remap_ms"] = [remap_ms(frames[0]) for _ in range(repeats)]
            r["encode_ms"] = [encode_ms(frames, out_dir)]
            r["stream"] = end_to_end(v, clip, h, model, out_dir, "none")
            r["stream_bg"] = end_to_end(v, clip, h, model, out_dir, "warp")
            r["width"] = int(frames[0].shape[1])
            per_h[h] = r
            log(f"  {name} {r['width']}x{h}: fit {np.median(r['fit_ms']):.2f} render {np.median(r['render_ms']):.2f} "
                f"bg {np.median(r['bg_ms']):.2f} ms, FPS {np.median(r['fps']):.1f} / {np.median(r['fps_bg']):.1f} "
                f"w/ BG, end to end {r['stream']['fps']:.1f} / {r['stream_bg']['fps']:.1f}")
        doc["videos"][name] = {"t0": v["t0"], "focal": float(perf.focal), "size": list(size),
                               "heights": {str(h): r for h, r in per_h.items()},
                               "seconds": time.perf_counter() - t_v}
    doc["peak_rss_mb"] = peak_rss_mb()
    doc["machine"]["load_average_end"] = list(os.getloadavg())
    _summarise(doc, heights)
    return doc


def _summarise(doc: dict, heights) -> None:
    """Rows, FPS, floors and peers over both videos (median and spread of every run)."""
    vids = list(doc["videos"].values())

    def pool(h, key):
        vals = []
        for v in vids:
            x = v["heights"][str(h)].get(key, [])
            vals += list(x) if isinstance(x, (list, tuple)) else [x]
        return _spread(vals)

    keys = {"model fitting": "fit_ms", "sketch matching": "sketch_ms", "deformation transfer": "transfer_ms",
            "rendering": "render_ms", "BG opt.": "bg_ms"}
    rows, fps, floors, peers = [], {}, {}, {}
    for h in heights:
        res = f"{h}p"
        cells = {}
        for step in STEPS:
            s = pool(h, keys[step])
            cells[step] = s["median"]
            rows.append({"step": step, "resolution": res, "ours_ms": s["median"], "min_ms": s["min"],
                         "max_ms": s["max"], "runs": s["n"], "paper_ms": PAPER[step][h],
                         "ratio": s["median"] / PAPER[step][h],
                         "target_ms": TARGETS.get(h, {}).get(step),
                         "per_video": {v_name: float(np.nanmedian(v["heights"][str(h)][keys[step]]))
                                       for v_name, v in doc["videos"].items()}})
        f, fb = pool(h, "fps"), pool(h, "fps_bg")
        per_frame = cells["model fitting"] + cells["sketch matching"] + cells["deformation transfer"] + cells["rendering"]
        e2e = _spread([v["heights"][str(h)]["stream"]["fps"] for v in vids])
        e2e_bg = _spread([v["heights"][str(h)]["stream_bg"]["fps"] for v in vids])
        fps[res] = {"ours": f["median"], "ours_min": f["min"], "ours_max": f["max"],
                    "ours_bg": fb["median"], "ours_bg_min": fb["min"], "ours_bg_max": fb["max"],
                    "ours_one_thread": pool(h, "fps_serial")["median"], "ours_bg_one_thread": pool(h, "fps_bg_serial")["median"],
                    "paper": PAPER_FPS[h], "paper_bg": PAPER_FPS_BG[h],
                    "ours_paper_accounting": 1000 / per_frame,
                    "ours_bg_paper_accounting": 1000 / (per_frame + cells["BG opt."]),
                    "stream_end_to_end": e2e["median"], "stream_end_to_end_bg": e2e_bg["median"],
                    "cpu_ms_per_frame": pool(h, "cpu_ms")["median"], "cpu_ms_per_frame_bg": pool(h, "cpu_bg_ms")["median"],
                    "load_average": pool(h, "load")["median"],
                    "target": TARGETS.get(h, {}).get("fps"), "target_bg": TARGETS.get(h, {}).get("fps_bg")}
        for key in ("stream", "stream_bg"):
            fps[res][key + "_cpu_ms"] = {k: float(np.median([v["heights"][str(h)][key]["cpu_ms"].get(k, 0.0)
                                                             for v in vids])) for k in BUDGET + ("total",)}
        fps[res]["live_target"], fps[res]["live_before"] = LIVE_TARGETS.get(h), LIVE_BEFORE.get(h)
        floors[res] = {"decode_ms": pool(h, "decode_ms")["median"], "remap_full_frame_ms": pool(h, "remap_ms")["median"],
                       "encode_ms": pool(h, "encode_ms")["median"]}
        peers[res] = {"eos_fit_ms": pool(h, "eos_ms")["median"],
                      "eos_nme": _spread([v["heights"][str(h)].get("eos_nme", np.nan) for v in vids])["median"],
                      "ours_nme": _spread([v["heights"][str(h)]["ours_nme"] for v in vids])["median"],
                      "mls_2d_warp_ms": pool(h, "baseline_2d_ms")["median"],
                      "offline_render_ms": pool(h, "offline_render_ms")["median"],
                      "offline_bg_ms": pool(h, "offline_bg_ms")["median"]}
    doc["rows"], doc["fps"], doc["floors"], doc["peers"] = rows, fps, floors, peers


def _ab_cell(r: dict) -> str:
    """``before | ours (x ratio)``: median FPS of the interleaved rounds, and the median per-round ratio."""
    ratio = np.median(np.array(r["ours"]) / np.array(r["before"]))
    return f"{np.median(r['before']):.1f} | {np.median(r['ours']):.1f} (x{ratio:.2f})"


def _normalised_cell(r: dict, fps: dict, i: int) -> str:
    """Ours in turn against :data:`LIVE_BEFORE_REV`, times that code's rate on the issue's day: ``x (met)``."""
    x = float(np.median(np.array(r["ours"]) / np.array(r["before"]))) * fps["live_before"][i]
    return f"{x:.1f} ({'met' if x >= fps['live_target'][i] else 'MISSED'})"


def format_table(doc: dict) -> str:
    """The printed table: each cell ours (paper, ratio ours/paper), then floors, peers, memory."""
    heights = [int(h) for h in doc["settings"]["heights"]]
    res = [f"{h}p" for h in heights]
    W = 27
    lines = [f"{'end to end, file in, H.264 out (FPS)':38s}" + "".join(f"{r:>{W}s}" for r in res)]
    for key, i, label in (("stream_end_to_end", 0, "  ours"), ("stream_end_to_end_bg", 1, "  ours w/ BG")):
        cells = []
        for r in res:
            f = doc["fps"][r]
            t, b = f.get("live_target"), f.get("live_before")
            extra = f" (>= {t[i]}, issue: {b[i]})" if t else ""
            cells.append(f"{f[key]:.1f}{extra}")
        lines.append(f"{label:38s}" + "".join(f"{c:>{W}s}" for c in cells))
        if "before" in doc:  # the landed code and ours in turn, in this bench run
            b = doc["before"]
            lines.append(f"{'    before (' + b['rev'][:10] + ') | ours, in turn':38s}" + "".join(
                f"{_ab_cell(b[r]['warp' if i else 'none']):>{W}s}" if r in b else f"{'-':>{W}s}" for r in res))
            if b.get("commit", "").startswith(LIVE_BEFORE_REV):
                lines.append(f"{'    on the issue day (ratio x issue)':38s}" + "".join(
                    f"{_normalised_cell(b[r]['warp' if i else 'none'], doc['fps'][r], i):>{W}s}" if r in b
                    else f"{'-':>{W}s}" for r in res))
    for key, label in (("stream_cpu_ms", "  CPU ms/frame by thread"), ("stream_bg_cpu_ms", "  CPU ms/frame by thread w/ BG")):
        lines.append(label)
        for part in BUDGET + ("total",):
            lines.append(f"{'    ' + part:38s}" + "".join(f"{doc['fps'][r][key][part]:>{W}.1f}" for r in res))
    lines.append(f"{'ms per frame, ours (paper, ours/paper)':38s}" + "".join(f"{r:>{W}s}" for r in res))
    by = {(r["step"], r["resolution"]): r for r in doc["rows"]}
    for step in STEPS:
        cells = []
        for r in res:
            x = by[(step, r)]
            spread = f"{x['min_ms']:.1f}-{x['max_ms']:.1f}"
            cells.append(f"{x['ours_ms']:6.2f} [{spread}] ({x['paper_ms']:.1f}, {x['ratio']:.2f})")
        lines.append(f"{step:38s}" + "".join(f"{c:>{W}s}" for c in cells))
    for key, label, pk in (("ours", "FPS (measured, 2 pipeline threads)", "paper"),
                           ("ours_bg", "FPS w/ BG opt. (measured, 2 threads)", "paper_bg")):
        cells = []
        for r in res:
            f = doc["fps"][r]
            spread = f"{f[key + '_min']:.0f}-{f[key + '_max']:.0f}"
            cells.append(f"{f[key]:6.1f} [{spread}] ({f[pk]:.1f}, {f[key] / f[pk]:.1f}x)")
        lines.append(f"{label:38s}" + "".join(f"{c:>{W}s}" for c in cells))
    for key, label in (("ours_one_thread", "FPS, one pipeline thread"),
                       ("ours_bg_one_thread", "FPS w/ BG, one pipeline thread"),
                       ("ours_paper_accounting", "FPS, paper's accounting"),
                       ("ours_bg_paper_accounting", "FPS w/ BG, paper's accounting"),
                       ("stream_end_to_end", "stream FPS, H.264 in+out (e2e)"),
                       ("stream_end_to_end_bg", "stream FPS w/ BG, H.264 in+out"),
                       ("cpu_ms_per_frame", "CPU ms per frame, all threads"),
                       ("cpu_ms_per_frame_bg", "CPU ms per frame w/ BG, all threads"),
                       ("load_average", "load average during the runs")):
        lines.append(f"{label:38s}" + "".join(f"{doc['fps'][r][key]:>{W}.1f}" for r in res))
    lines.append("floors and peers (ms per frame)")
    for key, label, src in (("decode_ms", "  H.264 decode only", "floors"),
                            ("remap_full_frame_ms", "  cv2.remap, full frame", "floors"),
                            ("encode_ms", "  H.264 encode only (CPU, as shipped)", "floors"),
                            ("eos_fit_ms", "  eos fit_shape_and_pose", "peers"),
                            ("mls_2d_warp_ms", "  2D MLS baseline warp", "peers"),
                            ("offline_render_ms", "  offline renderer: render", "peers"),
                            ("offline_bg_ms", "  offline renderer: BG", "peers")):
        vals = [doc[src][r][key] for r in res]
        lines.append(f"{label:38s}" + "".join(f"{x:>{W}.2f}" if np.isfinite(x) else f"{'missing':>{W}s}"
                                              for x in vals))
    vals = [(doc["peers"][r]["ours_nme"], doc["peers"][r]["eos_nme"]) for r in res]
    lines.append(f"{'  landmark NME ours / eos':38s}" + "".join(
        f"{f'{a:.4f} / {b:.4f}' if np.isfinite(b) else f'{a:.4f} / missing':>{W}s}" for a, b in vals))
    t = []
    for h in (720, 1080):
        if f"{h}p" in doc["fps"]:
            f = doc["fps"][f"{h}p"]
            ok = "met" if f["ours"] >= f["target"] else "MISSED"
            okb = "met" if f["ours_bg"] >= f["target_bg"] else "MISSED"
            t.append(f"{h}p FPS {f['ours']:.1f} (target >= {f['target']}, {ok}), w/ BG {f['ours_bg']:.1f} "
                     f"(target >= {f['target_bg']}, {okb})")
    lines.append("targets: " + "; ".join(t))
    live = []
    for h, (t0, t1) in LIVE_TARGETS.items():
        if f"{h}p" in doc["fps"]:
            f = doc["fps"][f"{h}p"]
            for val, t, what, key in ((f["stream_end_to_end"], t0, "", "stream_cpu_ms"),
                                      (f["stream_end_to_end_bg"], t1, " w/ BG", "stream_bg_cpu_ms")):
                if val >= t:
                    live.append(f"{h}p{what} {val:.1f} met")
                else:
                    top = max(BUDGET, key=lambda k: f[key][k])
                    live.append(f"{h}p{what} {val:.1f} MISSED by {t - val:.1f} FPS ({100 * (t / val - 1):.0f} % more "
                                f"needed; largest CPU share: {top}, {f[key][top]:.1f} ms)")
    lines.append("end-to-end targets: " + "; ".join(live))
    m = doc["machine"]
    lines.append(f"machine: {m['cpu']}, {m['cores']} cores; load average {m['load_average_start'][0]:.1f} at "
                 f"start, {m['load_average_end'][0]:.1f} at the end (a shared machine: other jobs inflate times)")
    growth = [v["heights"][str(h)][k]["rss_end_mb"] - v["heights"][str(h)][k]["rss_start_mb"]
              for v in doc["videos"].values() for h in heights for k in ("stream", "stream_bg")]
    lines.append(f"memory: peak RSS of the bench process {doc['peak_rss_mb']:.0f} MiB (it holds the scaled test frames); "
                 f"RSS change over each end-to-end stream {min(growth):+.0f} to {max(growth):+.0f} MiB "
                 f"(--long-minutes 10: a 10-minute 1080p stream)")
    if "memory" in doc:
        lines.append(format_memory(doc["memory"]))
    return "\n".join(lines)


def format_memory(mem: dict) -> str:
    """One line on the long stream's resident memory."""
    per_min = ", ".join(f"{x:.0f}" for x in mem["rss_per_minute_mb"])
    return (f"long stream: {mem['minutes']:g} min of 1080p ({mem['frames']} frames, {mem['fps']:.1f} FPS end to end): "
            f"RSS {mem['rss_first_minute_mb']:.0f} MiB after 1 min, {mem['rss_end_mb']:.0f} MiB at the end "
            f"(per minute: {per_min}), slope {mem['slope_mb_per_min']:+.2f} MiB/min, peak {mem['peak_rss_mb']:.0f} MiB")


def chart(doc: dict, path: Path) -> None:
    """A PNG bar chart (OpenCV): per-step ms ours vs paper at each resolution, and FPS ours vs paper."""
    heights = [f"{h}p" for h in doc["settings"]["heights"]]
    W, H = 1500, 620
    img = np.full((H, W, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    colours = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148)]
    by = {(r["step"], r["resolution"]): r for r in doc["rows"]}

    def panel(x0, x1, title, groups, bars, vmax, unit):
        y0, y1 = 60, H - 90
        cv2.putText(img, title, (x0, 35), font, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.line(img, (x0, y1), (x1, y1), (0, 0, 0), 1)
        for k in range(5):
            v = vmax * k / 4
            y = int(y1 - (y1 - y0) * k / 4)
            cv2.line(img, (x0, y), (x1, y), (220, 220, 220), 1)
            cv2.putText(img, f"{v:.0f}{unit}", (x0 - 50, y + 4), font, 0.4, (80, 80, 80), 1, cv2.LINE_AA)
        gw = (x1 - x0) / len(groups)
        for g, name in enumerate(groups):
            n = len(bars[g])
            bw = gw * 0.8 / n
            for b, (value, colour, hatched) in enumerate(bars[g]):
                bx = int(x0 + g * gw + gw * 0.1 + b * bw)
                by_ = int(y1 - (y1 - y0) * min(value, vmax) / vmax) if np.isfinite(value) else y1
                if hatched:
                    cv2.rectangle(img, (bx, by_), (int(bx + bw) - 1, y1), colour, 1)
                else:
                    cv2.rectangle(img, (bx, by_), (int(bx + bw) - 1, y1), colour, -1)
            cv2.putText(img, name, (int(x0 + g * gw + gw * 0.35), y1 + 20), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)

    vmax = max(max(r["paper_ms"], r["ours_ms"]) for r in doc["rows"]) * 1.05
    bars = [[(v, colours[k], hatched) for k, step in enumerate(STEPS)
             for v, hatched in ((by[(step, h)]["ours_ms"], False), (by[(step, h)]["paper_ms"], True))]
            for h in heights]
    panel(70, 930, "ms per frame: filled = ours (median), outline = paper (i7-6700K)", heights, bars, vmax, "")
    for k, step in enumerate(STEPS):
        cv2.rectangle(img, (70 + k * 170, H - 45), (85 + k * 170, H - 30), colours[k], -1)
        cv2.putText(img, step, (90 + k * 170, H - 32), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    fmax = max(max(f["ours"], f["ours_bg"], f["paper"]) for f in doc["fps"].values()) * 1.05
    fbars = [[(doc["fps"][h]["ours"], colours[0], False), (doc["fps"][h]["paper"], colours[0], True),
              (doc["fps"][h]["ours_bg"], colours[3], False), (doc["fps"][h]["paper_bg"], colours[3], True)]
             for h in heights]
    panel(1020, W - 20, "FPS: blue w/o BG, red w/ BG; filled ours, outline paper", heights, fbars, fmax, "")
    cv2.putText(img, f"{doc['machine']['cpu']}, {doc['machine']['cores']} cores, {doc['machine']['date']}",
                (1020, H - 32), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), img)


def long_run(model, minutes: float, out_dir: Path, log=print) -> dict:
    """Stream an M-minute 1080p H.264 video (d13 looped, scaled and padded) with the bench edit; RSS per minute."""
    from workbench.stream.editor import StreamEditor, StreamSettings
    from workbench.stream.runner import run_stream
    from workbench.stream.sources import FileStream
    from workbench.video.encode import VideoEncoder, ffmpeg_exe

    v = edited_video(VIDEOS[0], model)
    src_path = out_dir / f"long_{minutes:g}min_1080p.mp4"
    if not src_path.exists():
        tmp = src_path.with_suffix(".part.mp4")
        cmd = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-stream_loop", "-1", "-i", str(v["video"]),
               "-t", str(60 * minutes), "-an", "-vf", "scale=-2:1080,pad=1920:1080:(ow-iw)/2:0:color=gray",
               "-c:v", "libx264", "-preset", "ultrafast", "-crf", "23", "-pix_fmt", "yuv420p", str(tmp)]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        tmp.rename(src_path)
        log(f"  made {src_path} in {time.perf_counter() - t0:.0f} s")
    src = FileStream(src_path)
    focal = scaled_focal(v["perf"], 1080)
    ed = StreamEditor(model, v["edit"], (src.width, src.height), StreamSettings(focal=focal, report_every=10.0))
    with VideoEncoder(out_dir / "long_1080p_edited.mp4", src.fps, (src.width, src.height)) as enc:
        s = run_stream(src, ed, enc, report=lambda line: log("  " + line.splitlines()[0]))
    t = np.array([x[0] for x in s.rss_mb])
    r = np.array([x[1] for x in s.rss_mb])
    after = t >= min(60.0, t[-1] / 2)
    slope = float(np.polyfit(t[after] / 60, r[after], 1)[0]) if after.sum() >= 2 else float("nan")
    per_min = [float(r[np.argmin(np.abs(t - 60 * k))]) for k in range(int(t[-1] // 60) + 1)]
    return {"minutes": minutes, "frames": s.frames_out, "fps": s.fps, "rss_start_mb": float(r[0]),
            "rss_first_minute_mb": float(r[np.argmin(np.abs(t - 60))]), "rss_end_mb": float(r[-1]),
            "rss_per_minute_mb": per_min, "slope_mb_per_min": slope, "peak_rss_mb": s.peak_rss_mb,
            "cpu_s": s.cpu, "ms": s.ms}


def run(args) -> int:
    from workbench.evaluate.bench_fit import _eos
    from workbench.model.sfm import load_model

    t_start = time.perf_counter()
    ENCODER.clear()
    from workbench.stream.editor import encoder_choice

    ENCODER.update(encoder_choice(*(getattr(args, k, None) for k in ("preset", "crf", "tune", "x264_params"))))
    if ENCODER:
        print(f"encoder: {ENCODER} (not as shipped)")
    out_dir = Path(args.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = load_model()
    peer = None if args.no_eos else _eos(model)
    if peer is None:
        print("eos-py not installed (pip install -e .[bench]) or --no-eos: the eos peer column is marked missing")
    if args.memory_only:
        mem = long_run(model, args.long_minutes or 10, out_dir)
        print(format_memory(mem))
        path = Path(args.json) if args.json else out_dir / "memory.json"
        with open(path, "w") as fh:
            json.dump(mem, fh, indent=1, default=float)
        print(f"wrote {path}")
        return 0
    if args.before:  # a wrong revision fails before the measuring
        _checkout(args.before)
    print(f"measuring: {', '.join(args.videos)} at {', '.join(f'{h}p' for h in args.heights)}, "
          f"{args.frames} frames, {args.repeats} repeats")
    doc = measure(model, heights=tuple(args.heights), videos=tuple(args.videos), n_frames=args.frames,
                  repeats=args.repeats, peer=peer, out_dir=out_dir)
    if args.long_minutes:
        print(f"long stream: {args.long_minutes} min of 1080p")
        doc["memory"] = long_run(model, args.long_minutes, out_dir)
    if args.before:
        print(f"before: {args.before} and ours in turn, {AB_ROUNDS} rounds")
        doc["before"] = before_run(args.before, args, model, out_dir, AB_ROUNDS)
    if args.realtime:
        print(f"live: {args.live_frames} frames at 30 fps per run")
        doc["live"] = live(model, tuple(args.heights), tuple(args.videos[:1]), args.frames, args.live_frames,
                           out_dir)
    if args.quality:
        print("stream quality: d18 and d13 at 1080p")
        doc["quality"] = quality(model, out_dir)
    doc["seconds"] = time.perf_counter() - t_start
    print("\n== runtime per frame (paper's Table 2), d13 and d18 scaled and padded to 16:9; ours [min-max] "
          "(paper, ours/paper) ==")
    print(format_table(doc))
    if "live" in doc:
        print(format_live(doc["live"]))
    if "quality" in doc:
        print(format_quality(doc["quality"]))
    json_path = Path(args.json) if args.json else out_dir / "runtime.json"
    with open(json_path, "w") as fh:
        json.dump(doc, fh, indent=1, default=float)
    chart(doc, out_dir / "runtime.png")
    print(f"wrote {json_path} and {out_dir / 'runtime.png'}")
    print(f"(bench took {doc['seconds']:.0f} s)")
    return 0
