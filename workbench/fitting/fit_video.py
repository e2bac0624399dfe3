"""Fit a video or image file end to end: decode, track landmarks, fit, Performance."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from workbench.core.errors import InputFileError, WorkbenchError
from workbench.fitting.correspondences import DEFAULT_DETECTOR
from workbench.fitting.fit import FitOptions, FitResult, fit_landmarks
from workbench.fitting.tracking import (LandmarkDetector, LandmarkTrack, LandmarkTracker,
                                         reference_shape, track_frames)
from workbench.model.expressions import expression_basis
from workbench.model.landmarks import normalised_error
from workbench.model.sfm import FaceModel, load_model
from workbench.core.io import check_frame_range
from workbench.video.exif import exif_focal
from workbench.video.io import open_frames




def default_detector(name: str | None = None, **options) -> LandmarkDetector:
    """The landmark-detector plugin ``name`` (entry-point group ``workbench.landmark_detectors``).

    Default :data:`DEFAULT_DETECTOR`; ``options`` go to the plugin's factory.
    """
    from workbench.plugins import load

    return load("workbench.landmark_detectors", name or DEFAULT_DETECTOR, LandmarkDetector, **options)


def as_detector(detector: LandmarkDetector | str | None) -> LandmarkDetector:
    """``detector`` itself, or the plugin it names (None: :data:`DEFAULT_DETECTOR`)."""
    return default_detector(detector) if detector is None or isinstance(detector, str) else detector


def track_meta(src, start: int, stop: int, stats: dict, *, detector: str, face) -> dict:
    """What a Performance's meta records of the video and of its landmark track (docs/formats.md): for a
    fit of frames ``start <= f < stop`` of ``src`` whose track has :meth:`LandmarkTrack.stats` ``stats``, by
    :func:`fit_file` or in chunks (``workbench batch``)."""
    from workbench.video.io import footage_fingerprint

    return dict(video=str(Path(src.path).resolve()), fps=src.fps, frame_count=src.frame_count, first_frame=start,
                footage=footage_fingerprint(src, start, stop), **stats, detector=detector,
                is_image=src.is_image, face_choice=str(face))


def fit_file(
    path: str | os.PathLike,
    *,
    model: FaceModel | None = None,
    basis: str = "extended",
    detector: LandmarkDetector | None = None,
    options: FitOptions = FitOptions(),
    frames: tuple | None = None,
    face="largest",
    on_frame=None,
    on_fit=None,
    landmarks: str | os.PathLike | None = None,
    exif: bool = True,
) -> tuple[FitResult, LandmarkTrack]:
    """Fit the model to every frame of a video or image file.

    Parameters
    ----------
    path : path-like
        Video (anything FFmpeg via OpenCV decodes) or image.
    model : FaceModel, optional
        Defaults to :func:`workbench.model.load_model`.
    basis : {"extended", "sfm"}
        Expression basis.
    detector : LandmarkDetector or str, optional
        A detector, or the name of a detector plugin; default :data:`DEFAULT_DETECTOR`.
    options : FitOptions
    frames : (start, stop), optional
        Fit only this range of frames.
    face : {"largest", "center"} or int
        Which face to fit where there are several: the largest, the one nearest the centre, or the
        k-th from the left (from 1), chosen on the first frame with a face and followed.
    on_frame, on_fit : callable, optional
        Progress callbacks (one call per tracked frame; per fitted frame count).
    landmarks : path-like, optional
        Fit another tracker's 68-point track instead of tracking (an OpenFace CSV, a ``.npy`` or a folder
        of ``.pts``: :mod:`workbench.fitting.landmark_files`). Its landmarks take the correspondences of
        ``detector`` (default dlib's, whose 68 points follow the same iBUG scheme).
    exif : bool
        A photo's focal length is taken from its EXIF where that can be trusted
        (:func:`workbench.video.exif.exif_focal`), unless ``options.focal`` gives one. ``meta["focal_from"]``
        says where the focal length came from ("given", "exif" or "fitted"), and ``meta["exif_focal"]`` what
        the EXIF said.

    Raises
    ------
    InputFileError
        The file cannot be decoded, or no frame has a face. A file cut short (undecodable from some frame
        to its end) is fitted up to the cut, and ``meta["cut_short"]`` says where it is.
    """
    path = Path(path)
    model = model or load_model()
    src = open_frames(path)
    start, stop = check_frame_range(path, frames, src.frame_count)
    if landmarks is not None:
        from workbench.fitting.landmark_files import read_landmark_track

        track = read_landmark_track(landmarks, src.frame_count, (src.width, src.height), model,
                                    frames=(start, stop))
        offsets_of = detector_name(detector)
    else:
        detector = as_detector(detector)
        # A photo is fitted with the first detector alone: on single frames the mean of the two detectors
        # was worse (docs/fitting.md, "Two detectors for the identity").
        second, missing = (None, None) if src.is_image else companion_detector(options.identity_companion, detector)
        track = track_frames(((i - start, f) for i, f in src.frames_tolerant(start, stop)), stop - start,
                             detector, model, progress=on_frame, face=face, companion=second)
        offsets_of = detector.name
    bad = sorted(k for k, why in track.reasons.items() if why == "frame could not be decoded")
    cut_short = None
    if bad and bad == list(range(bad[0], stop - start)):
        # Undecodable from some frame to the end: the file is cut short (an interrupted download or
        # copy), not damaged in one place. The frames before the cut are fitted, at their true indices,
        # and the Performance ends there, so that a render does not pad the video with repeated frames.
        if bad[0] == 0:
            raise InputFileError(path, f"truncated or corrupt video: frames {start}-{stop - 1} cannot be "
                                       f"decoded (the file declares {src.frame_count} frames)")
        cut_short = dict(undecodable_from=start + bad[0], declared_stop=stop)
        track, stop = track.head(bad[0]), start + bad[0]
    if not track.valid.any():
        raise InputFileError(path, f"no face found in any of its {stop - start} frames")
    meta = dict(track_meta(src, start, stop, track.stats(), detector=track.detector_name or offsets_of, face=face),
                cut_short=cut_short)
    if landmarks is not None:  # another tracker's track: its points alone
        meta.update(landmarks_file=str(Path(landmarks).resolve()), correspondences_of=offsets_of)
    else:
        meta["identity_companion_missing"] = missing
    options, meta["focal_from"], meta["exif_focal"] = _focal_source(path, src, options, exif)
    result = fit_landmarks(model, expression_basis(model, basis), track.landmarks, track.valid,
                           (src.width, src.height), options=options, meta=meta, progress=on_fit,
                           confidence=track.confidence, detector=offsets_of, companion=track.companion)
    result.timings["tracking"] = track.seconds
    result.timings["tracking_companion"] = 0.0 if track.companion is None else track.companion.seconds
    return result, track


def detector_name(detector) -> str:
    """The plugin name of ``detector`` (a :class:`LandmarkDetector`, its name, or None for the default)."""
    return (detector if isinstance(detector, str) else getattr(detector, "name", None)) or DEFAULT_DETECTOR


def companion_detector(name: str | None, detector, load=None) -> tuple:
    """``(LandmarkDetector or None, why None)``: the second detector ``name`` for the identity
    (:attr:`FitOptions.identity_companion`), to be tracked beside ``detector`` (a detector or its name) on
    the same frames (:func:`~workbench.fitting.tracking.track_frames`).

    None where ``name`` is None. Where ``name`` is ``detector``'s own (``--detector mediapipe``), the
    companion is :data:`DEFAULT_DETECTOR` instead: the pair is the same, and so is their mean (on the
    tuning renders, tracked by MediaPipe: identity 0.931 -> 0.816 of the mean face's error, focal error
    21 -> 16 %; docs/fitting.md, "Two detectors for the identity"). Where it is not installed (its
    weights not fetched) the fit goes on with the first detector alone, and the second value says why.
    ``load`` makes the detector from its name (default :func:`as_detector`; a batch worker's keeps one
    per process).
    """
    own = detector_name(detector)
    if name == own:
        name = None if own == DEFAULT_DETECTOR else DEFAULT_DETECTOR
    if name is None:
        return None, None
    try:
        return (load or as_detector)(name), None
    except WorkbenchError as exc:
        return None, str(exc)


def _focal_source(path: Path, src, options: FitOptions, exif: bool) -> tuple:
    """``(options, focal_from, exif_focal)``: the options with the focal length of a photo's EXIF where it
    is trusted and none was given, where the focal length comes from, and what the EXIF said (a dict or
    None)."""
    from dataclasses import replace

    if options.focal:
        return options, "given", None
    found = exif_focal(path, (src.width, src.height)) if exif and src.is_image else None
    said = None if found is None else {"pixels": found.pixels, "note": found.note}
    if found is None or found.pixels is None:
        return options, "fitted", said
    return replace(options, focal=float(found.pixels)), "exif", said


def find_faces(path: str | os.PathLike, *, detector=None, frames: tuple | None = None, model=None
               ) -> tuple[int, np.ndarray, np.ndarray]:
    """The first frame with a face, and the faces on it, as :func:`fit_file` chooses among them.

    Parameters
    ----------
    path : path-like
        Video or image.
    detector : LandmarkDetector or str, optional
    frames : (start, stop), optional
        Look only in this range.

    Returns
    -------
    index : int
        The frame's index in the file.
    frame : (h, w, 3) uint8
        The frame (BGR).
    boxes : (n, 4) float
        ``[x0, y0, x1, y1]`` in pixels, left to right: ``fit_file(..., face=k)`` follows ``boxes[k - 1]``.

    Raises
    ------
    InputFileError
        No frame in the range has a face.
    """
    path = Path(path)
    model = model or load_model()
    src = open_frames(path)
    start, stop = check_frame_range(path, frames, src.frame_count)
    detector = as_detector(detector)
    tracker = LandmarkTracker(detector, reference_shape(model), enlarge_small=src.is_image)
    for i, frame in src.frames_tolerant(start, stop):
        if frame is not None:
            boxes = tracker.faces(frame)
            if len(boxes):
                return i, frame, boxes
    raise InputFileError(path, f"no face found in any of its {stop - start} frames")


def summary(perf, timings: dict) -> dict:
    """Numbers ``workbench fit`` prints: frames, invalid frames, reprojection error, times."""

    inner = np.arange(17, 68)
    inner = inner[np.all(np.isfinite(perf.fitted_landmarks[perf.valid][:, inner, 0]), axis=0)] \
        if perf.valid.any() else inner
    px = np.linalg.norm(perf.residual[:, inner], axis=-1)
    nme = normalised_error(perf.fitted_landmarks, perf.landmarks, inner)
    n_valid = int(perf.valid.sum())
    conf = perf.confidence[perf.valid]
    return {
        "frames": int(perf.n_frames),
        "fitted": n_valid,
        "without_face": int(perf.n_frames - n_valid),
        "reprojection_px": float(np.nanmean(px)) if n_valid else float("nan"),
        "reprojection_nme": float(np.nanmean(nme)) if n_valid else float("nan"),
        "focal_px": float(perf.focal),
        "trusted": int(perf.trusted.sum()),
        "confidence_percentiles": {str(q): float(np.percentile(conf, q)) if conf.size else float("nan")
                                   for q in (5, 25, 50)},
        "confidence_threshold": perf.confidence_threshold,
        "identity_norm": float(np.linalg.norm(perf.identity)),
        "identity_bound": 1.5 * float(np.sqrt(len(perf.identity))),
        "identity_max_sigma": float(perf.meta.get("identity_max_sigma", float("nan"))),
        "tracking_ms_per_frame": 1000 * timings.get("tracking", 0.0) / max(perf.n_frames, 1),
        "companion_ms_per_frame": 1000 * timings.get("tracking_companion", 0.0) / max(perf.n_frames, 1),
        "fit_ms_per_frame": timings.get("per_frame_ms", float("nan")),
        "identity_s": timings.get("identity", float("nan")),
    }
