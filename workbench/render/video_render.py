"""Rendering an edit into a whole video, streaming (paper sec. 8).

Two passes over the video: the first builds the mean isomap from up to
``mean_frames`` frames spread over the video; the second reads, re-renders
and encodes one frame at a time, so memory does not grow with the video's
length. Frames without a fit (or that cannot be decoded) pass through
unedited and are reported.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from workbench.core.errors import InputFileError
from workbench.fitting.performance import Performance, check_match
from workbench.protocols import Warper2D  # noqa: F401  (its home before workbench.protocols)
from workbench.render.background import VideoAnchors
from workbench.render.compose import FaceRenderer, MeanIsomap, RenderSettings, facing_weight
from workbench.render.isomap import extract_isomap, fill_holes
from workbench.video.encode import check_room
from workbench.video.io import FrameSource


@dataclass
class RenderSummary:
    """What :func:`render_video` did.

    Attributes
    ----------
    frames : int
    edited : int
        Frames re-rendered.
    passed_through : dict
        Frame index -> why it was written unedited.
    hidden_fraction : float
        Share of rendered face pixels that came from the mean isomap (hidden in their frame).
    ms : dict
        Mean milliseconds per frame of each step (decode, background, render, encode).
    """

    frames: int = 0
    edited: int = 0
    passed_through: dict = field(default_factory=dict)
    hidden_fraction: float = 0.0
    ms: dict = field(default_factory=dict)


class _ImageOutput:
    """Writes the one frame of a photo to an image file atomically (the photo counterpart of VideoEncoder)."""

    def __init__(self, path):
        from workbench.core.io import atomic_path

        self._ctx = atomic_path(path)
        self._tmp = self._ctx.__enter__()
        self.path = path

    def write(self, frame: np.ndarray) -> None:
        if not cv2.imwrite(str(self._tmp), frame):
            raise InputFileError(self.path, "cannot write an image of this type")

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self._ctx.__exit__(exc_type, exc, tb)


def _output(output, src: FrameSource, lossless: bool, audio: bool = True):
    """The sink for rendered frames: an image file for a photo, else a video encoder."""
    from pathlib import Path

    from workbench.video.encode import VideoEncoder

    if src.is_image:
        if Path(output).suffix.lower() not in (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp"):
            raise InputFileError(output, "the input is a photo: write the result to an image file (.png, .jpg)")
        return _ImageOutput(output)
    return VideoEncoder(output, src.fps, (src.width, src.height), lossless=lossless,
                        audio_from=src.path if audio else None)


def isomap_rows(perf: Performance, max_frames: int = 60) -> set:
    """The rows whose frames make the mean isomap: up to ``max_frames`` trusted ones, spread evenly."""
    valid = np.flatnonzero(perf.trusted)
    return set(valid[np.linspace(0, valid.size - 1, min(max_frames, valid.size)).round().astype(int)].tolist()) \
        if valid.size else set()


def accumulate_isomap(src: FrameSource, perf: Performance, texcoords: np.ndarray, size: int, rows: set, *,
                      frames: tuple | None = None) -> MeanIsomap:
    """The isomaps of ``rows`` (within ``frames``, default all) added up: one part of a mean isomap.

    Parts of one video add up (:meth:`MeanIsomap.merge`), so chunks can make theirs apart. Only the
    frames of ``rows`` are converted from the decoder (:meth:`FrameSource.frames_tolerant` ``only=``).
    """
    first = perf.first_frame
    a, b = (0, perf.n_frames) if frames is None else frames
    acc = MeanIsomap(size)
    for i, frame in src.frames_tolerant(first + a, first + b, only={first + t for t in rows}):
        if frame is None:
            continue
        X = perf.camera_vertices(i - first)
        iso, mask = extract_isomap(frame, X, perf.project(X), perf.triangles, texcoords, size)
        acc.add(iso, mask, facing_weight(X, perf.triangles, texcoords, size))
    return acc


def finish_isomap(acc: MeanIsomap) -> tuple[np.ndarray, np.ndarray]:
    """The hole-free mean isomap (S, S, 3) float32 and the texels ever seen (S, S) bool."""
    mean, seen = acc.result()
    return fill_holes(mean, seen, erode=1, smooth=2.0), seen


def mean_isomap(src: FrameSource, perf: Performance, texcoords: np.ndarray, size: int, *,
                max_frames: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """The video's visibility-weighted mean isomap (hole-free) and the texels ever seen.

    Uses up to ``max_frames`` trusted frames spread evenly over the video (:func:`isomap_rows`).
    """
    rows = isomap_rows(perf, max_frames)
    if not rows:
        raise InputFileError(src.path, "no frame has a fit: nothing to render")
    return finish_isomap(accumulate_isomap(src, perf, texcoords, size, rows))


# Stays whole (about 105 lines): the second pass over the video, decode -> render -> encode in one loop
# with its per-frame reasons and summary; the per-frame work itself is FaceRenderer and VideoAnchors.
def render_video(src: FrameSource, perf: Performance, output, *, texcoords: np.ndarray, edit=None,
                 settings: RenderSettings = RenderSettings(), background: str = "warp", method: str = "3d",
                 lossless: bool = False, frames: tuple | None = None, progress=None,
                 force: bool = False, warm: int = 0, isomap: np.ndarray | None = None,
                 audio: bool = True, footage_checked: bool = False) -> RenderSummary:
    """Render the edited face into every frame and encode the result.

    Parameters
    ----------
    src : FrameSource
        The video the Performance was fitted on.
    perf : Performance
    output : path-like
        Video file (.mp4, H.264) or a folder (PNG sequence); an image file when ``src`` is a photo.
    texcoords : (N, 2) float
        The model's texture coordinates.
    edit : IdentityEdit, optional
        None renders the fit itself (a round trip).
    settings : RenderSettings
    background : {"warp", "none"}
        "warp": the background around the face follows its outline (the MLS warp of
        :meth:`FaceRenderer.render` with the SIFT/Lucas-Kanade anchors of
        :class:`workbench.render.background.BackgroundAnchors`).
    method : str
        "3d" (ours), or the name of a 2D warper plugin (``workbench.warpers_2d``), e.g. "2d-mls", the
        paper's 2D baseline (MLS warp from the landmarks to the edited landmarks), or "2d-tps".
    lossless : bool
    frames : (start, stop), optional
        Render only these rows of the Performance (default all).
    progress : callable, optional
        Called once per frame.
    force : bool
        Render even if ``src`` is not the footage the Performance was fitted on (:func:`check_match`).
    warm : int
        With ``frames``: the background anchors first follow this many frames before ``start`` (not
        written), so that a chunk of a video starts from settled anchors (:mod:`workbench.batch.chunks`).
    isomap : (S, S, 3) float32, optional
        The video's mean isomap (:func:`mean_isomap`), where the caller has it (every chunk of a video
        shares one); default computed here.
    audio : bool
        Carry the input's audio over (a chunk of a video carries none: the joined video gets it).
    footage_checked : bool
        The caller has checked that ``src`` is the Performance's footage (:func:`check_match` reads 8
        frames, seconds on a long video: a chunked render checks once, not in every chunk).
    """
    start, stop = (0, perf.n_frames) if frames is None else (frames[0], min(frames[1], perf.n_frames))
    if not src.is_image:  # before any work (even the footage check's seeks), not when the disk fills
        check_room(output, (src.width, src.height), stop - start, lossless=lossless)
    first = perf.first_frame if footage_checked else check_match(src, perf, force=force)
    perf = perf.smoothed(settings.sigma_for(perf))
    summary = RenderSummary()
    f, c = perf.focal, perf.principal_point
    size = settings.size_for(src.height)
    ms = {"decode": 0.0, "background": 0.0, "render": 0.0, "encode": 0.0}
    renderer = warper = None
    anchors = VideoAnchors()
    if method == "3d":
        mean = mean_isomap(src, perf, texcoords, size)[0] if isomap is None else isomap
        renderer = FaceRenderer(perf.triangles, texcoords, mean, settings)
    else:
        from workbench.plugins import load

        from workbench.render.propagate import propagate_edit

        warper = load("workbench.warpers_2d", method, Warper2D)  # names the installed ones if unknown
        if edit is None:
            raise InputFileError(output, f"the 2D warp {method!r} needs an edit")
    I_hat = None if edit is None else edit.edited_identity_vertices
    B_hat = None if edit is None else edit.edited_expression_basis
    hidden = covered = 0
    last = None
    t_dec = time.perf_counter()
    warm = min(int(warm), start) if background == "warp" and I_hat is not None and renderer is not None else 0
    with _output(output, src, lossless, audio) as enc:
        for i, frame in src.frames_tolerant(first + start - warm, first + stop):
            t = i - first
            if t < start:  # a warm-up frame: the anchors follow it, nothing is written
                if frame is not None and perf.trusted[t]:
                    anchors.update(frame, perf.project(perf.camera_vertices(t)))
                t_dec = time.perf_counter()
                continue
            ms["decode"] += time.perf_counter() - t_dec
            summary.frames += 1
            if frame is None:
                summary.passed_through[t] = "could not be decoded: the previous frame is repeated"
                out = last if last is not None else np.zeros((src.height, src.width, 3), np.uint8)
            elif not perf.trusted[t]:  # no fit, or landmarks not to be trusted: leave the frame as it was
                summary.passed_through[t] = perf.untrusted_reason(t)
                out = frame
            elif warper is not None:
                target = propagate_edit(edit.landmarks, edit.edited_landmarks, perf.landmarks[t])
                t1 = time.perf_counter()
                out = warper.warp(frame, perf.landmarks[t], target)
                ms["render"] += time.perf_counter() - t1
                summary.edited += 1
            else:
                X = perf.camera_vertices(t)
                X_hat = X if I_hat is None else perf.camera_vertices(t, I_hat, B_hat)
                t1 = time.perf_counter()
                uv = perf.project(X)
                pts = None
                if background == "warp" and I_hat is not None:
                    pts = anchors.update(frame, uv)
                t2 = time.perf_counter()
                if settings.mode == "isomap":
                    renderer.set_frame_isomap(frame, X, uv)
                res = renderer.render(frame, X, X_hat, f, c, anchors=pts)
                t3 = time.perf_counter()
                ms["background"] += t2 - t1 + res.background_ms / 1000
                ms["render"] += t3 - t2 - res.background_ms / 1000
                out = res.image
                hidden += res.hidden_pixels
                covered += int(res.face_mask.sum())
                summary.edited += 1
            t3 = time.perf_counter()
            enc.write(out)
            ms["encode"] += time.perf_counter() - t3
            last = out
            if progress is not None:
                progress()
            t_dec = time.perf_counter()
    n = max(summary.frames, 1)
    summary.ms = {k: 1000 * v / n for k, v in ms.items()}
    summary.hidden_fraction = hidden / max(covered, 1)
    return summary
