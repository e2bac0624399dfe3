"""Sinks of a stream besides the encoder (paper sec. 9.1, streaming): a preview window, a tee.

A sink is any object with ``write(frame)`` taking ``(h, w, 3) uint8`` BGR frames, e.g.
:class:`workbench.video.encode.VideoEncoder`; :func:`workbench.stream.runner.run_stream` calls it
from its writer thread.
"""

from __future__ import annotations

import cv2
import numpy as np

from workbench.core.errors import InputFileError


class _Tee:
    """Writes each frame to every sink in turn.

    Parameters
    ----------
    sinks : list
        Objects with ``write(frame)``.

    Attributes
    ----------
    _proc : subprocess.Popen or None
        The first sink's encoder process (a VideoEncoder's ffmpeg), for the runner's CPU split.
    """

    def __init__(self, sinks):
        self.sinks = sinks
        self._proc = next((getattr(s, "_proc", None) for s in sinks if getattr(s, "_proc", None)), None)

    def write(self, frame: np.ndarray) -> None:
        """Write one ``(h, w, 3) uint8`` frame to every sink."""
        for s in self.sinks:
            s.write(frame)


class _Preview:
    """An OpenCV window (``q`` or Esc stops the stream).

    Parameters
    ----------
    name : str
        The stream's name, in the window's title and in the error without a GUI.

    Raises
    ------
    InputFileError
        OpenCV was built without GUI support (the headless wheel).
    """

    def __init__(self, name: str):
        self.title = f"workbench stream: {name}"
        try:
            cv2.namedWindow(self.title, cv2.WINDOW_NORMAL)
        except cv2.error as exc:
            raise InputFileError(name, "--preview needs an OpenCV build with GUI support (opencv-python, not "
                                       f"the headless wheel): {str(exc).strip().splitlines()[-1]}") from None

    def write(self, frame: np.ndarray) -> None:
        """Show one ``(h, w, 3) uint8`` frame; ``q`` or Esc raises KeyboardInterrupt (the stream stops)."""
        cv2.imshow(self.title, frame)
        if cv2.waitKey(1) & 0xFF in (ord("q"), 27):
            raise KeyboardInterrupt
