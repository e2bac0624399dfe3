"""Streaming frame sources (video files and single images) and a video writer.

Frames are BGR ``uint8`` arrays of shape ``(h, w, 3)``, as OpenCV returns them.
Reading streams: one frame is decoded at a time, so memory does not grow with
the length of the video.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from workbench.core.errors import InputFileError

# Failed reads in a row before a frame counts as undecodable (the decoder may still flush buffered frames).
_READ_RETRIES = 3

#: File suffixes that :func:`open_frames` reads as a single image (a one-frame source), lower case.
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".pgm", ".tif", ".tiff", ".webp"}


@dataclass
class FrameSource:
    """An opened video or image.

    Attributes
    ----------
    path : pathlib.Path
    width, height : int
    fps : float
        Frames per second (0 for a single image).
    frame_count : int
        Number of frames the container declares (1 for an image).
    is_image : bool
    """

    path: Path
    width: int
    height: int
    fps: float
    frame_count: int
    is_image: bool
    _image: np.ndarray | None = None

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(index, frame)`` for frames ``start <= index < stop``.

        Raises
        ------
        InputFileError
            If the video ends before the number of frames it declares
            (a truncated file) or a frame has another size than the first.
        """
        if self.is_image:
            if start == 0 and (stop is None or stop > 0):
                yield 0, self._image
            return
        cap = cv2.VideoCapture(str(self.path))
        if start:
            cap.set(cv2.CAP_PROP_POS_FRAMES, start)
        i = start
        end = self.frame_count if stop is None else min(stop, self.frame_count)
        try:
            while i < end:
                ok, frame = cap.read()
                if not ok or frame is None:
                    raise InputFileError(
                        self.path, f"truncated or corrupt video: frame {i} cannot be decoded "
                        f"(the file declares {self.frame_count} frames)")
                if frame.shape[:2] != (self.height, self.width):
                    raise InputFileError(self.path, f"frame {i} is {frame.shape[1]}x{frame.shape[0]}, "
                                         f"expected {self.width}x{self.height}")
                yield i, frame
                i += 1
        finally:
            cap.release()

    def frames_tolerant(self, start: int = 0, stop: int | None = None, *,
                        only=None) -> Iterator[tuple[int, np.ndarray | None]]:
        """Like :meth:`frames`, but a frame that cannot be decoded is yielded as ``None`` and reading goes
        on with the next one (a corrupt frame in the middle of a video does not end the stream).

        Every frame is yielded at its true index. A failed read is retried before it counts: a decoder
        that has just met a damaged packet still holds the frames it buffered (B-frame delay). Past a
        damaged stretch the reader seeks, and a seek in a damaged file can land on an earlier frame.
        So after a seek or a failed read each frame's index is read from its own presentation time
        (``CAP_PROP_POS_MSEC`` times the frame rate), never counted: OpenCV's own frame number, too, is
        only counted after a failed read.

        ``only`` (a set of indices) yields those frames alone; the others are decoded (a video has to
        be) but neither converted to BGR nor copied (``grab`` without ``retrieve``: 0.6x the time of a
        ``read`` at 720p here).
        """
        if self.is_image:
            yield from ((i, f) for i, f in self.frames(start, stop) if only is None or i in only)
            return
        cap = cv2.VideoCapture(str(self.path))
        if start:
            cap.set(cv2.CAP_PROP_POS_FRAMES, start)
        end = self.frame_count if stop is None else min(stop, self.frame_count)
        wanted = (lambda k: True) if only is None else only.__contains__
        i, misses, timed = start, 0, bool(start)
        try:
            while i < end:
                ok, frame = cap.grab(), None  # grab + retrieve is OpenCV's read
                if ok:
                    j = round(cap.get(cv2.CAP_PROP_POS_MSEC) * self.fps / 1000) if timed else i
                    if j < i:  # a seek landed before the damage: frames already yielded
                        continue
                    if not wanted(j):
                        for k in filter(wanted, range(i, min(j, end))):
                            yield k, None
                        i, misses = j + 1, 0
                        continue
                    ok, frame = cap.retrieve()
                if ok and frame is not None and frame.shape[:2] == (self.height, self.width):
                    for k in filter(wanted, range(i, min(j, end))):
                        yield k, None
                    if j >= end:
                        return
                    yield j, frame
                    i, misses = j + 1, 0
                    continue
                misses, timed = misses + 1, True  # a failed read may have consumed a frame: count no more
                if misses < _READ_RETRIES:
                    continue
                if wanted(i):
                    yield i, None  # skip past the damaged frame
                i, misses = i + 1, 0
                cap.set(cv2.CAP_PROP_POS_FRAMES, i)
        finally:
            cap.release()

    def read(self, index: int) -> np.ndarray:
        """One frame by index."""
        for _, frame in self.frames(index, index + 1):
            return frame
        raise InputFileError(self.path, f"has no frame {index} (it has {self.frame_count})")


def _declared_size(path: Path) -> tuple | None:
    """(width, height) a PNG or YUV4MPEG2 header declares, or None (OpenCV reports neither when 0)."""
    with open(path, "rb") as fh:
        head = fh.read(64)
    if head.startswith(b"\x89PNG\r\n\x1a\n") and head[12:16] == b"IHDR":
        return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if head.startswith(b"YUV4MPEG2"):
        fields = dict((f[:1], f[1:]) for f in head.split(b"\n")[0].split()[1:])
        try:
            return int(fields.get(b"W", b"-1")), int(fields.get(b"H", b"-1"))
        except ValueError:
            return None
    return None


def open_frames(path: str | os.PathLike) -> FrameSource:
    """Open a video or image file for reading.

    Raises
    ------
    InputFileError
        If the file does not exist, is empty, is neither a video nor an image
        OpenCV can decode, has a zero frame size or no frames.
    """
    path = Path(path)
    if not path.exists():
        raise InputFileError(path, "file not found")
    if path.is_dir():
        raise InputFileError(path, "is a directory, expected a video or image file")
    if path.stat().st_size == 0:
        raise InputFileError(path, "file is empty (0 bytes)")
    declared = _declared_size(path)
    if declared is not None and min(declared) == 0:
        raise InputFileError(path, f"frame size of zero ({declared[0]}x{declared[1]})")
    if path.suffix.lower() in IMAGE_SUFFIXES:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise InputFileError(path, "not a readable image (decoding failed)")
        if img.size == 0:
            raise InputFileError(path, "image has a frame size of zero")
        return FrameSource(path, img.shape[1], img.shape[0], 0.0, 1, True, img)
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            img = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if img is not None and img.size:
                return FrameSource(path, img.shape[1], img.shape[0], 0.0, 1, True, img)
            raise InputFileError(path, "not a video or image that can be decoded")
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        ok, frame = cap.read()
    finally:
        cap.release()
    if w <= 0 or h <= 0:
        raise InputFileError(path, f"video has a frame size of zero ({w}x{h})")
    if not ok or frame is None or n <= 0:
        raise InputFileError(path, "video has no decodable frames (empty or truncated)")
    return FrameSource(path, w, h, fps if fps > 0 else 30.0, n, False)


class VideoWriter:
    """Write frames to a video atomically (temporary name, renamed on :meth:`close`).

    Use as a context manager; if the block raises, the partial file is removed
    and an existing file under the final name is left untouched.

    Parameters
    ----------
    path : path-like
        ``.mp4`` (MPEG-4 part 2, ``mp4v``) or ``.avi`` (MJPG).
    fps : float
    size : (2,) int
        (width, height).
    """

    def __init__(self, path: str | os.PathLike, fps: float, size: tuple):
        from workbench.core.io import atomic_path

        self.path = Path(path)
        self.size = (int(size[0]), int(size[1]))
        self._ctx = atomic_path(self.path)
        self._tmp = self._ctx.__enter__()
        fourcc = "MJPG" if self.path.suffix.lower() == ".avi" else "mp4v"
        self._writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*fourcc), float(fps or 30.0),
                                       self.size)
        if not self._writer.isOpened():
            self._ctx.__exit__(RuntimeError, RuntimeError("open"), None)
            raise InputFileError(self.path, "cannot open a video writer for this file type")
        self.n_frames = 0

    def write(self, frame: np.ndarray) -> None:
        """Append one BGR frame of the writer's size."""
        if frame.shape[1::-1] != self.size:
            raise ValueError(f"frame is {frame.shape[1]}x{frame.shape[0]}, writer expects {self.size}")
        self._writer.write(np.ascontiguousarray(frame))
        self.n_frames += 1

    def close(self, error: BaseException | None = None) -> None:
        self._writer.release()
        if error is None:
            self._ctx.__exit__(None, None, None)
        else:
            self._ctx.__exit__(type(error), error, error.__traceback__)

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(exc)


#: Side of the grey thumbnails that fingerprint a video's frames (pixels), and how many frames get one.
THUMB, THUMBS = 16, 8
#: Mean absolute difference of the thumbnails (grey levels, averaged over the sampled frames) above
#: which two videos show different pictures. A re-encoded copy of d18 measures 0.9; d18 played
#: backwards (the same man against the same wall, the frames in another order) 2.7.
THUMB_TOLERANCE = 1.8


def footage_fingerprint(src: FrameSource, start: int = 0, stop: int | None = None) -> dict:
    """What identifies the footage a Performance was fitted on: file size, frame count, frame size, and
    16x16 grey thumbnails of 8 frames spread over the fitted range (JSON-ready)."""
    stop = src.frame_count if stop is None else stop
    picks = sorted({int(round(v)) for v in np.linspace(start, stop - 1, THUMBS)})
    thumbs = {}
    for i in picks:
        try:
            frame = src.read(i)
        except InputFileError:
            continue
        thumbs[str(i)] = _thumbnail(frame).tolist()
    size = src.path.stat().st_size if src.path.is_file() else None
    return {"bytes": size, "frame_count": int(src.frame_count), "size": [int(src.width), int(src.height)],
            "thumbs": thumbs}


def _thumbnail(frame: np.ndarray) -> np.ndarray:
    gray = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    return np.round(cv2.resize(gray, (THUMB, THUMB), interpolation=cv2.INTER_AREA)).astype(int)


def footage_mismatch(src: FrameSource, fingerprint: dict | None) -> str:
    """Why ``src`` is not the footage of ``fingerprint`` ("" when it is, or when there is no fingerprint)."""
    if not fingerprint:
        return ""
    w, h = fingerprint.get("size", [src.width, src.height])
    if (src.width, src.height) != (w, h):
        return f"it is {src.width}x{src.height}, the Performance's footage was {w}x{h}"
    n = fingerprint.get("frame_count", src.frame_count)
    if src.frame_count != n:
        return f"it has {src.frame_count} frames, the Performance's footage had {n}"
    diffs = {}
    for i, thumb in fingerprint.get("thumbs", {}).items():
        try:
            frame = src.read(int(i))
        except InputFileError:
            return f"its frame {i} cannot be decoded, the Performance's footage had it"
        diffs[i] = float(np.abs(_thumbnail(frame) - np.asarray(thumb)).mean())
    mean = float(np.mean(list(diffs.values()))) if diffs else 0.0
    if mean > THUMB_TOLERANCE:
        worst = max(diffs, key=diffs.get)
        return (f"its frames show other pictures (thumbnails of {len(diffs)} frames differ by {mean:.1f} grey "
                f"levels on average, frame {worst} by {diffs[worst]:.1f})")
    return ""

