"""Landmark tracks made by other trackers, read into a :class:`~workbench.fitting.tracking.LandmarkTrack`
(``workbench fit VIDEO --landmarks FILE``; docs/formats.md, "Landmark tracks from other trackers").

Three kinds of file, told apart by their name:

``*.csv``
    OpenFace 2.0's ``FeatureExtraction`` output: a header row, then one row per frame and face, with
    ``frame`` (from 1), ``face_id``, ``confidence``, ``success`` and the 2D landmarks ``x_0 .. x_67``,
    ``y_0 .. y_67`` in pixels. OpenFace writes a space after each comma; both forms are read.
    Rows of ``face_id`` other than the chosen one (default 0) are ignored.
``*.npy``
    A NumPy array (T, 68, 2) of pixels; a row with a NaN is a frame the tracker lost.
a folder
    iBUG ``.pts`` files, one per frame in name order (``frame_0001.pts`` ...), 68 points each.

The points are iBUG's 68 in iBUG's order (the scheme dlib follows) with pixel centres at integers, as
the workbench's own tracks. A frame the tracker marks as failed (``success`` 0, NaN, a missing row) is
not fitted, and its reason is recorded.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from workbench.core.errors import InputFileError
from workbench.fitting.confidence import landmark_confidence
from workbench.fitting.tracking import LandmarkTrack, reference_shape

__all__ = ["read_landmark_track", "read_openface_csv", "read_pts_folder", "read_npy_track", "N_POINTS"]

N_POINTS = 68


def read_openface_csv(path: str | os.PathLike, *, face_id: int = 0) -> tuple:
    """``(landmarks (T, 68, 2), success (T,) bool, confidence (T,))`` of an OpenFace CSV, T the last frame.

    Raises
    ------
    InputFileError
        Not CSV, no ``x_0 .. y_67`` / ``frame`` columns, a value that is not a number.
    """
    path = Path(path)
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh, skipinitialspace=True))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputFileError(path, f"cannot be read as CSV ({exc})") from None
    if not rows:
        raise InputFileError(path, "has no rows")
    head = {k.strip() for k in rows[0] if k}
    need = {"frame"} | {f"{a}_{i}" for a in "xy" for i in range(N_POINTS)}
    if missing := sorted(need - head, key=lambda s: (len(s), s)):
        hint = " (an OpenFace file with fewer landmarks?)" if any(k.startswith("x_") for k in head) else ""
        raise InputFileError(path, f"is not an OpenFace landmark CSV: it lacks the columns "
                                   f"{', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''}{hint}")
    xs, ys = [f"x_{i}" for i in range(N_POINTS)], [f"y_{i}" for i in range(N_POINTS)]
    by_frame = {}
    for k, row in enumerate(rows):
        row = {(key or "").strip(): (v or "").strip() for key, v in row.items()}
        try:
            if int(float(row.get("face_id") or 0)) != face_id:
                continue
            frame = int(float(row["frame"]))
            pts = np.array([[float(row[x]), float(row[y])] for x, y in zip(xs, ys)])
            ok = int(float(row.get("success") or 1)) == 1
            conf = float(row.get("confidence") or 1.0)
        except ValueError as exc:
            raise InputFileError(path, f"row {k + 2}: {exc}") from None
        if frame < 1:
            raise InputFileError(path, f"row {k + 2}: frame {frame} (OpenFace counts frames from 1)")
        by_frame[frame - 1] = (pts, ok, conf)
    if not by_frame:
        raise InputFileError(path, f"has no rows of face_id {face_id}")
    T = max(by_frame) + 1
    L = np.full((T, N_POINTS, 2), np.nan)
    success = np.zeros(T, bool)
    confidence = np.zeros(T)
    for t, (pts, ok, conf) in by_frame.items():
        L[t], success[t], confidence[t] = pts, ok, conf
    return L, success, confidence


def read_npy_track(path: str | os.PathLike) -> np.ndarray:
    """(T, 68, 2) float of a ``.npy`` file (no pickles)."""
    path = Path(path)
    try:
        L = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise InputFileError(path, f"cannot be read as a NumPy .npy array ({exc})") from None
    if L.ndim != 3 or L.shape[1:] != (N_POINTS, 2) or not np.issubdtype(L.dtype, np.number):
        raise InputFileError(path, f"holds an array of shape {L.shape} ({L.dtype}); a landmark track is "
                                   f"(frames, {N_POINTS}, 2) numbers")
    return L.astype(np.float64)


def read_pts_folder(path: str | os.PathLike) -> np.ndarray:
    """(T, 68, 2) of a folder of iBUG ``.pts`` files, one per frame in name order."""
    from workbench.model.landmarks import read_pts

    path = Path(path)
    files = sorted(path.glob("*.pts"))
    if not files:
        raise InputFileError(path, "is a folder without .pts files")
    out = []
    for f in files:
        try:
            pts = read_pts(f)
        except (OSError, ValueError) as exc:
            raise InputFileError(f, f"is not an iBUG .pts file ({exc})") from None
        if pts.shape != (N_POINTS, 2):
            raise InputFileError(f, f"has {len(pts)} points; the workbench fits iBUG's {N_POINTS}")
        out.append(pts)
    return np.stack(out)


def read_landmark_track(path: str | os.PathLike, video_frames: int, image_size: tuple, model, *,
                        frames: tuple | None = None, face_id: int = 0) -> LandmarkTrack:
    """The track in ``path`` of a video's frames ``start <= f < stop`` (rows from 0).

    Parameters
    ----------
    path : path-like
        ``.csv`` (OpenFace), ``.npy`` or a folder of ``.pts`` (module docstring).
    video_frames : int
        The video's frame count: the file must have as many.
    image_size : (width, height)
    model : FaceModel
        For the reference face shape of the confidence.
    frames : (start, stop), optional
        Default the whole video.
    face_id : int
        The face of an OpenFace file with several.

    Returns
    -------
    LandmarkTrack
        ``detector_name`` names the file's kind; ``confidence`` is the tracker's own (OpenFace) or the
        workbench's measure of motion and shape (:func:`landmark_confidence`, without image support).

    Raises
    ------
    InputFileError
        Unreadable, another point count, fewer frames than the video, points that are not numbers.
    """
    path = Path(path)
    if not path.exists():
        raise InputFileError(path, "does not exist")
    conf = None
    if path.is_dir():
        L, kind = read_pts_folder(path), "pts"
        ok = np.ones(len(L), bool)  # a row with a NaN is a lost frame (below)
    elif path.suffix.lower() == ".csv":
        L, ok, conf = read_openface_csv(path, face_id=face_id)
        kind = "openface"
    elif path.suffix.lower() == ".npy":
        L, kind = read_npy_track(path), "npy"
        ok = np.ones(len(L), bool)
    else:
        raise InputFileError(path, "is not a landmark track: give an OpenFace .csv, a .npy of (frames, 68, 2), "
                                   "or a folder of .pts files")
    if len(L) != video_frames:
        raise InputFileError(path, f"has landmarks for {len(L)} frames but the video has {video_frames}: "
                                   f"is it the track of another video?")
    start, stop = (0, video_frames) if frames is None else frames
    rows = slice(start, stop)
    L, ok = L[rows].copy(), ok[rows] & np.isfinite(L[rows]).all(axis=(1, 2))
    w, h = (float(v) for v in image_size)
    far = ok & ((L < -0.5 * max(w, h)) | (L > 1.5 * np.array([w, h]))).any(axis=(1, 2))
    if far.any():
        t = int(np.flatnonzero(far)[0])
        raise InputFileError(path, f"frame {start + t}: landmarks lie far outside the {int(w)}x{int(h)} "
                                   f"video (are they for another video, or normalised?)")
    reasons = {}
    for t in np.flatnonzero(~ok):
        reasons[int(t)] = f"the {kind} track marks it as failed"
    L[~ok] = np.nan
    if conf is None:
        conf = landmark_confidence(L, ok, reference_shape(model), None)
    else:
        conf = np.where(ok, np.clip(conf[rows], 0.0, 1.0), 0.0)
    return LandmarkTrack(L, ok, reasons, 0, 0.0, confidence=conf, detector_name=kind)
