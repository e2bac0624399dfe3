"""Original | edited: two videos of one size side by side, as a video and as a still."""

from __future__ import annotations

import cv2
import numpy as np

from workbench.core.io import atomic_path
from workbench.video.encode import VideoEncoder
from workbench.video.io import open_frames

__all__ = ["side_by_side"]


def side_by_side(original, edited, video_out, png_out, *, frames: tuple = (0,)) -> None:
    """Original | edited, as a video and as a still of the given frames (one row each).

    Parameters
    ----------
    original, edited : path-like
        Two videos of one size and frame count (the edited one made from the original).
    video_out : path-like
        The side-by-side video (H.264), twice as wide.
    png_out : path-like or None
        A still of ``frames`` stacked (one row each); None writes none.
    frames : tuple of int
    """
    a, b = open_frames(original), open_frames(edited)
    rows = []
    with VideoEncoder(video_out, a.fps, (a.width * 2, a.height)) as enc:
        for (i, fa), (_, fb) in zip(a.frames(), b.frames()):
            pair = np.hstack([fa, fb])
            enc.write(pair)
            if i in frames:
                rows.append(pair)
    if png_out is not None and rows:
        with atomic_path(png_out) as tmp:
            cv2.imwrite(str(tmp), np.vstack(rows))
