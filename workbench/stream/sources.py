"""Frame sources for streaming: video files (optionally paced like a live feed or looped), cameras, arrays.

Every source yields BGR ``uint8`` frames of shape ``(h, w, 3)`` one at a time
through :meth:`FrameStream.read` (None at the end), so nothing is held beyond
the current frame. A *live* source (a camera, a file paced at its frame rate
with ``realtime=True``, an :class:`ArrayStream` with ``live=True``) does not
wait for the pipeline: when the pipeline falls behind, frames are dropped at
the queue (:func:`workbench.stream.runner.run_stream`) and counted.
"""

from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path
from typing import Callable, Protocol, Sequence, runtime_checkable

import cv2
import numpy as np

from workbench.core.errors import InputFileError

_CAMERA = re.compile(r"camera:(\d+)$")


@runtime_checkable
class FrameStream(Protocol):
    """What the stream pipeline reads from.

    Attributes
    ----------
    name : str
        For messages (a path, ``camera:0``).
    width, height : int
        Frame size.
    fps : float
        Nominal frame rate (what an output video gets).
    live : bool
        Frames arrive on their own clock: the pipeline drops frames rather than making the source wait.
    """

    name: str
    width: int
    height: int
    fps: float
    live: bool

    def read(self) -> np.ndarray | None:
        """The next ``(h, w, 3) uint8`` frame, or None at the end of the stream."""

    def close(self) -> None:
        """Release the device or file."""


class _Pacer:
    """Sleeps so that successive calls are ``1 / fps`` apart (a file played as a live feed)."""

    def __init__(self, fps: float | None):
        self.period = 1.0 / fps if fps else 0.0
        self.due = None
        self.slept = 0.0  # seconds slept in the last wait
        self.late = 0  # frame periods that passed with no frame delivered: a camera would have dropped them

    def wait(self) -> None:
        self.slept = 0.0
        if not self.period:
            return
        now = time.perf_counter()
        if self.due is None:
            self.due = now
        elif now < self.due:
            self.slept = self.due - now
            time.sleep(self.slept)
        else:
            self.late += int((now - self.due) / self.period)
        # A late frame does not make the next ones come faster (no catch-up burst).
        self.due = max(self.due, now) + self.period


class _Paced:
    """A source whose reads a :class:`_Pacer` (``self._pacer``) spaces out."""

    @property
    def last_wait(self) -> float:
        """Seconds the last ``read`` slept to keep the frame rate (not decoding time)."""
        return self._pacer.slept

    @property
    def late(self) -> int:
        """Frame periods so far in which the reader was too late to deliver a frame (a paced source whose
        reader did not keep up: a camera would have dropped these frames)."""
        return self._pacer.late


def _capture(path: Path) -> cv2.VideoCapture:
    """OpenCV's FFmpeg reader of ``path`` with one decoding thread (any other backend if FFmpeg fails).

    The stream decodes in a thread of its own beside the pipeline's and the encoder's, all on the same
    cores, so libavcodec's frame threads add CPU and no speed: at 1080p one thread took 4.7 ms of CPU a
    frame against 5.2-5.8 ms with two (2-core AMD EPYC), for 4.7 against 3.5 ms of wall time.
    """
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_N_THREADS, 1])
    if cap.isOpened():
        return cap
    cap.release()
    return cv2.VideoCapture(str(path))


class FileStream(_Paced):
    """A video file read sequentially, optionally looped, transformed and paced.

    Parameters
    ----------
    path : path-like
        Any video OpenCV (FFmpeg) decodes.
    realtime : bool
        Deliver frames at the file's frame rate, as a camera would (a live source: frames the
        pipeline cannot take in time are dropped). False: as fast as the pipeline takes them,
        nothing dropped.
    loops : int or None
        Play the file this many times (None: forever; use ``max_frames``).
    max_frames : int, optional
        Stop after this many frames in all.
    transform : callable, optional
        Applied to every decoded frame, e.g. a rescale (``(h, w, 3) -> (h', w', 3)``).

    Raises
    ------
    InputFileError
        The file does not exist, is not a video, or cannot be decoded.
    """

    def __init__(self, path: str | os.PathLike, *, realtime: bool = False, loops: int | None = 1,
                 max_frames: int | None = None, transform: Callable[[np.ndarray], np.ndarray] | None = None):
        from workbench.video.io import open_frames

        src = open_frames(path)  # clear errors for a missing, empty or undecodable file
        if src.is_image:
            raise InputFileError(path, "is an image, not a video: stream a video file or camera:N")
        self.path = Path(path)
        self.name = str(path)
        self.fps = float(src.fps)
        self.live = bool(realtime)
        self.loops = loops
        self.max_frames = max_frames
        self.transform = transform
        self.frame_count = src.frame_count
        self._cap = _capture(self.path)
        self._loop = 0
        self._n = 0
        self._pacer = _Pacer(self.fps if realtime else None)
        self._first = self._decode()
        if self._first is None:
            raise InputFileError(path, "no frame can be decoded")
        self.height, self.width = self._first.shape[:2]

    @property
    def expected_frames(self) -> int | None:
        """How many frames this stream will deliver (None: without end)."""
        total = None if self.loops is None else self.frame_count * self.loops
        return self.max_frames if total is None else min(total, self.max_frames or total)

    def _decode(self) -> np.ndarray | None:
        ok, frame = self._cap.read()
        if not ok or frame is None:
            self._loop += 1
            if self.loops is not None and self._loop >= self.loops:
                return None
            self._cap.release()
            self._cap = _capture(self.path)
            ok, frame = self._cap.read()
            if not ok or frame is None:
                return None
        return frame if self.transform is None else self.transform(frame)

    def read(self) -> np.ndarray | None:
        if self.max_frames is not None and self._n >= self.max_frames:
            return None
        if self._first is not None:
            frame, self._first = self._first, None
        else:
            frame = self._decode()
        if frame is None:
            return None
        self._pacer.wait()
        self._n += 1
        return frame

    def close(self) -> None:
        self._cap.release()


class CameraStream:
    """A camera through OpenCV (``cv2.VideoCapture(index)``); always live.

    Raises
    ------
    InputFileError
        There is no camera at ``index`` (named ``camera:N`` in the message).
    """

    def __init__(self, index: int = 0):
        self.name = f"camera:{index}"
        self.live = True
        if sys.platform.startswith("linux") and not any(Path("/dev").glob("video*")):
            # OpenCV would print V4L warnings and fail anyway: say it plainly.
            raise InputFileError(self.name, "no camera on this machine (no /dev/video* device)")
        self._cap = cv2.VideoCapture(int(index))
        if not self._cap.isOpened():
            self._cap.release()
            raise InputFileError(self.name, f"cannot open camera {index} (cv2.VideoCapture failed)")
        ok, frame = self._cap.read()
        if not ok or frame is None:
            self._cap.release()
            raise InputFileError(self.name, "the camera opened but delivers no frames")
        self._first = frame
        self.height, self.width = frame.shape[:2]
        fps = float(self._cap.get(cv2.CAP_PROP_FPS))
        self.fps = fps if 1.0 <= fps <= 240.0 else 30.0

    def read(self) -> np.ndarray | None:
        if self._first is not None:
            frame, self._first = self._first, None
            return frame
        ok, frame = self._cap.read()
        return frame if ok else None

    def close(self) -> None:
        self._cap.release()


class ArrayStream(_Paced):
    """Frames from memory, cycled: a synthetic or pre-decoded source (tests, benchmarks).

    Parameters
    ----------
    frames : sequence of (h, w, 3) uint8
        Cycled through until ``count`` frames were delivered.
    count : int, optional
        Frames in all (default ``len(frames)``).
    fps : float, optional
        Pace delivery at this rate; None: as fast as they are taken.
    live : bool
        Whether the pipeline may drop frames (a camera-like source) or must take every one.
    name : str

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.stream import ArrayStream
    >>> black, white = np.zeros((48, 64, 3), np.uint8), np.full((48, 64, 3), 255, np.uint8)
    >>> stream = ArrayStream([black, white], count=5)
    >>> stream.width, stream.height, stream.fps
    (64, 48, 30.0)
    >>> shades = []
    >>> while (frame := stream.read()) is not None:
    ...     shades.append(int(frame[0, 0, 0]))
    >>> shades  # cycled until count frames were delivered
    [0, 255, 0, 255, 0]
    """

    def __init__(self, frames: Sequence[np.ndarray], *, count: int | None = None, fps: float | None = None,
                 live: bool = False, name: str = "frames"):
        if not len(frames):
            raise ValueError("ArrayStream needs at least one frame")
        self.frames = frames
        self.count = len(frames) if count is None else int(count)
        self.name = name
        self.live = bool(live)
        self.fps = float(fps) if fps else 30.0
        self.height, self.width = frames[0].shape[:2]
        self._pacer = _Pacer(fps)
        self._n = 0

    def read(self) -> np.ndarray | None:
        if self._n >= self.count:
            return None
        self._pacer.wait()
        frame = self.frames[self._n % len(self.frames)]
        self._n += 1
        return frame

    def close(self) -> None:
        pass


def open_stream(spec: str | os.PathLike, *, realtime: bool = False, loops: int | None = 1,
                max_frames: int | None = None) -> FrameStream:
    """A :class:`CameraStream` for ``camera:N``, else a :class:`FileStream` of the file ``spec``."""
    m = _CAMERA.match(str(spec))
    if m:
        return CameraStream(int(m.group(1)))
    return FileStream(spec, realtime=realtime, loops=loops, max_frames=max_frames)
