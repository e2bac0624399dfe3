"""Streaming edits: an identity edit applied to frames as they arrive (paper sec. 9.1).

:func:`stream_edit` is ``workbench stream``: it opens a source
(:func:`open_stream`: a video file, optionally paced like a live feed, or a
camera), applies an identity edit frame by frame with a
:class:`StreamEditor` (track, fit expression and pose with the identity
fixed, render) and writes the result. :func:`run_stream` is its loop
(a :class:`StreamRunner`), with decoding and encoding on their own
threads; it returns a
:class:`StreamSummary` (frames, FPS, per-step times, memory).
:func:`edit_from_strokes` makes the edit from a stroke file in one call.
"""

from workbench.stream.editor import FrameResult, StreamEditor, StreamSettings, edit_from_strokes
from workbench.stream.report import StreamSummary, final_report
from workbench.stream.runner import StreamRunner, run_stream, stream_edit
from workbench.stream.sources import ArrayStream, CameraStream, FileStream, FrameStream, open_stream

__all__ = [
    "ArrayStream", "CameraStream", "FileStream", "FrameResult", "FrameStream", "StreamEditor", "StreamRunner",
    "StreamSettings", "StreamSummary", "edit_from_strokes", "final_report", "open_stream", "run_stream",
    "stream_edit",
]
