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

    def read(self, index: int) -> np.ndarray:
        """One frame by index."""
        for _, frame in self.frames(index, index + 1):
            return frame
        raise InputFileError(self.path, f"has no frame {index} (it has {self.frame_count})")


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
