"""Streaming video and image input/output.

:func:`open_frames` reads a video file or a single image one frame at a time
(:class:`FrameSource`); :class:`VideoEncoder` writes H.264 through ffmpeg (or a
PNG sequence) atomically, with the input's audio carried over;
:func:`footage_fingerprint` and :func:`footage_mismatch` tell whether a video
is the footage a Performance was fitted on; :func:`exif_focal` reads a photo's
focal length from its EXIF where it can be trusted.
"""

from workbench.video.exif import ExifFocal, exif_focal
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
    "ExifFocal", "FrameSource", "IMAGE_SUFFIXES", "PRESETS", "VideoEncoder", "VideoWriter", "check_room", "exif_focal", "ffmpeg_exe",
    "footage_fingerprint", "footage_mismatch", "fps_fraction", "has_audio", "open_frames",
]
