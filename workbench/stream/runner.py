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

from workbench.core.threads import name_this_thread
from workbench.stream.editor import STEPS, FrameResult, StreamEditor, StreamSettings
from workbench.stream.process_stats import _cpu_seconds, _Reservoir, peak_rss_mb, rss_mb
from workbench.stream.report import StreamSummary, _line, final_report
from workbench.stream.sinks import _Preview, _Tee
from workbench.stream.sources import FrameStream

_END = object()  # the end marker a thread posts on its queue


class StreamRunner:
    """One run of :func:`run_stream`: its queues, counters and threads, one method per step.

    The decode thread runs :meth:`_read`, the encode thread :meth:`_write`, with ``overlap`` a
    stage-1 thread :meth:`_analyse`; the thread calling :meth:`run` runs :meth:`_compose_all`.
    The counters that the decode and encode threads update are guarded by ``lock``.

    Parameters
    ----------
    source, editor, sink, settings, report, warmup, on_frame, overlap
        As in :func:`run_stream`.

    Attributes
    ----------
    qsize : int
        Capacity (frames) of ``q_in`` and ``q_out``.
    q_in, q_mid, q_out : queue.Queue
        Decode -> pipeline frames ``(h, w, 3) uint8``; stage 1 -> stage 2 :class:`FrameAnalysis`
        (2 at most); pipeline -> encode frames. Each item travels as ``(t_capture, item)``, the
        ``time.perf_counter()`` seconds at which the source delivered its frame.
    frames_in, dropped, frames_out : int
        Frames read from the source, dropped at ``q_in`` (live sources), given to the sink.
    error : BaseException or None
        The first error of any thread; :meth:`run` raises it.
    t_warm, n_warm : float or None, int
        ``time.perf_counter()`` seconds and frames out when the ``warmup``-th frame was written.
    t_last : float or None
        ``time.perf_counter()`` seconds when the last frame was written.
    times : dict of str to _Reservoir
        Milliseconds per frame after ``warmup``: the steps of :data:`STEPS`, ``pipeline``, ``decode``,
        ``encode`` and ``latency`` (from the source delivering a frame to the sink having taken it).
    tids : dict of str to int
        Native thread ids (``render``, ``decode``, ``fit``, ``encode``), for the progress lines' CPU split.
    cpu_end : dict of str to float
        Thread CPU seconds of each worker thread when it ended (``decode``, ``fit``, ``encode``).
    pid : int or None
        The sink's encoder process (a VideoEncoder's ffmpeg), for the CPU split.
    stop : threading.Event
        Set when the run ends or fails: the threads stop taking work.
    summary : StreamSummary
        Filled in as the run goes; returned by :meth:`run`.
    """

    def __init__(self, source: FrameStream, editor: StreamEditor, sink=None, *,
                 settings: StreamSettings | None = None, report: Callable[[str], None] | None = print,
                 warmup: int = 5, on_frame=None, overlap: bool = True):
        self.source, self.editor, self.sink = source, editor, sink
        self.settings = settings or editor.settings
        self.report, self.warmup, self.on_frame, self.overlap = report, warmup, on_frame, overlap
        self.qsize = max(1, int(self.settings.queue_size))
        self.q_in: queue.Queue = queue.Queue(maxsize=self.qsize)
        self.q_out: queue.Queue = queue.Queue(maxsize=self.qsize)
        self.q_mid: queue.Queue = queue.Queue(maxsize=2)
        self.summary = StreamSummary()
        self.times = {k: _Reservoir() for k in (*STEPS, "pipeline", "decode", "encode", "latency")}
        self.lock = threading.Lock()
        self.frames_in = self.dropped = self.frames_out = 0
        self.error: BaseException | None = None
        self.t_warm: float | None = None
        self.n_warm = 0
        self.t_last: float | None = None
        self.tids: dict = {}
        self.cpu_end: dict = {}
        self.stop = threading.Event()
        self.pid: int | None = None
        self.threads: dict = {}
        self.t_start = self.cpu0 = self.ff0 = self.main_cpu0 = self.last_report = 0.0
        self.last_out = 0

    def run(self) -> StreamSummary:
        """Start the threads, edit every frame in this thread, stop the threads; the summary.

        Raises the first error of any thread (after all of them ended and the source and the editor
        were closed).
        """
        warm_up = getattr(self.editor, "warm_up", None)  # an editor of one's own may have none
        if warm_up is not None:
            try:
                warm_up()  # before the source's first frame: a live one would drop frames meanwhile
            except BaseException:
                self.source.close()
                self.editor.close()
                raise
        self._start()
        try:
            self._compose_all()
        except BaseException:
            self.stop.set()
            raise
        finally:
            self._shut_down()
        if self.error is not None:
            raise self.error
        return self._finish()

    def _enter(self, role: str) -> None:
        """A worker thread starts: note its native id (the CPU split) and give it its native name (``top -H``)."""
        self.tids[role] = threading.get_native_id()
        name_this_thread()

    # ------------------------------------------------------------------------------- decode thread

    def _read(self) -> None:
        """Decode thread: the source's frames into ``q_in`` until it ends or the run stops."""
        self._enter("decode")
        try:
            while not self.stop.is_set():
                t0 = time.perf_counter()
                frame = self.source.read()
                dt = time.perf_counter() - t0 - getattr(self.source, "last_wait", 0.0)  # pacing is not decoding
                if frame is None:
                    break
                item = (time.perf_counter(), frame)  # delivered: a camera's frame exists from here on
                with self.lock:
                    self.frames_in += 1
                    if self.frames_in > self.warmup:
                        self.times["decode"].add(1000 * dt)
                if self.source.live:
                    self._put_dropping_oldest(item)
                else:
                    self._put_waiting(item)
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            self._fail(exc)
        finally:
            self.cpu_end["decode"] = time.thread_time()
            self.q_in.put(_END)  # never dropped: the pipeline drains the queue

    def _put_dropping_oldest(self, item: tuple) -> None:
        """A live source never waits: while ``q_in`` is full its oldest frame is dropped (and counted)."""
        while True:
            try:
                self.q_in.put_nowait(item)
                return
            except queue.Full:
                try:
                    self.q_in.get_nowait()  # the oldest frame goes: lower latency than dropping the newest
                    with self.lock:
                        self.dropped += 1
                except queue.Empty:
                    pass

    def _put_waiting(self, item: tuple) -> None:
        """Any other source waits until the pipeline takes the frame (or the run stops)."""
        while not self.stop.is_set():
            try:
                self.q_in.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    # ----------------------------------------------------------------------- the pipeline's stages

    def _analyse(self) -> None:
        """Stage-1 thread (``overlap``): landmarks and fit of each frame of ``q_in``, into ``q_mid``."""
        self._enter("fit")
        try:
            while True:
                item = self.q_in.get()
                if item is _END:
                    break
                if self.error is None and not self.stop.is_set():
                    t_cap, frame = item
                    self.q_mid.put((t_cap, self.editor.analyse(frame)))
        except BaseException as exc:  # noqa: BLE001
            # Stop, but do not drain q_in here: the shutdown drains it until the reader has ended, and a
            # drain here could lose the reader's end marker to the shutdown's and wait for ever.
            self._fail(exc)
            self.stop.set()
        finally:
            self.cpu_end["fit"] = time.thread_time()
            self.q_mid.put(_END)

    def _compose_all(self) -> None:
        """This thread: stage 2 of each frame (both stages without ``overlap``), counted, handed to the writer."""
        q_work = self.q_mid if self.overlap else self.q_in
        index = 0
        while True:
            item = q_work.get()
            if item is _END or self.error is not None:
                break
            t_cap, work = item
            res = self.editor.compose(work) if self.overlap else self.editor.process(work)
            index += 1
            self._count_edited(index, res)
            if self.on_frame is not None:
                self.on_frame(index - 1, res)
            self.q_out.put((t_cap, res.image))
            self._report_progress()

    def _count_edited(self, index: int, res: FrameResult) -> None:
        """Count frame number ``index`` (1-based) as edited or passed through; its step times after warmup."""
        dt = sum(res.ms.values())
        s = self.summary
        if res.face:
            s.edited += 1
        else:
            s.passed_through += 1
            s.low_confidence += res.reason.startswith("landmark confidence")
        if index > self.warmup:
            for k, v in res.ms.items():
                self.times[k].add(v)
            self.times["pipeline"].add(dt)

    def _report_progress(self) -> None:
        """A progress line (and a memory sample) when ``settings.report_every`` seconds have passed."""
        now = time.perf_counter()
        every = self.settings.report_every
        if not (every and self.report is not None and now - self.last_report >= every):
            return
        with self.lock:
            out = self.frames_out
        fps = (out - self.last_out) / (now - self.last_report)
        self.last_out, self.last_report = out, now
        self.summary.rss_mb.append((now - self.t_start, rss_mb()))
        self.report(_line(now - self.t_start, fps, (self.frames_in, self.frames_out, self.dropped), self.times,
                          self.q_in.qsize(), self.qsize, self.summary.rss_mb[-1][1], self.tids, self.pid))

    # ------------------------------------------------------------------------------- encode thread

    def _write(self) -> None:
        """Encode thread: the frames of ``q_out`` to the sink (timed) until the end marker."""
        self._enter("encode")
        try:
            while True:
                item = self.q_out.get()
                if item is _END:
                    break
                t_cap, image = item
                t0 = time.perf_counter()
                if self.sink is not None and self.error is None:
                    self.sink.write(image)
                t1 = time.perf_counter()
                self._count_written(t1 - t0, t1 - t_cap)
        except BaseException as exc:  # noqa: BLE001
            self._fail(exc, drain=self.q_out)  # unblock the pipeline
        finally:
            self.cpu_end["encode"] = time.thread_time()

    def _count_written(self, dt: float, latency: float) -> None:
        """Count one frame out that took ``dt`` seconds to write, ``latency`` seconds after its capture; note
        the time of the warmup-th and the last."""
        with self.lock:
            self.frames_out += 1
            n = self.frames_out
            now = time.perf_counter()
            self.t_last = now
            if n == self.warmup:
                self.t_warm, self.n_warm = now, n
            if n > self.warmup:
                self.times["encode"].add(1000 * dt)
                self.times["latency"].add(1000 * latency)

    # ------------------------------------------------------------------------------ start and end

    def _fail(self, exc: BaseException, drain: queue.Queue | None = None) -> None:
        """Keep the first error; with ``drain``: stop the run and empty that queue up to its end marker."""
        self.error = self.error or exc
        if drain is not None:
            self.stop.set()
            while drain.get() is not _END:
                pass

    def _start(self) -> None:
        """Note the CPU counters and start the decode, encode (and stage-1) threads."""
        self.tids["render"] = threading.get_native_id()
        proc = getattr(self.sink, "_proc", None)  # VideoEncoder's ffmpeg process, for the CPU split
        self.pid = getattr(proc, "pid", None)
        self.t_start = time.perf_counter()
        self.cpu0 = _cpu_seconds("/proc/self/stat")
        self.ff0 = _cpu_seconds(f"/proc/{self.pid}/stat") if self.pid else 0.0
        self.main_cpu0 = time.thread_time()
        self.threads = {"decode": threading.Thread(target=self._read, name="workbench-decode", daemon=True),
                        "encode": threading.Thread(target=self._write, name="workbench-encode", daemon=True)}
        if self.overlap:
            self.threads["fit"] = threading.Thread(target=self._analyse, name="workbench-fit", daemon=True)
        for t in self.threads.values():
            t.start()
        self.last_report, self.last_out = self.t_start, 0
        self.summary.rss_mb.append((0.0, rss_mb()))

    def _shut_down(self) -> None:
        """Stop the threads and close the source and the editor.

        Drains ``q_in`` (and ``q_mid``) so that the reader (and the analyser) can post their end
        markers, then ends the writer.
        """
        self.stop.set()
        producers = [t for k, t in self.threads.items() if k != "encode"]
        queues = (self.q_in, self.q_mid) if self.overlap else (self.q_in,)
        while any(t.is_alive() for t in producers):
            for q in queues:
                try:
                    q.get(timeout=0.02)
                except queue.Empty:
                    pass
        self.q_out.put(_END)
        for t in self.threads.values():
            t.join()
        self.source.close()
        self.editor.close()

    def _finish(self) -> StreamSummary:
        """The summary's counts, FPS, medians, CPU split and memory; the final report."""
        t_end = time.perf_counter()
        s = self.summary
        s.frames_in, s.dropped, s.frames_out = self.frames_in, self.dropped, self.frames_out
        s.source_late = int(getattr(self.source, "late", 0))
        s.seconds = (self.t_last or t_end) - self.t_start
        if self.t_warm is not None and self.frames_out > self.n_warm:
            s.fps = (self.frames_out - self.n_warm) / max(self.t_last - self.t_warm, 1e-9)
        else:
            s.fps = self.frames_out / max(s.seconds, 1e-9)
        for k, r in self.times.items():
            if r.values:
                v = np.fromiter(r.values, float)
                s.ms[k] = float(np.median(v))
                s.ms_p90[k] = float(np.percentile(v, 90))
        lat = np.fromiter(self.times["latency"].values, float)
        if lat.size:  # in frames of the source's clock: what a viewer of a live feed sees
            s.latency_frames = (float(np.median(lat)) * self.source.fps / 1000,
                                float(np.percentile(lat, 95)) * self.source.fps / 1000)
        s.cpu = self._cpu_split()
        s.rss_mb.append((t_end - self.t_start, rss_mb()))
        s.peak_rss_mb = peak_rss_mb()
        if self.report is not None:
            self.report(final_report(s))
        return s

    def _cpu_split(self) -> dict:
        """CPU seconds of the run by thread and of the encoder process (:attr:`StreamSummary.cpu`)."""
        total = _cpu_seconds("/proc/self/stat") - self.cpu0
        main = time.thread_time() - self.main_cpu0
        dec, enc, fit = (self.cpu_end.get(k, 0.0) for k in ("decode", "encode", "fit"))
        ff = (_cpu_seconds(f"/proc/{self.pid}/stat") - self.ff0) if self.pid else 0.0
        return {"decode": dec, "landmarks+fit": fit, "render+bg": main, "encode": enc, "encoder_process": ff,
                "other": max(total - dec - main - enc - fit, 0.0), "total": total}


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
    return StreamRunner(source, editor, sink, settings=settings, report=report, warmup=warmup, on_frame=on_frame,
                        overlap=overlap).run()


def stream_edit(edit_path, input_spec, output=None, *, settings: StreamSettings = StreamSettings(),
                realtime: bool = False, preview: bool = False, max_frames: int | None = None, model=None,
                report=print) -> StreamSummary:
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

    The output's encoding is ``settings``' (:meth:`StreamSettings.encoder_options`).
    """
    from workbench.model.sfm import load_model
    from workbench.stream.sources import open_stream
    from workbench.transfer.identity_edit import load_identity_edit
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
            enc = VideoEncoder(output, source.fps, (source.width, source.height), **settings.encoder_options(),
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
