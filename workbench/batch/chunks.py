"""One long video across workers: tracked and fitted in chunks, with one identity (paper sec. 4).

1. Each chunk ``[a, b)`` is tracked on its own worker (:func:`track_chunk`), starting ``warm`` frames
   early so that the tracker has settled by frame ``a`` (those frames are dropped) and one frame
   late (the confidence of frame ``b - 1`` looks at its successor).
2. The chunks' tracks are joined; the landmark confidence is computed again over the whole track,
   and the identity and focal length are fitted once, from keyframes chosen over the whole video
   (:func:`workbench.fitting.fit.fit_identity`).
3. Each chunk's frames are fitted on its own worker with that identity (:func:`fit_chunk`), again
   from ``warm`` frames early so that the temporal prior has settled.
4. The chunks are stitched into one Performance (:func:`fit_chunked`).

A render is chunked the same way (:func:`render_chunked`): each chunk adds up its share of the mean
isomap's frames, the shares are merged into the one mean isomap, each chunk is rendered on its own worker into a segment of one encoding (its background anchors first follow
``warm`` frames before it, not written), and the segments are joined without re-encoding, with the
input's audio (:func:`workbench.video.concat.concat_videos`).

The tracker follows the face its chunk starts on (the largest, or as ``face`` says) on every chunk.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["CHUNK_FRAMES", "WARM_FRAMES", "chunk_ranges", "track_chunk", "fit_chunk", "fit_chunked", "render_chunk",
           "render_chunked", "chunk_rows"]

#: Frames per chunk (``--chunk-frames``): a chunk of 720p tracks and fits in about 10 s on one core here,
#: long enough that the warm-up frames cost 1 %, short enough to spread a 10-minute video over 18 workers.
CHUNK_FRAMES = 1000
#: Frames a chunk starts early, for the tracker and the temporal prior to settle (dropped).
WARM_FRAMES = 10


def chunk_ranges(start: int, stop: int, chunk_frames: int = CHUNK_FRAMES) -> list:
    """``[(a, b), ...]`` covering ``start <= t < stop`` in chunks of at most ``chunk_frames``."""
    edges = list(range(start, stop, max(int(chunk_frames), 1))) + [stop]
    return list(zip(edges[:-1], edges[1:]))


def track_chunk(video: str, a: int, b: int, stop: int, *, warm: int = WARM_FRAMES, detector: str | None = None,
                face="largest"):
    """(On a worker) the :class:`~workbench.fitting.tracking.LandmarkTrack` of video frames ``a <= t < b``
    (rows from 0), tracked from ``a - warm`` to ``b + 1`` (within the video)."""
    from workbench.batch.tasks import worker_detector
    from workbench.fitting.tracking import track_frames
    from workbench.model.sfm import load_model
    from workbench.video.io import open_frames

    src = open_frames(video)
    a0, b1 = max(0, a - warm), min(b + 1, stop)
    track = track_frames(((i - a0, f) for i, f in src.frames_tolerant(a0, b1)), b1 - a0, worker_detector(detector),
                         load_model(), face=face)
    return track.rows(a - a0, b - a0)


def fit_chunk(ident, landmarks: np.ndarray, valid: np.ndarray, a: int, b: int, *, warm: int = WARM_FRAMES,
              basis: str = "extended"):
    """(On a worker) :func:`~workbench.fitting.fit.fit_frames` of whole-video rows ``a <= t < b``, started
    ``warm`` rows early; the dict of rows ``a``-``b``."""
    from workbench.fitting.fit import fit_frames
    from workbench.model.expressions import expression_basis
    from workbench.model.sfm import load_model

    model = load_model()
    a0 = max(0, a - warm)
    out = fit_frames(model, expression_basis(model, basis), ident, landmarks[a0:b], valid[a0:b])
    return {k: (v[a - a0:] if isinstance(v, np.ndarray) and k != "identity_vertices" else v) for k, v in out.items()}


def _identity(tracks: list, image_size: tuple, detector_name: str, basis: str = "extended"):
    """(On a worker) the joined track, its confidence over the whole video, and the identity fit."""
    from workbench.fitting.confidence import landmark_confidence
    from workbench.fitting.fit import fit_identity
    from workbench.fitting.tracking import LandmarkTrack, reference_shape
    from workbench.model.expressions import expression_basis
    from workbench.model.sfm import load_model

    model = load_model()
    track = LandmarkTrack.concatenate(tracks)
    track.confidence = landmark_confidence(track.landmarks, track.valid, reference_shape(model), track.support)
    ident = fit_identity(model, expression_basis(model, basis), track.landmarks, track.valid, image_size,
                         confidence=track.confidence, detector=detector_name)
    return track, ident


def fit_chunked(client, video: str | os.PathLike, *, frames: tuple | None = None,
                chunk_frames: int = CHUNK_FRAMES, warm: int = WARM_FRAMES, detector: str | None = None,
                face="largest", basis: str = "extended"):
    """Fit a long video on ``client``'s workers, chunk by chunk, with one identity: a Performance.

    Parameters
    ----------
    client : distributed.Client
    video : path-like
        A path every worker can read.
    frames : (start, stop), optional
    chunk_frames, warm : int
        Frames per chunk, and frames each chunk starts early (:data:`CHUNK_FRAMES`, :data:`WARM_FRAMES`).

    Returns
    -------
    Performance
        As :func:`workbench.fitting.fit_video.fit_file` makes it; ``meta["chunks"]`` lists the chunks.

    Raises
    ------
    InputFileError
        The file cannot be decoded, or no frame has a face.
    """
    from workbench.batch.engine import prepare
    from workbench.core.errors import InputFileError
    from workbench.core.io import check_frame_range
    from workbench.fitting.fit import assemble_performance
    from workbench.fitting.fit_video import DEFAULT_DETECTOR, track_meta
    from workbench.model.expressions import expression_basis
    from workbench.model.sfm import load_model
    from workbench.video.io import open_frames

    video = str(Path(video).resolve())
    prepare(client)
    src = open_frames(video)
    start, stop = check_frame_range(video, frames, src.frame_count)
    ranges = chunk_ranges(start, stop, chunk_frames)
    name = detector or DEFAULT_DETECTOR
    tracks = [client.submit(track_chunk, video, a, b, stop, warm=warm, detector=detector, face=face, pure=False)
              for a, b in ranges]
    both = client.submit(_identity, tracks, (src.width, src.height), name, basis, pure=False)
    track, ident = both.result()
    if not track.valid.any():
        raise InputFileError(video, f"no face found in any of its {stop - start} frames")
    L, valid = client.scatter([track.landmarks, track.valid], broadcast=True)
    rows = [(a - start, b - start) for a, b in ranges]
    parts = client.gather([client.submit(fit_chunk, ident, L, valid, a, b, warm=warm, basis=basis, pure=False)
                           for a, b in rows])
    joined = {k: np.concatenate([p[k] for p in parts]) for k in ("rotation", "translation", "expression",
                                                                 "landmark_vertices", "fitted_landmarks")}
    joined["identity_vertices"] = parts[0]["identity_vertices"]
    meta = dict(track_meta(src, start, stop, track, detector=name, face=face), chunks=[list(r) for r in ranges],
                chunk_warm_frames=warm)
    model = load_model()
    return assemble_performance(model, expression_basis(model, basis), ident, joined, track.landmarks, track.valid,
                                meta=meta, detector=name)


def _isomap_part(video: str, perf, texcoords: np.ndarray, size: int, sigma: float, rows: set, a: int, b: int):
    """(On a worker) rows ``a <= t < b``'s part of the video's mean isomap (a MeanIsomap)."""
    from workbench.render.video_render import accumulate_isomap
    from workbench.video.io import open_frames

    return accumulate_isomap(open_frames(video), perf.smoothed(sigma), texcoords, size, rows, frames=(a, b))


def _isomap(parts: list) -> np.ndarray:
    """(On a worker) the parts added up: the mean isomap, as :func:`~workbench.render.video_render.mean_isomap`
    makes it in one pass."""
    from workbench.render.video_render import finish_isomap

    acc = parts[0]
    for part in parts[1:]:
        acc.merge(part)
    return finish_isomap(acc)[0]


def render_chunk(video: str, perf, edit, segment: str, a: int, b: int, isomap: np.ndarray, *, warm: int = WARM_FRAMES,
                 mode: str = "direct", background: str = "warp") -> dict:
    """(On a worker) rows ``a <= t < b`` of ``perf`` (a chunk's rows, :func:`chunk_rows`) into ``segment``
    (no audio); its counts."""
    from workbench.model.sfm import load_model
    from workbench.render.compose import RenderSettings
    from workbench.render.video_render import render_video
    from workbench.video.io import open_frames

    summary = render_video(open_frames(video), perf, segment, texcoords=load_model().texcoords, edit=edit,
                           settings=RenderSettings(mode=mode), background=background, frames=(a, b), warm=warm,
                           isomap=isomap, audio=False, footage_checked=True)
    return {"frames": summary.frames, "edited": summary.edited}


def chunk_rows(perf, a: int, b: int, before: int, sigma: float) -> tuple:
    """``(rows, a', b')``: the Performance rows a chunk ``[a, b)`` needs, and the chunk within them.

    The rows reach ``before`` frames before the chunk (its warm-up) and the temporal smoothing's radius
    (3 sigma) beyond both ends, so that the smoothing of the chunk's own frames is the whole video's.
    A worker gets these rows only, so that its memory does not grow with the video.
    """
    r = int(np.ceil(3 * sigma)) if sigma > 0 else 0
    lo, hi = max(0, a - before - r), min(perf.n_frames, b + r)
    return perf.rows(lo, hi), a - lo, b - lo


def render_chunked(client, video: str | os.PathLike, perf, edit, output: str | os.PathLike, *,
                   chunk_frames: int = CHUNK_FRAMES, warm: int = WARM_FRAMES, mode: str = "direct",
                   background: str = "warp", force: bool = False) -> dict:
    """Render an edit into a long video on ``client``'s workers, chunk by chunk, into one H.264 file.

    Parameters
    ----------
    client : distributed.Client
    video : path-like
        The video ``perf`` was fitted on (a path every worker reads); checked once, here.
    perf : Performance
    edit : IdentityEdit or None
    output : path-like
        .mp4 or .mkv, written atomically: the joined segments, with the input's audio.

    Returns
    -------
    dict
        ``frames``, ``edited``, ``chunks`` ([[a, b], ...] rows of ``perf``).
    """
    from workbench.batch.engine import prepare
    from workbench.core.errors import InputFileError
    from workbench.fitting.performance import check_match
    from workbench.model.sfm import load_model
    from workbench.render.compose import RenderSettings
    from workbench.render.video_render import isomap_rows
    from workbench.video.concat import concat_videos
    from workbench.video.io import open_frames

    video, output = str(Path(video).resolve()), Path(output)
    prepare(client)
    src = open_frames(video)
    check_match(src, perf, force=force)
    settings = RenderSettings(mode=mode)
    sigma = settings.stabilise_sigma
    ranges = chunk_ranges(0, perf.n_frames, chunk_frames)
    segments = [output.parent / f".{output.stem}.chunk{k:04d}{output.suffix}" for k in range(len(ranges))]
    picked = isomap_rows(perf)
    if not picked:
        raise InputFileError(video, "no frame has a fit: nothing to render")
    edit_f = client.scatter(edit, broadcast=True)
    # The mean isomap's frames are decoded where they lie, chunk by chunk, and added up.
    texcoords, size = load_model().texcoords, settings.size_for(src.height)
    parts = []
    for a, b in ranges:
        rows, a1, b1 = chunk_rows(perf, a, b, 0, sigma)
        parts.append(client.submit(_isomap_part, video, rows, texcoords, size, sigma,
                                   {t - a + a1 for t in picked if a <= t < b}, a1, b1, pure=False))
    iso = client.submit(_isomap, parts, pure=False)
    try:
        futures = []
        for seg, (a, b) in zip(segments, ranges):
            rows, a1, b1 = chunk_rows(perf, a, b, warm, sigma)
            futures.append(client.submit(render_chunk, video, rows, edit_f, str(seg), a1, b1, iso, warm=warm,
                                         mode=mode, background=background, pure=False))
        counts = client.gather(futures)
        frames = sum(c["frames"] for c in counts)
        concat_videos(segments, output, fps=src.fps, n_frames=frames, audio_from=video)
    finally:
        for seg in segments:
            seg.unlink(missing_ok=True)
    return {"frames": frames, "edited": sum(c["edited"] for c in counts), "chunks": [list(r) for r in ranges]}
