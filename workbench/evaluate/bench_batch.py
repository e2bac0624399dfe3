"""``workbench bench batch``: batches on Dask against the serial loop, and one long video in chunks.

1. Eight short clips cut from the shared videos, fitted three ways in this process's machine: the
   serial command-line loop (one ``workbench fit`` process per clip), the same loop in one process
   (``fit_file``), and :func:`workbench.batch.run` on a LocalCluster of 1 and of 2 workers (started
   and warmed before the clock runs; their start-up is reported apart). Frames per second, speedups, and the
   scheduler's overhead per task (1 worker against the in-process loop).
2. One long video (d13 played forwards and backwards, so that the motion has no cut) fitted in chunks
   on 2 workers against ``fit_file`` in one process.
3. Peak memory (VmHWM) of each worker after each part.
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


def _peak_mb() -> float:
    """(On a worker) its peak resident memory, MiB."""
    from workbench.stream.process_stats import peak_rss_mb

    return peak_rss_mb()


def _warm() -> None:
    """(On a worker) what every fit needs once per process: the model, the detector and the kernels."""
    from workbench.fitting.fit_video import as_detector
    from workbench.model.sfm import load_model

    load_model()
    as_detector(None)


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


def run(args) -> int:
    import distributed

    from workbench.batch import fit_jobs, local_cluster
    from workbench.batch import run as run_batch
    from workbench.batch.chunks import fit_chunked
    from workbench.fitting.fit_video import fit_file

    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="wb-bench-batch-") as tmp:
        tmp = Path(tmp)
        clips = make_clips(tmp, args.clips, args.clip_frames)
        total = len(clips) * args.clip_frames
        t0 = time.perf_counter()
        for c in clips:
            subprocess.run([sys.executable, "-m", "workbench.cli", "fit", str(c), "-o", str(tmp / f"{c.stem}.cli.npz")],
                           check=True, capture_output=True)
        t_cli = time.perf_counter() - t0
        t0 = time.perf_counter()
        for c in clips:
            fit_file(c)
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
        print("peak memory per worker (MiB): " + "; ".join(
            f"{n} worker(s): " + ", ".join(f"{v:.0f}" for v in p.values()) for n, p in peaks.items()))

        video = long_video(tmp / "long.mp4", args.long_frames)
        t0 = time.perf_counter()
        one = fit_file(video)[0].performance
        t_one = time.perf_counter() - t0
        with local_cluster(2) as cluster, distributed.Client(cluster) as client:
            client.run(_warm)
            t0 = time.perf_counter()
            chunked = fit_chunked(client, video, chunk_frames=args.chunk_frames)
            t_chunk = time.perf_counter() - t0
            peak = client.run(_peak_mb)
        d = np.nanmean(np.linalg.norm(chunked.fitted_landmarks - one.fitted_landmarks, axis=2))
        print(f"\n== one long video: d13 forwards and backwards, {args.long_frames} frames, fit ==")
        print(f"one process {t_one:.1f} s ({args.long_frames / t_one:.1f} frames/s); chunked ({args.chunk_frames} "
              f"frames) on 2 workers {t_chunk:.1f} s ({args.long_frames / t_chunk:.1f} frames/s): "
              f"{t_one / t_chunk:.2f}x (target >= 1.7x)")
        print(f"fitted landmarks chunked against one process: {d:.2f} px mean; peak memory per worker (MiB): "
              + ", ".join(f"{v:.0f}" for v in peak.values()))
        per_task = rows[1][0] / len(clips)
        print(f"\nprojection (not measured): with the measured {per_task:.2f} s per {args.clip_frames}-frame task on one "
              f"core and {1000 * overhead:.0f} ms of scheduling each, N single-core workers fit about "
              f"N x {args.clip_frames / per_task:.0f} frames/s, until one scheduler's per-task cost (measured above) or "
              f"the shared file system limits; a task sends its job (a few hundred bytes) and gets back a few "
              f"hundred bytes (the worker writes the Performance itself).")
    print(f"\n(bench took {time.perf_counter() - t_all:.0f} s; machine: {os.cpu_count()} cores)")
    return 0
