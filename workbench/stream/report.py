"""The report of a stream (paper sec. 9.1, streaming): what a run did, its progress lines and its closing lines.

:func:`workbench.stream.runner.run_stream` returns a :class:`StreamSummary`, prints a
:func:`_line` once a second while it runs and :func:`final_report` at the end.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from workbench.stream.editor import STEPS
from workbench.stream.process_stats import _cpu_seconds


@dataclass
class StreamSummary:
    """What :func:`workbench.stream.runner.run_stream` did.

    Attributes
    ----------
    frames_in : int
        Frames the source delivered.
    frames_out : int
        Frames written to the sink (``frames_in - dropped``).
    dropped : int
        Frames dropped at the input queue (live source faster than the pipeline).
    source_late : int
        Frame periods of a paced source in which its reader was too late to deliver a frame (a
        camera would have dropped them; 0 for other sources).
    edited : int
        Frames with a face, re-rendered.
    passed_through : int
        Frames written unedited: without a face, or with landmarks not trusted.
    low_confidence : int
        Of those, the frames with a face whose landmark confidence was below the threshold.
    seconds : float
        Wall time from the first frame read to the last frame written.
    fps : float
        Frames out per second over the run after the first ``warmup`` frames.
    ms : dict
        Step -> median milliseconds per frame over the frames after ``warmup`` (the steps of
        :data:`STEPS`, ``pipeline`` (the sum of a frame's steps; with two pipeline threads the
        frame rate can exceed 1000 / pipeline), ``decode`` and ``encode``).
    ms_p90 : dict
        Same keys, 90th percentiles.
    latency_frames : (float, float)
        Median and 95th percentile of the capture-to-output latency after ``warmup``, in frames of the
        source's frame rate: from the source delivering a frame to the sink having taken it (``ms["latency"]``
        in milliseconds). NaN when no frame got that far.
    cpu : dict
        CPU seconds: ``decode`` (reader thread), ``landmarks+fit`` (stage-1 thread), ``render+bg``
        (the calling thread), ``encode`` (writer thread), ``encoder_process`` (ffmpeg),
        ``other`` (the renderer's helper thread, numba workers, the mean-isomap worker), ``total``
        (this process).
    rss_mb : list of (float, float)
        (seconds since start, resident MiB) sampled at every report and at the end.
    peak_rss_mb : float
        Peak resident set size of the process (VmHWM), MiB.
    """

    frames_in: int = 0
    frames_out: int = 0
    dropped: int = 0
    source_late: int = 0
    edited: int = 0
    passed_through: int = 0
    low_confidence: int = 0
    seconds: float = 0.0
    fps: float = 0.0
    ms: dict = field(default_factory=dict)
    ms_p90: dict = field(default_factory=dict)
    latency_frames: tuple = (float("nan"), float("nan"))
    cpu: dict = field(default_factory=dict)
    rss_mb: list = field(default_factory=list)
    peak_rss_mb: float = 0.0



def _line(t: float, fps: float, counts: tuple, times: dict, qlen: int, qsize: int, rss: float, tids: dict,
          pid: int | None) -> str:
    """One progress line of a running stream.

    Parameters
    ----------
    t : float
        Seconds since the stream started.
    fps : float
        Frames out per second since the last line.
    counts : (3,) int
        Frames in, frames out, frames dropped so far.
    times : dict of str to _Reservoir
        Step -> milliseconds per frame (the medians of the latest 30 are shown).
    qlen, qsize : int
        Frames in the input queue now, and its capacity.
    rss : float
        Resident memory now, MiB.
    tids : dict of str to int
        Native thread ids of the ``decode``, ``fit`` and ``encode`` threads (their CPU seconds are shown).
    pid : int or None
        The encoder process (ffmpeg), whose CPU seconds are shown too.

    Returns
    -------
    str
    """
    n_in, n_out, dropped = counts

    def last(k):
        v = times[k].values
        if not v:
            return "   -"
        recent = list(v)[-30:]
        return f"{np.median(recent):5.1f}"

    cpu = {k: _cpu_seconds(f"/proc/self/task/{tid}/stat") for k, tid in tids.items()}
    ff = f" ffmpeg {_cpu_seconds(f'/proc/{pid}/stat'):.1f}" if pid else ""
    return (f"[{t:6.1f}s] {fps:5.1f} FPS | in {n_in} out {n_out} dropped {dropped} "
            f"queue {qlen}/{qsize} | ms landmarks {last('landmarks')} fit {last('fit')} bg {last('background')} "
            f"render {last('render')} = pipeline {last('pipeline')} | decode {last('decode')} encode "
            f"{last('encode')} (own threads) | CPU s: decode {cpu.get('decode', 0):.1f} fit {cpu.get('fit', 0):.1f} "
            f"encode {cpu.get('encode', 0):.1f}{ff} | RSS {rss:.0f} MiB")


def final_report(s: StreamSummary) -> str:
    """The closing lines of a stream: frames, FPS, per-step medians, CPU split, memory."""
    ms = s.ms
    steps = " ".join(f"{k} {ms[k]:.2f}" for k in (*STEPS, "pipeline") if k in ms)
    cpu = s.cpu
    busy = cpu.get("total", 0.0) + cpu.get("encoder_process", 0.0)
    split = ", ".join(f"{k} {v:.1f}s" for k, v in cpu.items() if k != "total")
    late = f" (and {s.source_late} frame periods the reader was late for)" if s.source_late else ""
    return (f"stream: {s.frames_in} frames in, {s.frames_out} out, {s.dropped} dropped{late}, {s.edited} edited, "
            f"{s.passed_through - s.low_confidence} without a face, {s.low_confidence} with low landmark confidence "
            f"(unedited); {s.fps:.1f} FPS over {s.seconds:.1f} s\n"
            f"  median ms per frame: {steps}; decode {ms.get('decode', float('nan')):.2f} and encode "
            f"{ms.get('encode', float('nan')):.2f} in their own threads; capture to output "
            f"{s.latency_frames[0]:.1f} frames (median), {s.latency_frames[1]:.1f} (p95)\n"
            f"  CPU: {split} (process + encoder {busy:.1f}s over {s.seconds:.1f}s wall = "
            f"{busy / max(s.seconds, 1e-9):.2f} cores)\n"
            f"  memory: RSS {s.rss_mb[0][1]:.0f} MiB at start, {s.rss_mb[-1][1]:.0f} MiB at the end, "
            f"peak {s.peak_rss_mb:.0f} MiB")

