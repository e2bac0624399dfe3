"""Kept for compatibility: the names of the former ``workbench.stream.pipeline``, re-exported from their new homes.

The streaming code (paper sec. 9.1) now lives in

- :mod:`workbench.stream.editor`: :class:`StreamEditor`, :class:`StreamSettings`, :class:`FrameResult`,
  :class:`FrameAnalysis`, :data:`STEPS`, :func:`edit_from_strokes`;
- :mod:`workbench.stream.runner`: :func:`run_stream`, :func:`stream_edit`;
- :mod:`workbench.stream.process_stats`: :func:`rss_mb`, :func:`peak_rss_mb`;
- :mod:`workbench.stream.report`: :class:`StreamSummary`, :func:`final_report`;
- :mod:`workbench.stream.sinks`: the preview window and the tee.

Import from those; this module only keeps old imports working.
"""

from __future__ import annotations

from workbench.stream.editor import STEPS, FrameAnalysis, FrameResult, StreamEditor, StreamSettings, edit_from_strokes
from workbench.stream.process_stats import _cpu_seconds, _proc_status_mb, _Reservoir, peak_rss_mb, rss_mb
from workbench.stream.report import StreamSummary, _line, final_report
from workbench.stream.runner import _END, run_stream, stream_edit
from workbench.stream.sinks import _Preview, _Tee

__all__ = ["STEPS", "FrameAnalysis", "FrameResult", "StreamEditor", "StreamSettings", "StreamSummary",
           "edit_from_strokes", "final_report", "peak_rss_mb", "rss_mb", "run_stream", "stream_edit",
           # private names the old module had, for code that reached into it
           "_END", "_Preview", "_Reservoir", "_Tee", "_cpu_seconds", "_line", "_proc_status_mb"]
