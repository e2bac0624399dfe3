"""Streaming edits: an identity edit made on one video applied to a live stream of the same person.

Per frame, with the identity fixed (the edit's I, and its I^ for the edited
face), :class:`StreamEditor` runs

1. ``landmarks``: :class:`workbench.fitting.landmarks.LandmarkTracker` (the
   detector only when the track is lost);
2. ``fit``: expression and pose, :class:`workbench.fitting.fit.FrameFitter`
   (the per-frame step of the offline fit, warm-started from the previous
   frame with its causal temporal prior);
3. ``background`` (optional): :class:`workbench.render.background.BackgroundAnchors`
   tracked, and the warp around the face's outlines, which the renderer samples with the face
   (:func:`workbench.render.background.background_map`);
4. ``render``: :class:`workbench.render.compose.FaceRenderer` (direct mode).

Sketch mapping and deformation transfer are not per-frame work: the edit
file holds their result (I^, and the carried-over expression shapes if any),
computed once.

The offline renderer builds a mean isomap from 60 frames spread over the
whole video before it renders; a stream has no whole video. Here the mean
isomap starts from the first frame with a face (its visible texels, holes
filled from the nearest seen texel; about 150 ms once, at 512x512) and more
frames are folded into it as the stream goes on, at geometrically spaced
frames (``mean_every`` x 1, 3, 7, 15, ... frames later) until
``mean_frames`` frames are in. Those updates run on a worker thread and the
renderer switches to the new mean when it is ready, so they never stall a
frame; over a long stream their cost vanishes. Direct mode reads the mean
only for face pixels hidden in their own frame (about 0.1 % of them on the
demo), so an early, rough mean costs little.

:func:`run_stream` runs a :class:`StreamEditor` between a source and a sink
with decoding and encoding in their own threads (the H.264 encoder is
additionally an ffmpeg process), connected by bounded queues: a live source
never waits, and when the pipeline is slower, the oldest queued frame is
dropped and counted; a file read as fast as possible waits instead and
loses nothing. Once a second it reports the achieved FPS, per-step times,
the CPU split over the threads, queue fill, drops and resident memory.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import cv2
import numpy as np

from workbench.core.errors import InputFileError
from workbench.fitting.performance import LOW_CONFIDENCE
from workbench.stream.sources import FrameStream

STEPS = ("landmarks", "fit", "background", "render", "mean_isomap")


@dataclass(frozen=True)
class StreamSettings:
    """Settings of :class:`StreamEditor` and :func:`run_stream`.

    Attributes
    ----------
    background : {"none", "warp"}
        The paper's background optimisation (MLS warp following the face outline) or none.
    basis : {"extended", "sfm"}
        Expression basis of the per-frame fit (as in ``workbench fit``).
    detector : str or None
        Landmark-detector plugin (default: :data:`workbench.fitting.pipeline.DEFAULT_DETECTOR`).
    focal : float or None
        Focal length (px) of the stream's camera; None: the longer image side (the identity
        fit's prior, a 53 degree field of view).
    mean_every : int
        Fold frames into the mean isomap ``mean_every`` x (2^k - 1) frames after the first (k = 1, 2, ...) ...
    mean_frames : int
        ... until this many are in (the offline renderer uses 60 spread over the video).
    queue_size : int
        Frames the decode -> pipeline and pipeline -> encode queues hold at most.
    report_every : float
        Seconds between progress reports (0: none).
    """

    background: str = "none"
    basis: str = "extended"
    detector: str | None = None
    focal: float | None = None
    mean_every: int = 30
    mean_frames: int = 12
    queue_size: int = 4
    report_every: float = 1.0


@dataclass
class FrameResult:
    """What :meth:`StreamEditor.process` did with one frame.

    Attributes
    ----------
    image : (h, w, 3) uint8
        The output frame (the input itself when no face was found).
    face : bool
        A face was tracked and the edit rendered.
    ms : dict
        Milliseconds per step (keys of :data:`STEPS` that ran).
    reason : str
        Why the frame passed through unedited (empty when ``face``).
    fit : FrameFit or None
        The frame's pose and expression.
    landmarks : (68, 2) float or None
        The tracked landmarks.
    """

    image: np.ndarray
    face: bool
    ms: dict
    reason: str = ""
    fit: object = None
    landmarks: np.ndarray | None = None


class StreamEditor:
    """The per-frame pipeline of a stream with the identity fixed.

    Parameters
    ----------
    model : FaceModel
    edit : IdentityEdit
        I (``identity_vertices``), I^ and optionally the carried-over expression shapes
        (E, N, 3); checked against ``model`` (:func:`check_edit`).
    size : (2,) int
        (width, height) of the stream's frames.
    settings : StreamSettings
    detector : LandmarkDetector, optional
        Default: the ``dlib`` plugin.
    edit_path : path-like, optional
        Named in error messages.
    """

    def __init__(self, model, edit, size: tuple, settings: StreamSettings = StreamSettings(), *,
                 detector=None, edit_path=None):
        from workbench.fitting.fit import FrameFitter
        from workbench.fitting.landmarks import LandmarkTracker, reference_shape
        from workbench.fitting.pipeline import default_detector
        from workbench.model.expressions import expression_basis
        from workbench.render.compose import RenderSettings

        from workbench.transfer.edit import check_edit

        check_edit(edit, model, edit_path or "identity edit")
        if settings.background not in ("none", "warp"):
            raise ValueError(f"background must be 'none' or 'warp', got {settings.background!r}")
        self.model, self.edit, self.settings = model, edit, settings
        self.width, self.height = int(size[0]), int(size[1])
        basis = expression_basis(model, settings.basis)
        B = np.asarray(basis.shapes, np.float64)
        B_hat = B if edit.edited_expression_basis is None else np.asarray(edit.edited_expression_basis, np.float64)
        if B_hat.shape != B.shape:
            raise InputFileError(edit_path or "identity edit",
                                 f"its expression shapes are {B_hat.shape} but the {settings.basis!r} basis is "
                                 f"{B.shape}: pass the basis the edit was made with")
        self.focal = float(settings.focal or max(self.width, self.height))
        self.c = np.array([(self.width - 1) / 2.0, (self.height - 1) / 2.0])
        self.tracker = LandmarkTracker(detector or default_detector(settings.detector), reference_shape(model))
        self._last_points = None
        self.fitter = FrameFitter(model, basis, self.focal, self.c, identity_vertices=edit.identity_vertices,
                                  detector=self.tracker.detector.name)
        self.I = np.asarray(edit.identity_vertices, np.float64)
        self.I_hat = np.asarray(edit.edited_identity_vertices, np.float64)
        E = B.shape[0]
        # One (E, 3N) matrix product per mesh per frame.
        self._B = B.reshape(E, -1)
        self._B_hat = B_hat.reshape(E, -1)
        self.F = np.asarray(model.triangles, np.int64)
        self.texcoords = np.asarray(model.texcoords, np.float64)
        self.render_settings = RenderSettings(mode="direct")
        self.isomap_size = self.render_settings.size_for(self.height)
        self.renderer = None
        self._mean = None
        self._mean_added = 0
        self._next_mean = 0
        self._faces = 0
        self._pending = None
        self._worker = None
        from workbench.render.background import VideoAnchors

        self.anchors = VideoAnchors()  # background anchors, started on the first face frame
        self.frames = 0
        self.edited = 0

    def meshes(self, fit) -> tuple[np.ndarray, np.ndarray]:
        """Camera-space original and edited meshes (N, 3) of a :class:`FrameFit`."""
        N = self.I.shape[0]
        e = fit.expression
        V = self.I + (e @ self._B).reshape(N, 3)
        Vh = self.I_hat + (e @ self._B_hat).reshape(N, 3)
        R, t = fit.rotation, fit.translation
        return V @ R.T + t, Vh @ R.T + t

    def _project(self, X: np.ndarray) -> np.ndarray:
        return self.focal * X[:, :2] / X[:, 2:3] + self.c

    def _add_to_mean(self, frame: np.ndarray, X: np.ndarray):
        """Fold one frame into the running mean isomap; a renderer using the new mean (worker thread)."""
        from workbench.render.compose import FaceRenderer, MeanIsomap, facing_weight
        from workbench.render.isomap import extract_isomap, fill_holes

        S = self.isomap_size
        if self._mean is None:
            self._mean = MeanIsomap(S)
        iso, mask = extract_isomap(frame, X, self._project(X), self.F, self.texcoords, S)
        self._mean.add(iso, mask, facing_weight(X, self.F, self.texcoords, S))
        mean, seen = self._mean.result()
        if not seen.any():
            return None
        return FaceRenderer(self.F, self.texcoords, fill_holes(mean, seen, erode=1, smooth=2.0),
                            self.render_settings)

    def _maintain_mean(self, frame: np.ndarray, X: np.ndarray) -> bool:
        """Start the first mean isomap (synchronously) or a due update (on the worker); True if synchronous."""
        if self._pending is not None and self._pending.done():
            renderer = self._pending.result()
            self._pending = None
            if renderer is not None:
                self.renderer = renderer
        if self.renderer is None:
            self.renderer = self._add_to_mean(frame, X)
            self._mean_added += 1
            self._next_mean = self._faces + self.settings.mean_every
            return True
        if (self._pending is None and self._mean_added < self.settings.mean_frames
                and self._faces >= self._next_mean):
            from concurrent.futures import ThreadPoolExecutor

            if self._worker is None:
                self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="workbench-mean-isomap")
            self._pending = self._worker.submit(self._add_to_mean, frame.copy(), X.copy())
            self._mean_added += 1
            self._next_mean = self._faces + self.settings.mean_every * 2 ** (self._mean_added - 1)
        return False

    def close(self) -> None:
        """Stop the mean-isomap worker."""
        if self._worker is not None:
            self._worker.shutdown(wait=True)
            self._worker = None

    def analyse(self, frame: np.ndarray) -> "FrameAnalysis":
        """Stage 1 of a frame: landmarks and the fit (tracker and fitter state; one thread at a time)."""
        if frame.shape[:2] != (self.height, self.width):
            raise ValueError(f"frame is {frame.shape[1]}x{frame.shape[0]}, the stream is {self.width}x{self.height}")
        self.frames += 1
        ms = {}
        t0 = time.perf_counter()
        tr = self.tracker.update(frame)
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        conf = self._confidence(tr)
        t1 = time.perf_counter()
        ms["landmarks"] = 1000 * (t1 - t0)
        if tr.points is None:
            self.fitter.reset()
            return FrameAnalysis(frame, gray, None, None, None, None, ms, tr.reason)
        if conf < LOW_CONFIDENCE:  # passed through unedited, as an offline render would
            return FrameAnalysis(frame, gray, None, None, None, None, ms,
                                 f"landmark confidence {conf:.2f} is below {LOW_CONFIDENCE:.2f}", conf)
        fit = self.fitter.fit(tr.points)
        X, X_hat = self.meshes(fit)
        ms["fit"] = 1000 * (time.perf_counter() - t1)
        return FrameAnalysis(frame, gray, tr.points, fit, X, X_hat, ms, confidence=conf)

    def _confidence(self, tr) -> float:
        """Causal landmark confidence of a :class:`TrackResult` against the last frame's (0 without a face)."""
        from workbench.fitting.landmarks import confidence_from, nonrigid_motion, shape_residual

        points = tr.points
        last, self._last_points = self._last_points, points
        if points is None:
            return 0.0
        motion = 0.0 if last is None else float(nonrigid_motion(np.stack([last, points]), causal=True)[1])
        return float(confidence_from(motion, shape_residual(points, self.tracker.reference), tr.support,
                                     causal=True))

    def compose(self, a: "FrameAnalysis") -> FrameResult:
        """Stage 2 of a frame: mean isomap upkeep, background warp, rendering (renderer and anchor state)."""
        ms = dict(a.ms)
        if a.fit is None:
            return FrameResult(a.frame, False, ms, a.reason)
        frame, X, X_hat = a.frame, a.X, a.X_hat
        t2 = time.perf_counter()
        self._faces += 1
        if self._maintain_mean(frame, X):
            t3 = time.perf_counter()
            ms["mean_isomap"] = 1000 * (t3 - t2)
            t2 = t3
        pts = None
        if self.settings.background == "warp":
            pts = self.anchors.update(a.gray, self._project(X))
            t3 = time.perf_counter()
            ms["background"] = 1000 * (t3 - t2)
            t2 = t3
        res = self.renderer.render(frame, X, X_hat, self.focal, self.c, anchors=pts)
        ms["render"] = 1000 * (time.perf_counter() - t2) - res.background_ms
        if pts is not None:
            ms["background"] += res.background_ms
        self.edited += 1
        return FrameResult(res.image, True, ms, fit=a.fit, landmarks=a.landmarks)

    def process(self, frame: np.ndarray) -> FrameResult:
        """Edit one ``(h, w, 3) uint8`` frame (both stages in this thread)."""
        return self.compose(self.analyse(frame))


@dataclass
class FrameAnalysis:
    """Stage 1's result for one frame (:meth:`StreamEditor.analyse`).

    Attributes
    ----------
    frame : (h, w, 3) uint8
    gray : (h, w) uint8
    landmarks : (68, 2) float or None
        Tracked landmarks; None without a face.
    fit : FrameFit or None
    X, X_hat : (N, 3) float or None
        Camera-space original and edited meshes.
    ms : dict
        ``landmarks`` and ``fit`` milliseconds.
    reason : str
        Why there is no face, or why it is not trusted.
    confidence : float
        Causal landmark confidence (:func:`workbench.fitting.landmarks.confidence_from`).
    """

    frame: np.ndarray
    gray: np.ndarray
    landmarks: np.ndarray | None
    fit: object
    X: np.ndarray | None
    X_hat: np.ndarray | None
    ms: dict
    reason: str = ""
    confidence: float = 0.0


# ------------------------------------------------------------------------------------------ running


def _proc_status_mb(key: str) -> float:
    """The ``key`` line (a size in kB) of /proc/self/status, in MiB; NaN where there is none (not Linux)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def rss_mb() -> float:
    """Resident set size of this process now, MiB (Linux /proc; NaN elsewhere)."""
    return _proc_status_mb("VmRSS")


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (VmHWM), MiB."""
    peak = _proc_status_mb("VmHWM")
    if not np.isnan(peak):
        return peak
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cpu_seconds(path: str) -> float:
    """utime + stime of a /proc stat file, seconds (0 if unreadable)."""
    try:
        with open(path) as fh:
            parts = fh.read().rsplit(")", 1)[1].split()
        return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


@dataclass
class StreamSummary:
    """What :func:`run_stream` did.

    Attributes
    ----------
    frames_in : int
        Frames the source delivered.
    frames_out : int
        Frames written to the sink (``frames_in - dropped``).
    dropped : int
        Frames dropped at the input queue (live source faster than the pipeline).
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
    edited: int = 0
    passed_through: int = 0
    low_confidence: int = 0
    seconds: float = 0.0
    fps: float = 0.0
    ms: dict = field(default_factory=dict)
    ms_p90: dict = field(default_factory=dict)
    cpu: dict = field(default_factory=dict)
    rss_mb: list = field(default_factory=list)
    peak_rss_mb: float = 0.0


_END = object()


class _Reservoir:
    """Per-step times kept for medians: the latest ``keep`` values (bounded, whatever the stream's length)."""

    def __init__(self, keep: int = 4096):
        self.values = deque(maxlen=keep)

    def add(self, v: float) -> None:
        self.values.append(v)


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


def _line(t, fps, state, times, qlen, qsize, rss, tids, pid) -> str:
    def last(k):
        v = times[k].values
        if not v:
            return "   -"
        recent = list(v)[-30:]
        return f"{np.median(recent):5.1f}"

    cpu = {k: _cpu_seconds(f"/proc/self/task/{tid}/stat") for k, tid in tids.items()}
    ff = f" ffmpeg {_cpu_seconds(f'/proc/{pid}/stat'):.1f}" if pid else ""
    return (f"[{t:6.1f}s] {fps:5.1f} FPS | in {state['in']} out {state['out']} dropped {state['dropped']} "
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
    return (f"stream: {s.frames_in} frames in, {s.frames_out} out, {s.dropped} dropped, {s.edited} edited, "
            f"{s.passed_through - s.low_confidence} without a face, {s.low_confidence} with low landmark confidence "
            f"(unedited); {s.fps:.1f} FPS over {s.seconds:.1f} s\n"
            f"  median ms per frame: {steps}; decode {ms.get('decode', float('nan')):.2f} and encode "
            f"{ms.get('encode', float('nan')):.2f} in their own threads\n"
            f"  CPU: {split} (process + encoder {busy:.1f}s over {s.seconds:.1f}s wall = "
            f"{busy / max(s.seconds, 1e-9):.2f} cores)\n"
            f"  memory: RSS {s.rss_mb[0][1]:.0f} MiB at start, {s.rss_mb[-1][1]:.0f} MiB at the end, "
            f"peak {s.peak_rss_mb:.0f} MiB")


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


class _Tee:
    def __init__(self, sinks):
        self.sinks = sinks
        self._proc = next((getattr(s, "_proc", None) for s in sinks if getattr(s, "_proc", None)), None)

    def write(self, frame):
        for s in self.sinks:
            s.write(frame)


class _Preview:
    """An OpenCV window (``q`` or Esc stops the stream)."""

    def __init__(self, name: str):
        self.title = f"workbench stream: {name}"
        try:
            cv2.namedWindow(self.title, cv2.WINDOW_NORMAL)
        except cv2.error as exc:
            raise InputFileError(name, "--preview needs an OpenCV build with GUI support (opencv-python, not "
                                       f"the headless wheel): {str(exc).strip().splitlines()[-1]}") from None

    def write(self, frame):
        cv2.imshow(self.title, frame)
        if cv2.waitKey(1) & 0xFF in (ord("q"), 27):
            raise KeyboardInterrupt


def edit_from_strokes(perf, strokes, model, *, frame: int | None = None):
    """Sketch mapping and deformation transfer of a stroke file on a fitted video: an IdentityEdit.

    What ``workbench edit PERF --strokes STROKES`` does (HMM matcher, ``dt`` transfer), in memory;
    the one-off work a stream's edit is made of.

    Parameters
    ----------
    perf : Performance
        The fit of the video the strokes were drawn on.
    strokes : path-like
        Stroke file (.json, docs/formats.md).
    model : FaceModel
    frame : int, optional
        Frame the strokes were drawn on (default: the stroke file's).
    """
    from workbench.sketch.edit import map_sketch
    from workbench.sketch.strokes import load_sketch
    from workbench.transfer.edit import transfer_edit

    sketch = load_sketch(strokes)
    t0 = sketch.frame if frame is None else int(frame)
    if not 0 <= t0 < perf.n_frames or not perf.valid[t0]:
        raise InputFileError(strokes, f"frame {t0} has no fit in the Performance")
    sk = map_sketch(perf.landmarks[t0], sketch)
    return transfer_edit(perf, t0, sk.landmarks, sk.edited_landmarks, sk.edited, model.boundary_loop,
                         meta={"sketch": str(strokes)})
