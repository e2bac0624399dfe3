"""Joining the chunks of one render into one video, without re-encoding (ffmpeg's concat demuxer)."""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path

from workbench.core.errors import InputFileError
from workbench.core.io import atomic_path
from workbench.video.encode import _tail, ffmpeg_exe, has_audio, mux_audio

__all__ = ["concat_videos"]


def concat_videos(segments: list, output: str | os.PathLike, *, fps: float, n_frames: int,
                  audio_from: str | os.PathLike | None = None) -> None:
    """Join video segments of one encoding into ``output`` without re-encoding (ffmpeg's concat demuxer),
    with the audio of ``audio_from`` where it has some; written atomically.

    Parameters
    ----------
    segments : list of path-like
        In order; made by :class:`VideoEncoder` with the same settings (chunks of one render).
    output : path-like
        .mp4 or .mkv.
    fps : float
    n_frames : int
        Frames of the joined video (the audio is cut there).
    audio_from : path-like, optional
    """
    output = Path(output)
    container = "mp4" if output.suffix.lower() == ".mp4" else "matroska"
    with atomic_path(output) as tmp, tempfile.NamedTemporaryFile("w", suffix=".txt", dir=output.parent,
                                                                 prefix=f".{output.stem}.") as listing:
        # The concat demuxer's own list format: one "file '<path>'" line per segment, quotes escaped.
        listing.write("".join("file '" + str(Path(p).resolve()).replace("'", "'\\''") + "'\n" for p in segments))
        listing.flush()
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-nostats", "-loglevel", "error", "-y", "-f", "concat",
               "-safe", "0", "-i", listing.name, "-map", "0:v:0", "-c", "copy",
               *(["-movflags", "+faststart"] if container == "mp4" else []), "-f", container, str(tmp)]
        run = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             start_new_session=True)
        if run.returncode != 0:
            raise InputFileError(output, f"ffmpeg could not join {len(segments)} segments (exit code "
                                 f"{run.returncode}): " + _tail(run.stderr.decode("utf-8", "replace").splitlines()))
        if audio_from is not None and has_audio(audio_from):
            mux_audio(tmp, Path(audio_from), output, duration=n_frames / fps, container=container)
