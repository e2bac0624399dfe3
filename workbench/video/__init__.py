"""Streaming video and image input/output.

:func:`open_frames` reads a video file or a single image one frame at a time
(:class:`FrameSource`); :class:`VideoEncoder` writes H.264 through ffmpeg (or a
PNG sequence) atomically, with the input's audio carried over;
:func:`footage_fingerprint` and :func:`footage_mismatch` tell whether a video
is the footage a Performance was fitted on.
"""

from workbench.video.encode import PRESETS, VideoEncoder, check_room, ffmpeg_exe, fps_fraction, has_audio
from workbench.video.io import (
    IMAGE_SUFFIXES,
    FrameSource,
    VideoWriter,
    footage_fingerprint,
    footage_mismatch,
    open_frames,
)

__all__ = [
    "FrameSource", "IMAGE_SUFFIXES", "PRESETS", "VideoEncoder", "VideoWriter", "check_room", "ffmpeg_exe",
    "footage_fingerprint", "footage_mismatch", "fps_fraction", "has_audio", "open_frames",
]
