"""The per-frame editor of a stream (paper sec. 9.1, streaming): an identity edit applied frame by frame.

Per frame, with the identity fixed (the edit's I, and its I^ for the edited
face), :class:`StreamEditor` runs

1. ``landmarks``: :class:`workbench.fitting.tracking.LandmarkTracker` (the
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

:func:`workbench.stream.runner.run_stream` runs a :class:`StreamEditor` between a source and a
sink, with decoding and encoding in their own threads.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from workbench.core.camera import project, transform
from workbench.core.errors import InputFileError
from workbench.fitting.performance import LOW_CONFIDENCE

#: libx264 options over the ``superfast`` preset for a live output: the macroblock tree over a
#: 10-frame lookahead (veryfast's; it keeps the static background steady, the largest cut in
#: flicker measured), stronger deblocking (less flicker) and 8x8 intra partitions only (less CPU).
#: Chosen on d18 and d13 at 1080p so that every quality figure is at least veryfast / crf 18's
#: (docs/stream.md, "The encoder").
LIVE_X264_PARAMS = "mbtree=1:rc-lookahead=10:deblock=2,2:partitions=i8x8"

#: The per-frame steps: the keys of :attr:`FrameResult.ms` (milliseconds).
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
        Landmark-detector plugin (default: :data:`workbench.fitting.fit_video.DEFAULT_DETECTOR`).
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
    preset, crf, tune, x264_params
        libx264's settings for an H.264 output (:class:`workbench.video.encode.VideoEncoder`). The
        defaults, ``superfast`` / crf 17 with :data:`LIVE_X264_PARAMS`, take 0.65x the CPU of the
        offline renderer's ``veryfast`` / crf 18 at 1080p, with a higher round-trip PSNR and less
        flicker on d18 and on d13 at 1080p, for files 1.25-1.35x as large (docs/stream.md, "The
        encoder"). ``--preset ultrafast --tune zerolatency`` takes 0.4x, for 5 % more flicker;
        ``zerolatency`` writes each frame as it comes. :func:`encoder_choice` says what a preset
        or tune asked for gets.
    """

    background: str = "none"
    basis: str = "extended"
    detector: str | None = None
    focal: float | None = None
    mean_every: int = 30
    mean_frames: int = 12
    queue_size: int = 4
    report_every: float = 1.0
    preset: str = "superfast"
    crf: int = 17
    tune: str | None = None
    x264_params: str | None = LIVE_X264_PARAMS

    def encoder_options(self) -> dict:
        """The keyword arguments of :class:`~workbench.video.encode.VideoEncoder` for the output."""
        return {"preset": self.preset, "crf": self.crf, "tune": self.tune, "x264_params": self.x264_params}


def encoder_choice(preset: str | None = None, crf: int | None = None, tune: str | None = None,
                   x264_params: str | None = None) -> dict:
    """The encoder fields of :class:`StreamSettings` that a user's choice changes (None: not chosen).

    :data:`LIVE_X264_PARAMS` tune the shipped preset: a preset or tune asked for without
    ``x264_params`` is libx264's own (no params over it), so ``ultrafast`` / ``zerolatency``
    mean what libx264 says. ``x264_params="none"`` asks for no params over the shipped preset.

    Returns
    -------
    dict
        Keyword arguments for :class:`StreamSettings` (only those chosen, or implied by a choice).

    Examples
    --------
    >>> encoder_choice(preset="ultrafast")
    {'preset': 'ultrafast', 'x264_params': None}
    >>> encoder_choice(crf=20)
    {'crf': 20}
    """
    out = {k: v for k, v in (("preset", preset), ("crf", crf), ("tune", tune)) if v is not None}
    if x264_params is not None:
        out["x264_params"] = None if x264_params == "none" else x264_params
    elif preset is not None or tune is not None:
        out["x264_params"] = None
    if out.get("tune") == "none":
        out["tune"] = None
    return out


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
        from workbench.fitting.tracking import LandmarkTracker, reference_shape
        from workbench.fitting.fit_video import default_detector
        from workbench.model.expressions import expression_basis
        from workbench.render.compose import RenderSettings

        from workbench.transfer.identity_edit import check_edit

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
        return transform(V, R, t), transform(Vh, R, t)

    def _project(self, X: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) of camera-space points ``X`` (N, 3) (mm) with the stream's camera."""
        return project(X, self.focal, self.c)

    def _add_to_mean(self, frame: np.ndarray, X: np.ndarray):
        """Fold one frame into the running mean isomap; a renderer using the new mean (worker thread)."""
        from workbench.render.compose import MeanIsomap

        if self._mean is None:
            self._mean = MeanIsomap(self.isomap_size)
        return self._fold(self._mean, frame, X)

    def _fold(self, mean_isomap, frame: np.ndarray, X: np.ndarray):
        """Add ``frame``'s isomap (mesh ``X``) to ``mean_isomap``; a renderer with the new mean, or None."""
        from workbench.render.compose import FaceRenderer, facing_weight
        from workbench.render.isomap import extract_isomap, fill_holes

        S = self.isomap_size
        iso, mask = extract_isomap(frame, X, self._project(X), self.F, self.texcoords, S)
        mean_isomap.add(iso, mask, facing_weight(X, self.F, self.texcoords, S))
        mean, seen = mean_isomap.result()
        if not seen.any():
            return None
        return FaceRenderer(self.F, self.texcoords, fill_holes(mean, seen, erode=1, smooth=2.0),
                            self.render_settings)

    def warm_up(self) -> None:
        """Run a frame's fit, mean isomap, anchors and render once on a synthetic face (:func:`run_stream`
        calls it before the source starts).

        The first frame otherwise loads numba's compiled kernels and starts OpenCV's SIFT: about 0.5 s
        at 1080p with the background, against 0.14 s once they are loaded, so a 30 fps camera dropped
        its first dozen frames and the queues stayed full for seconds after. The stream's own state
        (tracker, fit, mean isomap, anchors) is left as it was.
        """
        from workbench.render.background import VideoAnchors
        from workbench.render.compose import MeanIsomap

        # The tracker's frontal reference shape, a third of the frame high, at the principal point.
        ref = self.tracker.reference
        points = (ref - ref.mean(0)) * (self.height / 3 / np.ptp(ref[:, 1])) + self.c
        fit = self.fitter.fit(points)
        self.fitter.reset()
        X, X_hat = self.meshes(fit)
        frame = np.random.default_rng(0).integers(0, 256, (self.height, self.width, 3), dtype=np.uint8)
        renderer = self._fold(MeanIsomap(self.isomap_size), frame, X)
        anchors = None
        if self.settings.background == "warp":
            warm, uv = VideoAnchors(), self._project(X)
            warm.update(frame, uv)  # the first frame starts the tracks, the second follows them
            anchors = warm.update(frame, uv)
        if renderer is not None:
            renderer.render(frame, X, X_hat, self.focal, self.c, anchors=anchors)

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
                from workbench.core.threads import name_this_thread

                self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="workbench-mean-isomap",
                                                  initializer=name_this_thread)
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
        """Stage 1 of a frame: landmarks, the fit and the background anchors (tracker, fitter and anchor
        state; one thread at a time).

        The anchors are tracked here rather than in :meth:`compose`: their optical flow needs only the
        frame and the fitted face, and stage 2 (the renderer) is the stream's critical path.
        """
        if frame.shape[:2] != (self.height, self.width):
            raise ValueError(f"frame is {frame.shape[1]}x{frame.shape[0]}, the stream is {self.width}x{self.height}")
        self.frames += 1
        ms = {}
        t0 = time.perf_counter()
        tr = self.tracker.update(frame)
        conf = self._confidence(tr)
        t1 = time.perf_counter()
        ms["landmarks"] = 1000 * (t1 - t0)
        if tr.points is None:
            self.fitter.reset()
            return FrameAnalysis(frame, None, None, None, None, ms, tr.reason)
        if conf < LOW_CONFIDENCE:  # passed through unedited, as an offline render would
            return FrameAnalysis(frame, None, None, None, None, ms,
                                 f"landmark confidence {conf:.2f} is below {LOW_CONFIDENCE:.2f}", conf)
        fit = self.fitter.fit(tr.points)
        X, X_hat = self.meshes(fit)
        t2 = time.perf_counter()
        ms["fit"] = 1000 * (t2 - t1)
        anchors = None
        if self.settings.background == "warp":
            anchors = self.anchors.update(frame, self._project(X))  # it makes the grey frame
            ms["background"] = 1000 * (time.perf_counter() - t2)
        return FrameAnalysis(frame, tr.points, fit, X, X_hat, ms, confidence=conf, anchors=anchors)

    def _confidence(self, tr) -> float:
        """Causal landmark confidence of a :class:`TrackResult` against the last frame's (0 without a face)."""
        from workbench.fitting.confidence import confidence_from, nonrigid_motion, shape_residual

        points = tr.points
        last, self._last_points = self._last_points, points
        if points is None:
            return 0.0
        motion = 0.0 if last is None else float(nonrigid_motion(np.stack([last, points]), causal=True)[1])
        return float(confidence_from(motion, shape_residual(points, self.tracker.reference), tr.support,
                                     causal=True))

    def compose(self, a: "FrameAnalysis") -> FrameResult:
        """Stage 2 of a frame: mean isomap upkeep, the background warp's map, rendering (renderer state)."""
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
        res = self.renderer.render(frame, X, X_hat, self.focal, self.c, anchors=a.anchors)
        ms["render"] = 1000 * (time.perf_counter() - t2) - res.background_ms
        if a.anchors is not None:  # the anchors' tracking (stage 1) and the warp's map (here)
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
    landmarks : (68, 2) float or None
        Tracked landmarks; None without a face.
    fit : FrameFit or None
    X, X_hat : (N, 3) float or None
        Camera-space original and edited meshes.
    ms : dict
        ``landmarks``, ``fit`` and (with the background warp) ``background`` milliseconds.
    reason : str
        Why there is no face, or why it is not trusted.
    confidence : float
        Causal landmark confidence (:func:`workbench.fitting.confidence.confidence_from`).
    anchors : (k, 2) float or None
        The background warp's anchors in this frame (:class:`workbench.render.background.VideoAnchors`);
        None without the warp or without a face.
    """

    frame: np.ndarray
    landmarks: np.ndarray | None
    fit: object
    X: np.ndarray | None
    X_hat: np.ndarray | None
    ms: dict
    reason: str = ""
    confidence: float = 0.0
    anchors: np.ndarray | None = None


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
    from workbench.sketch.sketch_edit import map_strokes
    from workbench.transfer.identity_edit import edit_identity

    return edit_identity(perf, map_strokes(perf, strokes, frame), model.boundary_loop, meta={"sketch": str(strokes)})
