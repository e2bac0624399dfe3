"""The runner of a stream (paper sec. 9.1, streaming): decode, edit and encode in their own threads.

:func:`run_stream` runs a :class:`workbench.stream.editor.StreamEditor` between a source and a
sink with decoding and encoding in their own threads (the H.264 encoder is
additionally an ffmpeg process), connected by bounded queues: a live source
never waits, and when the pipeline is slower, the oldest queued frame is
dropped and counted; a file read as fast as possible waits instead and
loses nothing. Once a second it reports the achieved FPS, per-step times,
the CPU split over the threads, queue fill, drops and resident memory.
:func:`stream_edit` (``workbench stream``) opens the edit, the input and the outputs and runs it.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Callable

import numpy as np

from workbench.stream.editor import STEPS, StreamEditor, StreamSettings
from workbench.stream.process_stats import _cpu_seconds, _Reservoir, peak_rss_mb, rss_mb
from workbench.stream.report import StreamSummary, _line, final_report
from workbench.stream.sinks import _Preview, _Tee
from workbench.stream.sources import FrameStream

_END = object()  # the end marker a thread posts on its queue


def run_stream(source: FrameStream, editor: StreamEditor, sink=None, *, settings: StreamSettings | None = None,
               report: Callable[[str], None] | None = print, warmup: int = 5, on_frame=None,
               overlap: bool = True) -> StreamSummary:
    """Stream ``source`` through ``editor`` into ``sink``: decode, pipeline and encode in their own threads.

    With ``overlap`` the pipeline itself is two threads: landmarks and fit of frame t+1
    (:meth:`StreamEditor.analyse`, mostly Python holding the GIL) run while frame t is background
    warped and rendered (:meth:`StreamEditor.compose`, numba and OpenCV kernels that release it),
    so both cores stay busy.

    Parameters
    ----------
    source : FrameStream
        Live sources never wait: when the input queue is full the oldest queued frame is dropped
        (and counted). Other sources block until the pipeline takes the frame.
    editor : StreamEditor
    sink : object with ``write(frame)``, optional
        E.g. a :class:`workbench.video.encode.VideoEncoder`; None discards the frames.
    settings : StreamSettings, optional
        Default: the editor's.
    report : callable, optional
        Receives a one-line progress report every ``settings.report_every`` seconds and a final one.
    warmup : int
        Frames left out of the medians and the FPS (numba compilation, the SIFT anchors).
    on_frame : callable, optional
        Called as ``on_frame(index, FrameResult)`` in the pipeline thread.
    overlap : bool
        Run the two pipeline stages in two threads (default); False: one after the other.

    Returns
    -------
    StreamSummary
    """
    settings = settings or editor.settings
    qsize = max(1, int(settings.queue_size))
    q_in: queue.Queue = queue.Queue(maxsize=qsize)
    q_out: queue.Queue = queue.Queue(maxsize=qsize)
    q_mid: queue.Queue = queue.Queue(maxsize=2)
    summary = StreamSummary()
    times = {k: _Reservoir() for k in (*STEPS, "pipeline", "decode", "encode")}
    lock = threading.Lock()
    state = {"in": 0, "dropped": 0, "out": 0, "error": None, "t_warm": None, "n_warm": 0, "t_last": None}
    tids = {"render": threading.get_native_id()}
    cpu_end = {}
    stop = threading.Event()

    def reader():
        tids["decode"] = threading.get_native_id()
        try:
            while not stop.is_set():
                t0 = time.perf_counter()
                frame = source.read()
                dt = time.perf_counter() - t0 - getattr(source, "last_wait", 0.0)  # pacing is not decoding
                if frame is None:
                    break
                with lock:
                    state["in"] += 1
                    if state["in"] > warmup:
                        times["decode"].add(1000 * dt)
                if source.live:
                    while True:
                        try:
                            q_in.put_nowait(frame)
                            break
                        except queue.Full:
                            try:
                                q_in.get_nowait()  # the oldest frame goes: lower latency than dropping the newest
                                with lock:
                                    state["dropped"] += 1
                            except queue.Empty:
                                pass
                else:
                    while not stop.is_set():
                        try:
                            q_in.put(frame, timeout=0.1)
                            break
                        except queue.Full:
                            continue
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            state["error"] = state["error"] or exc
        finally:
            cpu_end["decode"] = time.thread_time()
            q_in.put(_END)  # never dropped: the pipeline drains the queue

    def analyser():
        tids["fit"] = threading.get_native_id()
        try:
            while True:
                item = q_in.get()
                if item is _END:
                    break
                if state["error"] is None and not stop.is_set():
                    q_mid.put(editor.analyse(item))
        except BaseException as exc:  # noqa: BLE001
            state["error"] = state["error"] or exc
            stop.set()
            while q_in.get() is not _END:  # let the reader finish
                pass
        finally:
            cpu_end["fit"] = time.thread_time()
            q_mid.put(_END)

    def writer():
        tids["encode"] = threading.get_native_id()
        try:
            while True:
                item = q_out.get()
                if item is _END:
                    break
                if sink is not None and state["error"] is None:
                    t0 = time.perf_counter()
                    sink.write(item)
                    dt = time.perf_counter() - t0
                else:
                    dt = 0.0
                with lock:
                    state["out"] += 1
                    n = state["out"]
                    now = time.perf_counter()
                    state["t_last"] = now
                    if n == warmup:
                        state["t_warm"], state["n_warm"] = now, n
                    if n > warmup:
                        times["encode"].add(1000 * dt)
        except BaseException as exc:  # noqa: BLE001
            state["error"] = state["error"] or exc
            stop.set()
            while q_out.get() is not _END:  # unblock the pipeline
                pass
        finally:
            cpu_end["encode"] = time.thread_time()

    proc = getattr(sink, "_proc", None)  # VideoEncoder's ffmpeg process, for the CPU split
    pid = getattr(proc, "pid", None)
    t_start = time.perf_counter()
    cpu0 = _cpu_seconds("/proc/self/stat")
    ff0 = _cpu_seconds(f"/proc/{pid}/stat") if pid else 0.0
    main_cpu0 = time.thread_time()
    threads = [threading.Thread(target=reader, name="workbench-decode", daemon=True),
               threading.Thread(target=writer, name="workbench-encode", daemon=True)]
    if overlap:
        threads.append(threading.Thread(target=analyser, name="workbench-fit", daemon=True))
    q_work = q_mid if overlap else q_in
    for t in threads:
        t.start()
    last_report = t_start
    last_out = 0
    summary.rss_mb.append((0.0, rss_mb()))
    index = 0
    try:
        while True:
            item = q_work.get()
            if item is _END or state["error"] is not None:
                break
            res = editor.compose(item) if overlap else editor.process(item)
            dt = sum(res.ms.values())
            index += 1
            if res.face:
                summary.edited += 1
            else:
                summary.passed_through += 1
                summary.low_confidence += res.reason.startswith("landmark confidence")
            if index > warmup:
                for k, v in res.ms.items():
                    times[k].add(v)
                times["pipeline"].add(dt)
            if on_frame is not None:
                on_frame(index - 1, res)
            q_out.put(res.image)
            now = time.perf_counter()
            if settings.report_every and report is not None and now - last_report >= settings.report_every:
                with lock:
                    out = state["out"]
                fps = (out - last_out) / (now - last_report)
                last_out, last_report = out, now
                summary.rss_mb.append((now - t_start, rss_mb()))
                report(_line(now - t_start, fps, state, times, q_in.qsize(), qsize, summary.rss_mb[-1][1],
                             tids, pid))
    except BaseException:
        stop.set()
        raise
    finally:
        stop.set()
        # Drain so that the reader (and the analyser) can post their end markers, then end the writer.
        while threads[0].is_alive() or (overlap and threads[2].is_alive()):
            for q in ((q_in, q_mid) if overlap else (q_in,)):
                try:
                    q.get(timeout=0.02)
                except queue.Empty:
                    pass
        q_out.put(_END)
        for t in threads:
            t.join()
        source.close()
        editor.close()
    if state["error"] is not None:
        raise state["error"]
    t_end = time.perf_counter()
    summary.frames_in, summary.dropped, summary.frames_out = state["in"], state["dropped"], state["out"]
    summary.seconds = (state["t_last"] or t_end) - t_start
    if state["t_warm"] is not None and state["out"] > state["n_warm"]:
        summary.fps = (state["out"] - state["n_warm"]) / max(state["t_last"] - state["t_warm"], 1e-9)
    else:
        summary.fps = state["out"] / max(summary.seconds, 1e-9)
    for k, r in times.items():
        if r.values:
            v = np.fromiter(r.values, float)
            summary.ms[k] = float(np.median(v))
            summary.ms_p90[k] = float(np.percentile(v, 90))
    total = _cpu_seconds("/proc/self/stat") - cpu0
    main = time.thread_time() - main_cpu0
    dec, enc, fit = cpu_end.get("decode", 0.0), cpu_end.get("encode", 0.0), cpu_end.get("fit", 0.0)
    summary.cpu = {"decode": dec, "landmarks+fit": fit, "render+bg": main, "encode": enc,
                   "encoder_process": (_cpu_seconds(f"/proc/{pid}/stat") - ff0) if pid else 0.0,
                   "other": max(total - dec - main - enc - fit, 0.0), "total": total}
    summary.rss_mb.append((t_end - t_start, rss_mb()))
    summary.peak_rss_mb = peak_rss_mb()
    if report is not None:
        report(final_report(summary))
    return summary

def stream_edit(edit_path, input_spec, output=None, *, settings: StreamSettings = StreamSettings(),
                realtime: bool = False, preview: bool = False, max_frames: int | None = None, model=None,
                report=print, preset: str = "veryfast") -> StreamSummary:
    """``workbench stream``: load the edit, open the input and the output, run the stream.

    Parameters
    ----------
    edit_path : path-like
        Identity-edit file (.npz) from ``workbench edit``.
    input_spec : str
        A video file or ``camera:N``.
    output : path-like, optional
        .mp4/.mkv (H.264) or a folder (PNG sequence); None: no file.
    settings : StreamSettings
    realtime : bool
        Read a file at its frame rate as a live feed (frames dropped when the pipeline is slower).
    preview : bool
        Show the edited frames in a window (needs an OpenCV build with GUI support).
    max_frames : int, optional
        Stop after this many input frames.
    preset : str
        libx264 preset of the output (:class:`workbench.video.encode.VideoEncoder`); "ultrafast"
        leaves more of the CPU to the pipeline.
    """
    from workbench.model.sfm import load_model
    from workbench.stream.sources import open_stream
    from workbench.transfer.edit import load_identity_edit
    from workbench.video.encode import VideoEncoder

    model = model or load_model()
    edit = load_identity_edit(edit_path, model=model)
    sinks = [_Preview(str(input_spec))] if preview else []  # fails early without a GUI
    source = open_stream(input_spec, realtime=realtime, max_frames=max_frames)
    try:
        editor = StreamEditor(model, edit, (source.width, source.height), settings, edit_path=edit_path)
    except BaseException:
        source.close()
        raise
    enc = None
    if output is not None:
        try:
            enc = VideoEncoder(output, source.fps, (source.width, source.height), preset=preset,
                               expected_frames=getattr(source, "expected_frames", None))
        except BaseException:
            source.close()
            raise
        sinks.append(enc)
    sink = sinks[0] if len(sinks) == 1 else (_Tee(sinks) if sinks else None)
    if report is not None:
        report(f"stream: {source.name} ({source.width}x{source.height}, {source.fps:g} fps, "
               f"{'live' if source.live else 'as fast as possible'}) -> {output or 'no file'}; "
               f"edit {edit_path}; focal {editor.focal:.0f} px; background {settings.background}")
    if enc is None:
        return run_stream(source, editor, sink, settings=settings, report=report)
    with enc:
        return run_stream(source, editor, sink, settings=settings, report=report)
