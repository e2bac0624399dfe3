"""One long video across workers: tracked, fitted and rendered in chunks, with one identity (paper sec. 4).

1. Each chunk ``[a, b)`` is tracked on its own worker (:func:`track_chunk`), starting ``warm`` frames
   early so that the tracker has settled by frame ``a``, and ending ``warm`` frames late, for the fit's
   backward pass (those frames are dropped). The track stays on that worker.
2. From each chunk's rows come their validity, confidence and initial head rotations; the keyframes
   are chosen from these over the whole video, and the identity and focal length are fitted once from
   the keyframes' landmarks (:func:`workbench.fitting.fit.select_keyframes`,
   :func:`~workbench.fitting.fit.fit_keyframes`), as one process does.
3. Each chunk's frames are fitted with that identity where its track is (:func:`fit_chunk`), over
   its warm-up and lead-out too, so that the temporal prior of both passes has settled by the chunk's
   ends, and written as a file of rows.
4. The files are joined on disk into one Performance (:func:`fit_chunked`).

A render is chunked the same way (:func:`render_chunked`). Each chunk reads its rows of the
Performance file (:class:`~workbench.fitting.performance.PerformanceFile`) and adds up its share of
the mean isomap's frames; the shares are merged into the one mean isomap; each chunk is rendered on its
own worker into a segment of one encoding (its background anchors first follow ``warm`` frames before
it, not written); the segments are joined without re-encoding, with the input's audio
(:func:`workbench.video.concat.concat_videos`).

No process holds a row per frame of the video beyond a few scalars (validity, confidence, a rotation):
the memory of every worker stays flat with the video's length (docs/batch.md, "Memory").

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
#: Frames a chunk starts early, for the tracker and the temporal prior to settle, and ends late, for the
#: fit's backward pass to settle (dropped).
WARM_FRAMES = 10


def chunk_ranges(start: int, stop: int, chunk_frames: int = CHUNK_FRAMES) -> list:
    """``[(a, b), ...]`` covering ``start <= t < stop`` in chunks of at most ``chunk_frames``."""
    edges = list(range(start, stop, max(int(chunk_frames), 1))) + [stop]
    return list(zip(edges[:-1], edges[1:]))


def track_chunk(video: str, a: int, b: int, stop: int, *, warm: int = WARM_FRAMES, detector: str | None = None,
                face="largest", companion: str | None = None):
    """(On a worker) the :class:`~workbench.fitting.tracking.LandmarkTrack` of video frames
    ``max(0, a - warm) <= t < min(b + warm, stop)``: its warm-up rows, the chunk's, its lead-out rows; with
    the second detector's track of them (``track.companion``) where ``companion`` names one
    (:func:`workbench.fitting.fit_video.companion_detector`).

    It is tracked one frame further (within the video), since the confidence of a frame looks at its
    successor: the confidence of every frame of the chunk is then the whole video's formula on the chunk's
    own track, and a border between two chunks' tracks is never scored as motion.
    """
    from workbench.batch.tasks import worker_detector
    from workbench.fitting.fit_video import companion_detector
    from workbench.fitting.tracking import track_frames
    from workbench.model.sfm import load_model
    from workbench.video.io import open_frames

    src, model = open_frames(video), load_model()
    a0, b0 = max(0, a - warm), min(b + warm, stop)
    b1 = min(b0 + 1, stop)
    first = worker_detector(detector)
    return track_frames(((i - a0, f) for i, f in src.frames_tolerant(a0, b1)), b1 - a0, first, model, face=face,
                        companion=companion_detector(companion, first, worker_detector)[0]).rows(0, b0 - a0)


def _summary(track, own: tuple, image_size: tuple) -> dict:
    """(On the track's worker) what the identity's keyframes are chosen from, for the chunk's own rows:
    ``valid``, ``confidence``, ``rotations`` (:func:`~workbench.fitting.fit.initial_rotations`) and the
    track's ``stats``; some 90 bytes a frame. ``own``: the chunk's rows ``(first, stop)`` of the track."""
    from workbench.fitting.fit import initial_rotations
    from workbench.model.sfm import load_model

    own = track.rows(*own)
    return {"valid": own.valid, "confidence": own.confidence, "stats": own.stats(),
            "rotations": initial_rotations(load_model(), own.landmarks, own.valid, image_size),
            "companion_valid": None if own.companion is None else own.companion.valid,
            "companion_detector": None if own.companion is None else own.companion.detector}


def _landmarks_at(track, rows: np.ndarray) -> tuple:
    """(On the track's worker) the landmarks of ``rows``, (n, 68, 2), and the companion's (or None)."""
    return track.landmarks[rows], None if track.companion is None else track.companion.landmarks[rows]


def _identity(key_landmarks: list, keys: np.ndarray, image_size: tuple, confidence: np.ndarray, detector_name: str,
              basis: str, companion: str | None):
    """(On a worker) the identity fit from the keyframes' landmarks (and the companion's)."""
    from workbench.fitting.fit import fit_keyframes
    from workbench.model.expressions import expression_basis
    from workbench.model.sfm import load_model

    model = load_model()
    both = None if companion is None else (np.concatenate([k[1] for k in key_landmarks]), companion)
    return fit_keyframes(model, expression_basis(model, basis), np.concatenate([k[0] for k in key_landmarks]), keys,
                         image_size, confidence, detector=detector_name, companion=both)


def fit_chunk(ident, landmarks: np.ndarray, valid: np.ndarray, own: tuple, *, basis: str = "extended") -> dict:
    """(On a worker) :func:`~workbench.fitting.fit.fit_frames` of a chunk's rows with its warm-up and lead-out:
    the dict of the chunk's own rows ``own = (first, stop)`` (the temporal prior of each pass has settled
    there)."""
    from workbench.fitting.fit import fit_frames
    from workbench.model.expressions import expression_basis
    from workbench.model.sfm import load_model

    model = load_model()
    out = fit_frames(model, expression_basis(model, basis), ident, landmarks, valid)
    rows = slice(*own)
    return {k: (v[rows] if isinstance(v, np.ndarray) and k != "identity_vertices" else v) for k, v in out.items()}


def _fit_part(ident, track, own: tuple, path: str, first: int, detector_name: str, basis: str) -> str:
    """(On the track's worker) the chunk's rows fitted and written as a Performance file at ``path``
    (its rows numbered from 0, of video frame ``first`` on); ``path``."""
    import dataclasses

    from workbench.fitting.fit import assemble_performance
    from workbench.model.expressions import expression_basis
    from workbench.model.sfm import load_model

    model = load_model()
    fitted = fit_chunk(ident, track.landmarks, track.valid, own, basis=basis)
    own = track.rows(*own)
    perf = assemble_performance(model, expression_basis(model, basis), dataclasses.replace(ident, confidence=own.confidence),
                                fitted, own.landmarks, own.valid, meta={"first_frame": first}, detector=detector_name)
    perf.save(path)
    return path


def fit_chunked(client, video: str | os.PathLike, output: str | os.PathLike, *, frames: tuple | None = None,
                chunk_frames: int = CHUNK_FRAMES, warm: int = WARM_FRAMES, detector: str | None = None,
                face="largest", basis: str = "extended") -> dict:
    """Fit a long video on ``client``'s workers, chunk by chunk, with one identity, into a Performance file.

    No process holds the whole video's track or fit: each chunk's track stays on the worker that made
    it, the keyframes are chosen from some 90 bytes a frame, and each chunk writes its fitted rows to a
    file that is joined into ``output`` on disk (:func:`~workbench.fitting.performance.join_performances`).

    Parameters
    ----------
    client : distributed.Client
    video : path-like
        A path every worker can read.
    output : path-like
        The Performance ``.npz``, written atomically; the chunks' files beside it (hidden, removed after).
    frames : (start, stop), optional
    chunk_frames, warm : int
        Frames per chunk, and frames each chunk starts early and ends late (:data:`CHUNK_FRAMES`,
        :data:`WARM_FRAMES`).

    Returns
    -------
    dict
        ``frames``, ``fitted`` (valid frames) and ``chunks`` ([[a, b], ...] video frames). The file is what
        :func:`workbench.fitting.fit_video.fit_file` makes, with ``meta["chunks"]``.

    Raises
    ------
    InputFileError
        The file cannot be decoded, or no frame has a face.
    """
    from workbench.batch.engine import prepare
    from workbench.core.errors import InputFileError
    from workbench.core.io import check_frame_range
    from workbench.fitting.fit import FitOptions, identity_frames, select_keyframes
    from workbench.fitting.fit_video import DEFAULT_DETECTOR, track_meta
    from workbench.fitting.performance import join_performances
    from workbench.fitting.tracking import LandmarkTrack
    from workbench.video.io import open_frames

    video, output = str(Path(video).resolve()), Path(output)
    prepare(client)
    src = open_frames(video)
    start, stop = check_frame_range(video, frames, src.frame_count)
    ranges = chunk_ranges(start, stop, chunk_frames)
    owns = [(a - max(0, a - warm), b - max(0, a - warm)) for a, b in ranges]  # each chunk's rows of its track
    name, size = detector or DEFAULT_DETECTOR, (src.width, src.height)
    companion = FitOptions().identity_companion
    tracks = [client.submit(track_chunk, video, a, b, stop, warm=warm, detector=detector, face=face,
                            companion=companion, pure=False) for a, b in ranges]
    summaries = client.gather([client.submit(_summary, tr, k, size, pure=False) for tr, k in zip(tracks, owns)])
    valid = np.concatenate([s["valid"] for s in summaries])
    if not valid.any():
        raise InputFileError(video, f"no face found in any of its {stop - start} frames")
    conf = np.concatenate([s["confidence"] for s in summaries])
    # The identity's keyframes among the frames where both detectors found the face, as in one process
    # (fit_identity); the first detector alone where the companion found none (or is not installed). The
    # companion is the one the chunks tracked (dlib where MediaPipe tracks: companion_detector).
    both, joined = identity_frames(valid, None if any(s["companion_valid"] is None for s in summaries)
                                   else np.concatenate([s["companion_valid"] for s in summaries]))
    companion = summaries[0]["companion_detector"] if joined else None
    keys = select_keyframes(np.concatenate([s["rotations"] for s in summaries]), both, conf)
    edges = [a - start for a, _ in ranges] + [stop - start]
    at = [client.submit(_landmarks_at, tr, keys[(keys >= lo) & (keys < hi)] - lo + k[0], pure=False)
          for tr, k, lo, hi in zip(tracks, owns, edges[:-1], edges[1:])]
    ident = client.submit(_identity, at, keys, size, conf, name, basis, companion, pure=False)
    paths = [str(output.parent / f".{output.stem}.part{i:04d}.npz") for i in range(len(ranges))]
    try:
        parts = [client.submit(_fit_part, ident, tr, k, p, a, name, basis, pure=False)
                 for tr, k, p, (a, _) in zip(tracks, owns, paths, ranges)]
        del tracks, at, ident  # each track leaves its worker's memory once its rows are fitted
        parts = client.gather(parts)
        stats = LandmarkTrack.join_stats([s["stats"] for s in summaries], [len(s["valid"]) for s in summaries])
        join_performances(parts, output, dict(track_meta(src, start, stop, stats, detector=name, face=face),
                                              chunks=[list(r) for r in ranges], chunk_warm_frames=warm))
    finally:
        for p in paths:
            Path(p).unlink(missing_ok=True)
    return {"frames": stop - start, "fitted": int(valid.sum()), "chunks": [list(r) for r in ranges]}


def _isomap_part(video: str, perf_path: str, texcoords: np.ndarray, size: int, sigma: float, picked: set,
                 a: int, b: int):
    """(On a worker) rows ``a <= t < b``'s part of the video's mean isomap (a MeanIsomap), from the rows of
    the Performance file that the chunk needs (:func:`chunk_rows`)."""
    from workbench.render.video_render import accumulate_isomap
    from workbench.video.io import open_frames

    perf, a1, b1 = chunk_rows(perf_path, a, b, 0, sigma)
    rows = {t - a + a1 for t in picked if a <= t < b}
    return accumulate_isomap(open_frames(video), perf.smoothed(sigma), texcoords, size, rows, frames=(a1, b1))


def _merge(a, b):
    """(On a worker) two parts of a mean isomap added up, into a new one (Dask's inputs stay as they were,
    should the task run again)."""
    from workbench.render.compose import MeanIsomap

    return MeanIsomap(a.size).merge(a).merge(b)


def _finish(acc) -> np.ndarray:
    """(On a worker) the mean isomap of the parts added up, as
    :func:`~workbench.render.video_render.mean_isomap` makes it in one pass."""
    from workbench.render.video_render import finish_isomap

    return finish_isomap(acc)[0]


def render_chunk(video: str, perf_path: str, edit, segment: str, a: int, b: int, isomap: np.ndarray, *,
                 warm: int = WARM_FRAMES, mode: str = "direct", background: str = "warp") -> dict:
    """(On a worker) rows ``a <= t < b`` of the Performance file ``perf_path`` into ``segment`` (no audio),
    reading only the rows it needs (:func:`chunk_rows`); its counts."""
    from workbench.fitting.performance import PerformanceFile
    from workbench.model.sfm import load_model
    from workbench.render.compose import RenderSettings
    from workbench.render.video_render import render_video
    from workbench.video.io import open_frames

    settings, pf = RenderSettings(mode=mode), PerformanceFile(perf_path)
    perf, a1, b1 = chunk_rows(pf, a, b, warm, settings.sigma_for(pf))
    summary = render_video(open_frames(video), perf, segment, texcoords=load_model().texcoords, edit=edit,
                           settings=settings, background=background, frames=(a1, b1), warm=warm,
                           isomap=isomap, audio=False, footage_checked=True)
    return {"frames": summary.frames, "edited": summary.edited}


def chunk_rows(perf, a: int, b: int, before: int, sigma: float) -> tuple:
    """``(rows, a', b')``: the Performance rows a chunk ``[a, b)`` needs, and the chunk within them.

    The rows reach ``before`` frames before the chunk (its warm-up) and the temporal smoothing's radius
    (3 sigma) beyond both ends, so that the smoothing of the chunk's own frames is the whole video's.
    ``perf`` is a Performance, a :class:`~workbench.fitting.performance.PerformanceFile` or its path: from
    a file only these rows are read, so that a worker's memory does not grow with the video.
    """
    from workbench.fitting.performance import PerformanceFile

    if isinstance(perf, (str, os.PathLike)):
        perf = PerformanceFile(perf)
    r = int(np.ceil(3 * sigma)) if sigma > 0 else 0
    lo, hi = max(0, a - before - r), min(perf.n_frames, b + r)
    return perf.rows(lo, hi), a - lo, b - lo


def render_chunked(client, video: str | os.PathLike, perf: str | os.PathLike, edit, output: str | os.PathLike, *,
                   chunk_frames: int = CHUNK_FRAMES, warm: int = WARM_FRAMES, mode: str = "direct",
                   background: str = "warp", force: bool = False) -> dict:
    """Render an edit into a long video on ``client``'s workers, chunk by chunk, into one H.264 file.

    Parameters
    ----------
    client : distributed.Client
    video : path-like
        The video the Performance was fitted on (a path every worker reads); checked once, here.
    perf : path-like
        The Performance file (every worker reads its chunk's rows of it, :func:`chunk_rows`).
    edit : IdentityEdit or None
    output : path-like
        .mp4 or .mkv, written atomically: the joined segments, with the input's audio.

    Returns
    -------
    dict
        ``frames``, ``edited``, ``chunks`` ([[a, b], ...] rows of the Performance).
    """
    from workbench.batch.engine import prepare
    from workbench.core.errors import InputFileError
    from workbench.fitting.performance import PerformanceFile, check_match
    from workbench.model.sfm import load_model
    from workbench.render.compose import RenderSettings
    from workbench.render.video_render import isomap_rows
    from workbench.video.concat import concat_videos
    from workbench.video.io import open_frames

    video, output, perf_path = str(Path(video).resolve()), Path(output), str(Path(perf).resolve())
    prepare(client)
    src = open_frames(video)
    pf = PerformanceFile(perf_path)
    check_match(src, pf, force=force)
    settings = RenderSettings(mode=mode)
    sigma = settings.sigma_for(pf)
    ranges = chunk_ranges(0, pf.n_frames, chunk_frames)
    segments = [output.parent / f".{output.stem}.chunk{k:04d}{output.suffix}" for k in range(len(ranges))]
    picked = isomap_rows(pf)
    if not picked:
        raise InputFileError(video, "no frame has a fit: nothing to render")
    edit_f = client.scatter(edit, broadcast=True)
    # The mean isomap's frames are decoded where they lie, chunk by chunk, and added up.
    texcoords, size = load_model().texcoords, settings.size_for(src.height)
    parts = [client.submit(_isomap_part, video, perf_path, texcoords, size, sigma,
                           {t for t in picked if a <= t < b}, a, b, pure=False) for a, b in ranges]
    # Added up in pairs, a tree: a merge holds two parts (8 MB each at 720p) and runs before any further
    # part (a higher priority; Dask otherwise runs every part first, holding one per chunk), and a part is
    # freed once merged (no reference to it is kept here).
    while len(parts) > 1:
        parts = [client.submit(_merge, *parts[i:i + 2], priority=1, pure=False) if i + 1 < len(parts)
                 else parts[i] for i in range(0, len(parts), 2)]
    iso = client.submit(_finish, parts.pop(), priority=1, pure=False)
    try:
        futures = [client.submit(render_chunk, video, perf_path, edit_f, str(seg), a, b, iso, warm=warm, mode=mode,
                                 background=background, pure=False) for seg, (a, b) in zip(segments, ranges)]
        counts = client.gather(futures)
        frames = sum(c["frames"] for c in counts)
        concat_videos(segments, output, fps=src.fps, n_frames=frames, audio_from=video)
    finally:
        for seg in segments:
            seg.unlink(missing_ok=True)
    return {"frames": frames, "edited": sum(c["edited"] for c in counts), "chunks": [list(r) for r in ranges]}
