"""``workbench bench batch``: batches on Dask against the serial loop, and one long video in chunks.

1. Eight short clips cut from the shared videos, fitted three ways in this process's machine: the
   serial command-line loop (one ``workbench fit`` process per clip), the same loop in one process
   (``fit_file``), and :func:`workbench.batch.run` on a LocalCluster of 1 and of 2 workers (started
   and warmed before the clock runs; their start-up is reported apart). Frames per second, speedups, and the
   scheduler's overhead per task (1 worker against the in-process loop).
2. One long video (d13 played forwards and backwards, so that the motion has no cut), fitted and then
   edited (the demo's strokes, moved onto d13's face) as a batch job chunked on 2 workers, against the
   same job in one process. Before it, the machine's own ceiling: one tracking task alone against two
   copies at once on the two workers.
3. Peak memory (VmHWM) of each worker after each part, and (``memory``) after a chunked fit and edit of
   the long video at two lengths, on fresh clusters: does it grow with the video?
4. A projection, labelled as such, of throughput on N machines from the measured per-task costs.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from dask.utils import key_split
from distributed import WorkerPlugin

from workbench.batch.engine import RUNNING_STATES

PARTS = ("clips", "long", "memory")


def _peak_mb() -> float:
    """(On a worker) its peak resident memory, MiB."""
    from workbench.stream.process_stats import peak_rss_mb

    return peak_rss_mb()


class PeakLog(WorkerPlugin):
    """Worker plugin: each rise of the worker's peak memory (VmHWM), and the task that was finishing.

    A task's rise is read when it leaves the executing state, so the rise it names happened while it ran
    (or while the worker moved data beside it). ``rises`` is ``[(task name, MiB after), ...]``.
    """

    name = "workbench-peak-log"

    def setup(self, worker):
        self.rises, self.peak = [], _peak_mb()

    def transition(self, key, start, finish, **kwargs):
        if start in RUNNING_STATES:
            now = _peak_mb()
            if now > self.peak + 0.5:
                self.rises.append((key_split(key), round(now, 1)))
                self.peak = now


def _rises(dask_worker) -> list:
    """(On a worker) its :class:`PeakLog`'s rises."""
    return dask_worker.plugins[PeakLog.name].rises


def _warm() -> None:
    """(On a worker) what every fit needs once per process: the model, the detector and the kernels."""
    from workbench.batch.tasks import prepare_worker, worker_detector
    from workbench.model.sfm import load_model

    prepare_worker()
    load_model()
    worker_detector(None)


def make_clips(folder: Path, n: int = 8, frames: int = 60) -> list:
    """``n`` clips of ``frames`` frames cut from d12, d13 and d18 at spread offsets (H.264)."""
    from workbench.core.paths import shared_dir
    from workbench.video.encode import VideoEncoder
    from workbench.video.io import open_frames

    videos = sorted((shared_dir() / "data" / "videos").glob("liveportrait_d1*.mp4"))
    out = []
    for k in range(n):
        src = open_frames(videos[k % len(videos)])
        start = (k // len(videos)) * frames % max(src.frame_count - frames, 1)
        path = folder / f"clip{k}.mp4"
        with VideoEncoder(path, src.fps, (src.width, src.height)) as enc:
            for _, f in src.frames(start, start + frames):
                enc.write(f)
        out.append(path)
    return out


def long_video(path: Path, n_frames: int) -> Path:
    """d13 played forwards and backwards until ``n_frames`` (no cut in the motion)."""
    from workbench.core.paths import shared_dir
    from workbench.video.encode import VideoEncoder
    from workbench.video.io import open_frames

    src = open_frames(shared_dir() / "data" / "videos" / "liveportrait_d13.mp4")
    frames = [f for _, f in src.frames()]
    cycle = frames + frames[-2:0:-1]
    with VideoEncoder(path, src.fps, (src.width, src.height)) as enc:
        for k in range(n_frames):
            enc.write(cycle[k % len(cycle)])
    return path


def moved_demo_strokes(path: Path, landmarks: np.ndarray, image_size: tuple) -> Path:
    """The demo's strokes (drawn on d18's frame 40) moved onto another face, written to ``path``.

    They follow the similarity that takes d18's frame-40 landmarks onto ``landmarks`` (68, 2), the
    other face's on its frame 40, so that each stroke lies where it lay on d18's face.
    """
    import json

    from workbench.core.paths import demo_strokes, shared_dir
    from workbench.fitting.fit_video import fit_file
    from workbench.render.propagate import similarity_transform

    doc = json.loads(demo_strokes().read_text())
    d18 = fit_file(shared_dir() / "data" / "videos" / "liveportrait_d18.mp4", frames=(0, 41))[0].performance
    S, t = similarity_transform(d18.landmarks[40], landmarks)
    for stroke in doc["strokes"]:
        stroke["points"] = (np.asarray(stroke["points"], float) @ S.T + t).tolist()
    doc["image_size"] = [int(v) for v in image_size]
    path.write_text(json.dumps(doc))
    return path


def _timed_track(video: str, frames: int) -> float:
    """(On a worker) seconds to track the first ``frames`` frames of ``video``."""
    from workbench.batch.chunks import track_chunk

    t0 = time.perf_counter()
    track_chunk(video, 0, frames, frames)
    return time.perf_counter() - t0


def parallel_efficiency(client, video: Path, frames: int = 400) -> float:
    """One tracking task alone on a worker, against two copies at once on two: ``alone / together``.

    1.0 means the two workers do not slow each other. Tracking decodes and scans 720p frames, and on a
    machine whose cores share a memory bus it slows when two run at once, which bounds the speedup of
    any 2-worker split of it at twice this ratio.
    """
    workers = list(client.scheduler_info()["workers"])[:2]
    client.submit(_timed_track, str(video), 20, workers=workers[:1], pure=False).result()  # warm
    alone = min(client.submit(_timed_track, str(video), frames, workers=workers[:1], pure=False).result()
                for _ in range(2))
    together = max(client.gather([client.submit(_timed_track, str(video), frames, workers=[w], pure=False)
                                  for w in workers]))
    return alone / together


def _clips(args, tmp: Path) -> dict:
    """Part 1: the short clips, serial against Dask at 1 and 2 workers."""
    import distributed

    from workbench.batch import fit_jobs, local_cluster
    from workbench.batch import run as run_batch
    from workbench.fitting.fit_video import as_detector, fit_file

    clips = make_clips(tmp, args.clips, args.clip_frames)
    total = len(clips) * args.clip_frames
    t0 = time.perf_counter()
    for c in clips:
        subprocess.run([sys.executable, "-m", "workbench.cli", "fit", str(c), "-o", str(tmp / f"{c.stem}.cli.npz")],
                       check=True, capture_output=True)
    t_cli = time.perf_counter() - t0
    t0 = time.perf_counter()
    detector = as_detector(None)  # one for the loop, as each worker keeps one
    for c in clips:
        fit_file(c, detector=detector)
    t_proc = time.perf_counter() - t0
    rows, peaks = {}, {}
    for n in (1, 2):
        t0 = time.perf_counter()
        with local_cluster(n) as cluster, distributed.Client(cluster) as client:
            client.run(_warm)  # the in-process loop has loaded these already: not a per-task cost
            t_start = time.perf_counter() - t0
            t1 = time.perf_counter()
            report = run_batch(fit_jobs(clips), tmp / f"w{n}", client, progress=False)
            rows[n] = (time.perf_counter() - t1, t_start, report.ok)
            peaks[n] = client.run(_peak_mb)
    print(f"== {len(clips)} clips of {args.clip_frames} frames ({total} frames), fit ==")
    print(f"{'how':28s} {'seconds':>8s} {'frames/s':>9s} {'vs CLI loop':>12s} {'vs in-process':>14s}")
    print(f"{'serial CLI loop':28s} {t_cli:8.1f} {total / t_cli:9.1f} {1.0:12.2f} {t_proc / t_cli:14.2f}")
    print(f"{'serial, one process':28s} {t_proc:8.1f} {total / t_proc:9.1f} {t_cli / t_proc:12.2f} {1.0:14.2f}")
    for n, (t, t_start, ok) in rows.items():
        print(f"{f'dask, {n} worker' + ('s' if n > 1 else ''):28s} {t:8.1f} {total / t:9.1f} {t_cli / t:12.2f} "
              f"{t_proc / t:14.2f}   (cluster start {t_start:.1f} s; all done: {ok})")
    overhead = (rows[1][0] - t_proc) / len(clips)
    print(f"scheduler overhead per task at 1 worker (against the in-process loop): {1000 * overhead:.0f} ms "
          f"= {100 * (rows[1][0] / t_proc - 1):.1f} % (target <= 5 % against the serial loop: "
          f"{100 * (rows[1][0] / t_cli - 1):+.1f} % against the CLI loop)")
    print(f"speedup with 2 workers: {t_proc / rows[2][0]:.2f}x the in-process loop, {t_cli / rows[2][0]:.2f}x the "
          f"CLI loop (target >= 1.8x)")
    print(_peaks(peaks))
    per_task = rows[1][0] / len(clips)
    print(f"\nprojection (not measured): with the measured {per_task:.2f} s per {args.clip_frames}-frame task on one "
          f"core and {1000 * overhead:.0f} ms of scheduling each, N single-core workers fit about "
          f"N x {args.clip_frames / per_task:.0f} frames/s, until one scheduler's per-task cost (measured above) or "
          f"the shared file system limits; a task sends its job (a few hundred bytes) and gets back a few "
          f"hundred bytes (the worker writes the Performance itself).")
    return {"peaks": peaks}


def _peaks(peaks: dict) -> str:
    """The line of peak memory per worker, from ``{workers: {address: MiB}}``."""
    return "peak memory per worker (MiB): " + "; ".join(
        f"{n} worker(s): " + ", ".join(f"{v:.0f}" for v in p.values()) for n, p in peaks.items())


def _video_psnr(a: Path, b: Path) -> tuple:
    """(frames of a, frames of b, mean PSNR dB over the frames both have)."""
    import cv2

    from workbench.video.io import open_frames

    fa, fb = open_frames(a), open_frames(b)
    values = [cv2.PSNR(x, y) for (_, x), (_, y) in zip(fa.frames(), fb.frames())]
    return fa.frame_count, fb.frame_count, float(np.mean(values))


def _cpu_seconds() -> float:
    """CPU seconds of this process and its finished children (ffmpeg) so far."""
    import resource

    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def _timed(fn, *a, **k) -> tuple:
    """(wall seconds, cores used on average in this process) of ``fn(*a, **k)``."""
    t0, c0 = time.perf_counter(), _cpu_seconds()
    fn(*a, **k)
    wall = time.perf_counter() - t0
    return wall, (_cpu_seconds() - c0) / wall


def _long(args, tmp: Path) -> None:
    """Part 2: one long video, fitted and edited, chunked on 2 workers (and fitted on 1) against one process."""
    import distributed

    from workbench.batch import Job, local_cluster
    from workbench.batch import run as run_batch
    from workbench.batch.tasks import run_job
    from workbench.fitting.performance import load_performance
    from workbench.video.io import open_frames

    video = long_video(tmp / "long.mp4", args.long_frames)
    src = open_frames(video)
    n = args.long_frames
    one = tmp / "one"
    fit = Job("fit", "long", {"video": str(video)}, {"chunk_frames": 0})
    t_fit_one, cores_fit = _timed(run_job, fit, one)
    perf_one = load_performance(one / "long.perf.npz")
    strokes = moved_demo_strokes(tmp / "strokes.json", perf_one.landmarks[40], (src.width, src.height))
    edit = Job("edit", "long", {"video": str(video), "performance": str(one / "long.perf.npz"),
                                "strokes": str(strokes)},
               {"frame": 40, "background": "warp", "mode": "direct", "chunk_frames": 0})
    t_edit_one, cores_edit = _timed(run_job, edit, one)
    chunk = {"chunk_frames": args.chunk_frames}
    t, ok, peak, efficiency = {}, {}, {}, None
    for workers in (2, 1):
        out = tmp / f"chunked{workers}"
        with local_cluster(workers) as cluster, distributed.Client(cluster) as client:
            client.run(_warm)
            if workers == 2:
                efficiency = parallel_efficiency(client, video)
            t0 = time.perf_counter()
            ok[("fit", workers)] = run_batch([Job("fit", "long", fit.inputs, chunk)], out, client, progress=False).ok
            t[("fit", workers)] = time.perf_counter() - t0
            if workers == 2:  # one worker would render for as long as one process does with its threads
                t0 = time.perf_counter()
                ok[("edit", 2)] = run_batch([Job("edit", "long", edit.inputs, dict(edit.settings, **chunk))], out,
                                            client, progress=False).ok
                t[("edit", 2)] = time.perf_counter() - t0
            peak[workers] = client.run(_peak_mb)
    perf_chunk = load_performance(tmp / "chunked2" / "long.perf.npz")
    d = np.nanmean(np.linalg.norm(perf_chunk.fitted_landmarks - perf_one.fitted_landmarks, axis=2))
    n_one, n_chunk, psnr = _video_psnr(one / "long.edited.mp4", tmp / "chunked2" / "long.edited.mp4")
    print(f"\n== one long video: d13 forwards and backwards, {n} frames ({src.width}x{src.height}), chunks of "
          f"{args.chunk_frames} frames ==")
    print(f"this machine's ceiling: two tracking tasks at once each run at {efficiency:.2f}x the speed of one alone, "
          f"so a 2-worker split of tracking is bounded at {2 * efficiency:.2f}x")
    print(f"{'job':6s} {'one process s':>14s} {'its cores':>10s} {'1 worker s':>11s} {'2 workers s':>12s} "
          f"{'vs one process':>15s} {'vs 1 worker':>12s}   (target >= 1.7x)")
    for name, a, cores in (("fit", t_fit_one, cores_fit), ("edit", t_edit_one, cores_edit)):
        w1, w2 = t.get((name, 1)), t[(name, 2)]
        print(f"{name:6s} {a:14.1f} {cores:10.2f} {w1 or float('nan'):11.1f} {w2:12.1f} {a / w2:14.2f}x "
              f"{(w1 or float('nan')) / w2:11.2f}x   ({n / a:.0f} and {n / w2:.0f} frames/s; done: "
              f"{ok[(name, 2)] and ok.get((name, 1), True)})")
    print(f"fitted landmarks, chunked against one process: {d:.2f} px mean; the edited videos: {n_one} and "
          f"{n_chunk} frames ({n} in), {psnr:.1f} dB PSNR between them")
    print(_peaks(peak))


def _memory(args, tmp: Path) -> None:
    """Part 3: each worker's peak memory after a chunked fit and then edit, at each of ``--memory-frames``."""
    import distributed

    from workbench.batch import Job, local_cluster
    from workbench.batch import run as run_batch
    from workbench.fitting.performance import load_performance
    from workbench.video.io import open_frames

    print(f"\n== peak memory per worker (MiB), chunks of {args.chunk_frames} on 2 workers, fresh clusters ==")
    for n in args.memory_frames:
        d = tmp / f"memory{n}"
        d.mkdir()
        video = long_video(d / "long.mp4", n)
        src = open_frames(video)
        with local_cluster(2) as cluster, distributed.Client(cluster) as client:
            client.run(_warm)
            client.register_plugin(PeakLog(), name=PeakLog.name)
            warm = client.run(_peak_mb)
            chunk = {"chunk_frames": args.chunk_frames}
            run_batch([Job("fit", "long", {"video": str(video)}, chunk)], d, client, progress=False)
            fit = client.run(_peak_mb)
            perf = load_performance(d / "long.perf.npz")
            strokes = moved_demo_strokes(d / "strokes.json", perf.landmarks[40], (src.width, src.height))
            run_batch([Job("edit", "long", {"video": str(video), "performance": str(d / "long.perf.npz"),
                                            "strokes": str(strokes)},
                           dict(chunk, frame=40, background="warp", mode="direct"))], d, client, progress=False)
            edit = client.run(_peak_mb)
            rises = client.run(_rises)
        fmt = lambda m: "/".join(f"{v:.0f}" for v in sorted(m.values()))  # noqa: E731
        print(f"{n:6d} frames: warmed {fmt(warm)}, after the fit {fmt(fit)}, after the edit {fmt(edit)}")
        for address in sorted(rises, key=edit.get):
            print(f"        worker at {edit[address]:.0f} MiB, its peak rose with: "
                  + ", ".join(f"{name} {mb:.0f}" for name, mb in rises[address]))


def run(args) -> int:
    t_all = time.perf_counter()
    parts = args.parts or PARTS
    with tempfile.TemporaryDirectory(prefix="wb-bench-batch-") as tmp:
        if "clips" in parts:
            _clips(args, Path(tmp))
        if "long" in parts:
            _long(args, Path(tmp))
        if "memory" in parts:
            _memory(args, Path(tmp))
    print(f"\n(bench took {time.perf_counter() - t_all:.0f} s; machine: {os.cpu_count()} cores)")
    return 0
