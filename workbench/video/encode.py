"""Streaming, atomic video output: H.264 through ffmpeg, or a PNG sequence.

Frames are BGR ``uint8`` arrays of shape ``(h, w, 3)``, as OpenCV returns them
and as :func:`workbench.video.io.open_frames` reads them back.

Formats, picked from the output path:

``.mp4`` / ``.mkv``, lossy (default)
    H.264 (libx264), ``yuv420p`` (converted here, BT.601 TV range, tagged so),
    ``-crf 18 -preset veryfast`` by default; ``.mp4`` gets
    ``+faststart`` (index first, so it plays while downloading). 4:2:0 needs an
    even width and height: an odd size is padded by replicating the last
    column / row, so the video is ``(w + w % 2) x (h + h % 2)``
    (:attr:`VideoEncoder.output_size`).
``.mp4`` / ``.mkv``, ``lossless=True``
    H.264 RGB (libx264rgb, ``-qp 0``): the decoded frames equal the written
    ones bit for bit through OpenCV (checked in the tests), any size, no
    padding. Chosen over FFV1 because it stays H.264 in an ``.mp4`` (FFV1 is
    Matroska-only) and is smaller; both decode exactly. High 4:4:4 Predictive
    is not played by browsers: it is an intermediate format for exact
    processing, not for publishing.
a directory, or a path without suffix
    A PNG sequence ``frame_000000.png``, ``frame_000001.png``, ... (lossless).

Every output is written under a temporary name next to the target and renamed
onto it only when :meth:`VideoEncoder.close` succeeds; on an error or
interrupt nothing is left under the output name and an older file there is
untouched.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import os
import re
import shutil
import subprocess
import tempfile
import threading
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np

from workbench.core.errors import InputFileError
from workbench.core.io import atomic_path
from workbench.core.threads import name_this_thread

__all__ = ["VideoEncoder", "has_audio", "ffmpeg_exe", "fps_fraction", "mux_audio"]

VIDEO_SUFFIXES = {".mp4", ".mkv"}
_FRAME_NAME = re.compile(r"frame_\d{6,}\.png")
_STDERR_LINES = 12  # ffmpeg stderr lines kept for error messages (a bounded buffer, not the whole log)
# Audio codecs an .mp4 holds as they are (others are re-encoded to AAC); Matroska holds any.
_MP4_AUDIO_COPY = {"aac", "mp3", "alac", "ac3", "eac3"}


def ffmpeg_exe() -> str:
    """Path of the ffmpeg binary shipped with imageio-ffmpeg (or ``$IMAGEIO_FFMPEG_EXE``)."""
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def fps_fraction(fps: float | Fraction) -> Fraction:
    """Frame rate as an exact fraction, for ffmpeg's ``-r``.

    A ``Fraction`` is used as it is. A float within a relative 1e-5 of an NTSC
    rate ``n * 1000 / 1001`` (29.97, 23.976, 59.94, and the 29.97002997... that
    OpenCV reports for such videos) becomes that rate, e.g. ``30000/1001``;
    other floats become the nearest fraction (25 -> 25/1, 12.5 -> 25/2).
    Integer rates are never snapped (they are 1e-3 away from any NTSC rate).

    Raises
    ------
    ValueError
        If ``fps`` is not a positive finite number.

    Examples
    --------
    >>> from workbench.video import fps_fraction
    >>> fps_fraction(29.97), fps_fraction(25), fps_fraction(12.5)
    (Fraction(30000, 1001), Fraction(25, 1), Fraction(25, 2))
    """
    if isinstance(fps, Fraction):
        rate = fps
    else:
        f = float(fps)
        if not np.isfinite(f) or f <= 0:
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        n = round(f * 1001 / 1000)
        ntsc = Fraction(n * 1000, 1001)
        if n > 0 and ntsc.denominator != 1 and abs(f - float(ntsc)) <= 1e-5 * f:
            rate = ntsc
        else:
            rate = Fraction(f).limit_denominator(1_000_000)
    if rate <= 0:
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    return rate


def _probe(path: Path) -> str:
    """``ffmpeg -i path`` stderr (the stream listing); ffmpeg exits 1 there as no output is given."""
    run = subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-i", str(path)],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return run.stderr.decode("utf-8", "replace")


def _audio_codec(path: str | os.PathLike) -> str | None:
    """Codec name of the first audio stream of ``path`` (e.g. ``"aac"``), or None without audio.

    Raises
    ------
    InputFileError
        If ``path`` does not exist, is a directory or ffmpeg cannot read it.
    """
    path = Path(path)
    if not path.exists():
        raise InputFileError(path, "file not found")
    if path.is_dir():
        raise InputFileError(path, "is a directory, expected a video file")
    info = _probe(path)
    streams = [ln for ln in info.splitlines() if re.match(r"\s*Stream #", ln)]
    if not streams:
        raise InputFileError(path, "not a media file ffmpeg can read: " + _tail(info.splitlines(), 3))
    for line in streams:
        # Match the stream type field only: "Audio:" may also appear in metadata lines.
        m = re.search(r": Audio: ([\w-]+)", line)
        if m:
            return m.group(1)
    return None


def has_audio(path: str | os.PathLike) -> bool:
    """Whether the media file ``path`` has an audio stream (from ``ffmpeg -i`` output).

    Raises
    ------
    InputFileError
        If ``path`` does not exist or ffmpeg cannot read it.
    """
    return _audio_codec(path) is not None


def _tail(lines, n: int = _STDERR_LINES) -> str:
    lines = [ln.strip() for ln in lines if ln.strip()]
    return " | ".join(lines[-n:]) if lines else "(no message)"


def _blocking_file(path: Path) -> Path | None:
    """The nearest existing ancestor of ``path`` if it is not a directory (so nothing can go there)."""
    for parent in path.parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def _cannot_create(path: Path, what: str, e: OSError) -> InputFileError:
    blocker = _blocking_file(path)
    why = f"{blocker} is a file, not a directory" if blocker is not None else (e.strerror or str(e))
    return InputFileError(path, f"cannot create the output {what}: {why}")


class _Abort(Exception):
    """Thrown into atomic_path to make it discard the temporary file."""


def _discard(ctx) -> None:
    """Leave an ``atomic_path`` context on the error path: remove its temporary file."""
    with contextlib.suppress(_Abort, OSError):
        ctx.__exit__(_Abort, _Abort(), None)


#: Bytes per pixel per frame that an output takes, for the free-space check before a render. Measured on
#: the shared clips d12 and d13 (60 frames): H.264 at crf 18 0.009-0.013, lossless RGB H.264 0.43-0.50;
#: a PNG sequence of natural frames is about half of raw RGB. A margin of about 1.5x is included.
BYTES_PER_PIXEL = {"h264": 0.02, "lossless": 0.75, "png": 1.5}

#: libx264's tunings (None: none).
TUNES = (None, "zerolatency", "film", "animation", "grain", "stillimage", "fastdecode")

#: ``key=value`` pairs joined by ``:``, as libx264's ``-x264-params`` takes them (a value may hold ``,``).
_X264_PARAMS = re.compile(r"[a-z0-9][a-z0-9_-]*=[\w.,+/-]+(:[a-z0-9][a-z0-9_-]*=[\w.,+/-]+)*")

#: libx264's presets, fastest first.
PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower", "veryslow")


@functools.lru_cache(maxsize=32)
def check_x264_params(params: str) -> None:
    """Refuse ``params`` that are not ``key=value`` pairs, or that libx264 does not take.

    libx264 only warns about an option it does not know and encodes without it; a one-frame encode
    of a blank picture (about 0.1 s) reads its warnings first, so a typo fails before any work. Once
    per process for params that pass (every stream's default has params); a refusal is not cached.

    Raises
    ------
    ValueError
        With libx264's message.
    """
    if not _X264_PARAMS.fullmatch(params):
        raise ValueError(f"x264_params must be key=value pairs joined by ':', got {params!r}")
    run = subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "warning", "-f", "lavfi",
                          "-i", "color=size=64x64", "-frames:v", "1", "-c:v", "libx264", "-x264-params", params,
                          "-f", "null", "-"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    bad = [ln.split("] ", 1)[-1] for ln in run.stderr.splitlines() if "Error" in ln or "error" in ln]
    if bad or run.returncode:
        raise ValueError(f"libx264 does not take x264_params {params!r}: " + ("; ".join(bad) or run.stderr[-300:]))


def _is_sequence(path: Path) -> bool:
    """A PNG-sequence output: an existing folder, or a path without a suffix."""
    return path.is_dir() or path.suffix == ""


def check_room(path: str | os.PathLike, size: tuple[int, int], n_frames: int, *, lossless: bool = False) -> None:
    """Refuse a video output whose estimated size (:data:`BYTES_PER_PIXEL`) exceeds the free space.

    Parameters
    ----------
    path : path-like
        ``.mp4`` / ``.mkv``, or a folder for a PNG sequence (as :class:`VideoEncoder`).
    size : (2,) int
        ``(width, height)``.
    n_frames : int
    lossless : bool

    Raises
    ------
    InputFileError
        Too little space (:func:`workbench.core.io.check_free_space`).
    """
    from workbench.core.io import check_free_space

    path = Path(path)
    kind = "png" if _is_sequence(path) else "lossless" if lossless else "h264"
    w, h = size
    check_free_space(path, int(BYTES_PER_PIXEL[kind] * w * h * n_frames), f"{n_frames} frames of {w}x{h}")


class VideoEncoder:
    """Streaming video output, atomic.

    Frames go to a temporary file (or directory) beside ``path`` that is
    renamed onto ``path`` when :meth:`close` succeeds; on an exception (or
    ``KeyboardInterrupt``) inside the ``with`` block, nothing is left under the
    output name (and an existing file there is untouched). Frames are piped to
    ffmpeg one at a time, so memory does not grow with the number of frames.

    Parameters
    ----------
    path : path-like
        ``.mp4`` or ``.mkv``: H.264 video. An existing directory, or a path
        without suffix: a PNG sequence ``frame_000000.png``, ... in that
        directory. An existing directory is replaced as a whole on success, so
        it may only hold an earlier PNG sequence (or nothing).
    fps : float or fractions.Fraction
        Frames per second, kept exactly (see :func:`fps_fraction`: 29.97 is
        written as 30000/1001). Ignored by a PNG sequence.
    size : (2,) int
        ``(width, height)`` of the frames passed to :meth:`write`.
    lossless : bool, optional
        Bit-exact H.264 RGB (libx264rgb, ``-qp 0``) instead of lossy
        ``yuv420p``. A PNG sequence is always lossless.
    audio_from : path-like, optional
        A media file; if it has an audio stream, the finished video gets it
        (copied when the container holds the codec, else AAC), cut to the
        video's duration. If it has none, nothing happens. Ignored by a PNG
        sequence.
    crf : int, optional
        libx264 constant rate factor for lossy output, 0 (best) to 51.
    preset : str, optional
        libx264's speed/size trade-off (:data:`PRESETS`), default "veryfast". ``workbench stream``
        uses "superfast" at crf 17 with its ``x264_params``: 0.65x the CPU, as steady an output
        (measured in docs/stream.md, "The encoder"); "ultrafast" costs 0.4x, for files two to four
        times larger and more flicker.
    tune : {None, "zerolatency", "film", ...}, optional
        libx264's ``-tune`` (:data:`TUNES`): "zerolatency" encodes each frame as it comes (no
        lookahead, sliced threads), for live output.
    x264_params : str, optional
        libx264 options over the preset and tune, ``key=value`` pairs joined by ``:`` (ffmpeg's
        ``-x264-params``), e.g. the live stream's :data:`workbench.stream.editor.LIVE_X264_PARAMS`.
        An option libx264 does not know makes :meth:`write` fail with libx264's message.
    expected_frames : int, optional
        How many frames will be written. The output's size is then estimated
        (:data:`BYTES_PER_PIXEL`) and checked against the free space before
        anything is written.

    Attributes
    ----------
    path : pathlib.Path
    size : (2,) int
        ``(width, height)`` of the input frames.
    output_size : (2,) int
        ``(width, height)`` of the encoded video: ``size`` rounded up to even
        for lossy H.264 (4:2:0), else ``size``.
    fps : fractions.Fraction
    n_frames : int
        Frames written so far.

    Raises
    ------
    InputFileError
        If the output cannot be created (a parent is a file, no permission,
        an unsupported suffix, a directory with other files, too little free
        space for ``expected_frames``), ``audio_from``
        cannot be read, or ffmpeg fails (its last stderr lines are in the
        message). Nothing is left under ``path`` then.

    Examples
    --------
    >>> src = open_frames("in.mp4")  # doctest: +SKIP
    >>> with VideoEncoder("out.mp4", src.fps, (src.width, src.height), audio_from=src.path) as enc:  # doctest: +SKIP
    ...     for _, frame in src.frames():
    ...         enc.write(frame)
    """

    def __init__(self, path: str | os.PathLike, fps: float | Fraction, size: tuple[int, int], *,
                 lossless: bool = False, audio_from: str | os.PathLike | None = None, crf: int = 18,
                 preset: str = "veryfast", tune: str | None = None, x264_params: str | None = None,
                 expected_frames: int | None = None):
        self.path = Path(path)
        self.size = (int(size[0]), int(size[1]))
        if min(self.size) <= 0:
            raise ValueError(f"size must be positive (width, height), got {size!r}")
        if not 0 <= int(crf) <= 51:
            raise ValueError(f"crf must be in 0..51, got {crf!r}")
        if preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {preset!r}")
        if tune not in TUNES:
            raise ValueError(f"tune must be one of {', '.join(str(t) for t in TUNES)}, got {tune!r}")
        if x264_params is not None:
            check_x264_params(x264_params)
        self.preset, self.tune, self.x264_params = preset, tune, x264_params
        self.fps = fps_fraction(fps)
        self.lossless = bool(lossless)
        self.crf = int(crf)
        self.n_frames = 0
        self._closed = False
        self._proc: subprocess.Popen | None = None
        self._ctx = None  # atomic_path context of a video file
        self._tmp: Path | None = None  # temporary file or directory being written
        self._stderr: collections.deque = collections.deque(maxlen=_STDERR_LINES)
        self._stderr_thread: threading.Thread | None = None
        self._pad: np.ndarray | None = None

        self.is_sequence = _is_sequence(self.path)
        suffix = self.path.suffix.lower()
        if not self.is_sequence and suffix not in VIDEO_SUFFIXES:
            raise InputFileError(self.path, f"unsupported output type {self.path.suffix!r}: use .mp4, .mkv, "
                                 "or a directory (or a path without suffix) for a PNG sequence")
        self.container = None if self.is_sequence else ("mp4" if suffix == ".mp4" else "matroska")
        # Probe the audio source up front so that a bad path fails before any encoding work.
        self._audio_codec = None
        self.audio_from = None if audio_from is None or self.is_sequence else Path(audio_from)
        if self.audio_from is not None:
            self._audio_codec = _audio_codec(self.audio_from)

        w, h = self.size
        if self.is_sequence or self.lossless:
            self.output_size = self.size
        else:
            self.output_size = (w + w % 2, h + h % 2)
            if self.output_size != self.size:
                self._pad = np.empty((self.output_size[1], self.output_size[0], 3), np.uint8)

        if expected_frames:
            check_room(self.path, self.size, expected_frames, lossless=self.lossless)
        if self.is_sequence:
            self._open_sequence()
        else:
            self._open_video()

    # ----------------------------------------------------------------- opening

    def _open_sequence(self) -> None:
        p = self.path
        if p.exists() and not p.is_dir():
            raise InputFileError(p, "exists and is not a directory (a path without suffix is a PNG sequence)")
        if p.is_dir():
            # The directory is replaced as a whole on success; refuse to delete anything but frames.
            others = [e.name for e in os.scandir(p) if not (_FRAME_NAME.fullmatch(e.name) and e.is_file())]
            if others:
                raise InputFileError(p, f"directory holds files other than a PNG sequence ({others[0]!r}, ...); "
                                     "it would be replaced: give an empty or new directory")
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            self._tmp = Path(tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".part", dir=p.parent))
        except OSError as e:
            raise _cannot_create(p, "directory", e) from e

    def _open_video(self) -> None:
        try:
            self._ctx = atomic_path(self.path)
            self._tmp = self._ctx.__enter__()
        except OSError as e:
            self._ctx = None
            raise _cannot_create(self.path, "file", e) from e
        w, h = self.output_size
        if self.lossless:
            # libx264rgb takes bgr24 as it is (no colour conversion) and -qp 0 is mathematically lossless.
            codec = ["-c:v", "libx264rgb", "-qp", "0", "-preset", self.preset, "-pix_fmt", "bgr24"]
        else:
            # BT.601 is what swscale converts with by default (and what OpenCV decodes with): tag it so.
            codec = ["-c:v", "libx264", "-crf", str(self.crf), "-preset", self.preset, "-pix_fmt", "yuv420p",
                     "-colorspace", "smpte170m", "-color_range", "tv", *(["-tune", self.tune] if self.tune else []),
                     *(["-x264-params", self.x264_params] if self.x264_params else [])]
        # With audio, the remux in close() writes the final file and moves the index to the front.
        faststart = ["-movflags", "+faststart"] if self.container == "mp4" and self._audio_codec is None else []
        # -r as a rational (30000/1001, not 29.97): the container's frame rate and timestamps stay exact.
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostats", "-loglevel", "error", "-y",
               "-f", "rawvideo", "-pix_fmt", "bgr24" if self.lossless else "yuv420p", "-s", f"{w}x{h}",
               "-r", str(self.fps), "-i", "pipe:0",
               "-an", *codec, *faststart, "-f", self.container, str(self._tmp)]
        # subprocess rather than imageio_ffmpeg.write_frames: that one lets ffmpeg's stderr go to the
        # terminal (no stderr lines for our error message), resizes (not pads) odd sizes by default and
        # ties ffmpeg's lifetime to a generator; here every argument and the shutdown are ours.
        try:
            self._proc = subprocess.Popen(
                cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                # Own process group: a Ctrl-C in the terminal reaches Python only, which then kills
                # ffmpeg and removes the temporary file (ffmpeg would otherwise finish it by itself).
                start_new_session=True)
        except OSError as e:
            ctx, self._ctx = self._ctx, None
            _discard(ctx)
            raise InputFileError(self.path, f"cannot run ffmpeg ({cmd[0]}): {e.strerror or e}") from e
        # Drain stderr in a thread: a full pipe would block ffmpeg and so our writes (deadlock);
        # only the last lines are kept, so memory stays bounded.
        self._stderr_thread = threading.Thread(target=self._drain, args=(self._proc.stderr,), daemon=True,
                                               name="workbench-ffmpeg-log")
        self._stderr_thread.start()

    def _drain(self, pipe) -> None:
        name_this_thread()
        for line in iter(pipe.readline, b""):
            self._stderr.append(line.decode("utf-8", "replace").rstrip())
        pipe.close()

    # ----------------------------------------------------------------- writing

    def write(self, frame: np.ndarray) -> None:
        """Append one frame.

        Parameters
        ----------
        frame : (h, w, 3) uint8
            BGR, of the encoder's ``size``.

        Raises
        ------
        ValueError
            If the frame has another shape or dtype, or the encoder is closed.
        InputFileError
            If ffmpeg or the file system fails; the output is discarded.
        """
        if self._closed:
            raise ValueError(f"{self.path}: write() on a closed VideoEncoder")
        frame = np.asarray(frame)
        w, h = self.size
        if frame.shape != (h, w, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame must be uint8 of shape ({h}, {w}, 3), got {frame.dtype} {frame.shape}")
        if self.is_sequence:
            name = self._tmp / f"frame_{self.n_frames:06d}.png"
            if not cv2.imwrite(str(name), frame):
                self._fail(f"cannot write {name.name} (disk full or no permission?)")
        else:
            if self._pad is not None:
                # Replicate the last column / row into the padding: no hard edge for the encoder to spend
                # bits on, and a crop back to `size` gives the frame.
                self._pad[:h, :w] = frame
                self._pad[h:, :w] = frame[h - 1:h]
                self._pad[:, w:] = self._pad[:, w - 1:w]
                frame = self._pad
            if not self.lossless:
                # 4:2:0 here (BT.601, TV range, 2x2 means: what the file is tagged with): half the bytes
                # through the pipe, and OpenCV's SIMD conversion costs 2 ms of a 1080p frame where
                # ffmpeg's bgr24 -> yuv420p took 7 ms (docs/stream.md, "The encoder").
                frame = cv2.cvtColor(frame, cv2.COLOR_BGR2YUV_I420)
            try:
                self._proc.stdin.write(np.ascontiguousarray(frame).data)
            except (BrokenPipeError, OSError, ValueError):
                self._fail("ffmpeg stopped while encoding")
        self.n_frames += 1

    # ----------------------------------------------------------------- finishing

    def close(self) -> None:
        """Finish the output and rename it onto :attr:`path`.

        Does nothing if already closed. On any failure (or interrupt) the
        temporary output is removed and the exception propagates.

        Raises
        ------
        InputFileError
            If ffmpeg fails or the rename fails.
        ValueError
            If no frame was written (an empty video is not readable).
        """
        if self._closed:
            return
        try:
            if self.n_frames == 0:
                raise ValueError(f"{self.path}: no frames were written; nothing saved")
            if self.is_sequence:
                self._commit_sequence()
            else:
                self._finish_ffmpeg()
                if self._audio_codec is not None:
                    self._mux_audio()
                ctx, self._ctx = self._ctx, None
                try:
                    ctx.__exit__(None, None, None)  # chmod and rename onto the output (or remove the temp)
                except OSError as e:
                    raise InputFileError(self.path, f"cannot rename the finished video onto it: "
                                         f"{e.strerror or e}") from e
            self._closed = True
        except BaseException:
            self._abort()
            raise

    def _finish_ffmpeg(self) -> None:
        try:
            self._proc.stdin.close()  # EOF: ffmpeg flushes the encoder and writes the index
        except (BrokenPipeError, OSError):
            pass  # ffmpeg died; its return code tells
        rc = self._proc.wait()
        self._stderr_thread.join()
        if rc != 0:
            self._fail("ffmpeg failed")

    def _mux_audio(self) -> None:
        """Remux the finished video with the audio of :attr:`audio_from` (the video stream is copied)."""
        mux_audio(self._tmp, self.audio_from, self.path, duration=self.n_frames / self.fps,
                  container=self.container, audio_codec=self._audio_codec)

    def _commit_sequence(self) -> None:
        tmp, p = self._tmp, self.path
        umask = os.umask(0)
        os.umask(umask)
        try:
            os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it 0700; give it what mkdir() would
            if not p.exists():
                os.replace(tmp, p)
            else:
                # rename() cannot replace a non-empty directory: move the old one aside, put the new
                # one in, then delete the old one (restored if the second rename fails).
                old = Path(tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".old", dir=p.parent))
                os.replace(p, old)  # onto an empty directory: allowed
                try:
                    os.replace(tmp, p)
                except BaseException:
                    os.replace(old, p)
                    raise
                shutil.rmtree(old, ignore_errors=True)
        except OSError as e:
            raise InputFileError(p, f"cannot rename the finished PNG sequence onto it: {e.strerror or e}") from e
        self._tmp = None

    def _fail(self, what: str) -> None:
        """Discard the output and raise InputFileError with ffmpeg's last stderr lines."""
        if self._proc is not None:
            with contextlib.suppress(OSError, ValueError):
                self._proc.stdin.close()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._proc.wait(timeout=10)
            if self._stderr_thread is not None:
                self._stderr_thread.join(timeout=10)
            if self._proc.returncode is not None:
                what += f" (exit code {self._proc.returncode})"
        self._abort()
        raise InputFileError(self.path, f"{what}: {_tail(self._stderr)}" if self._stderr else what)

    def _abort(self) -> None:
        """Stop ffmpeg and remove every temporary output. Idempotent; never raises."""
        self._closed = True
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
            with contextlib.suppress(OSError, ValueError):
                proc.stdin.close()
            proc.wait()
            if self._stderr_thread is not None:
                self._stderr_thread.join(timeout=10)
        if self._ctx is not None:
            ctx, self._ctx = self._ctx, None
            _discard(ctx)
        elif self._tmp is not None and self.is_sequence:
            shutil.rmtree(self._tmp, ignore_errors=True)
        self._tmp = None

    def __enter__(self) -> "VideoEncoder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self._abort()

    def __del__(self):
        # Never closed (no `with`, no close()): an unfinished output must not survive.
        if not getattr(self, "_closed", True):
            with contextlib.suppress(Exception):
                self._abort()


def mux_audio(video: Path, audio_from: Path, name: Path, *, duration: float, container: str,
              audio_codec: str | None = None) -> None:
    """Give the finished ``video`` (a temporary file, replaced in place) the audio of ``audio_from``.

    The video stream is copied; the audio too where the container takes it, else it is encoded as AAC.
    The audio is cut at the video's end (``duration`` seconds) rather than with ``-shortest``, which
    would also drop frames of the video when the audio is the shorter one. ``name`` is the final
    output, named in errors.
    """
    audio_codec = audio_codec if audio_codec is not None else _audio_codec(audio_from)
    try:
        fd, tmp2 = tempfile.mkstemp(prefix=f".{name.stem}.", suffix=".audio" + name.suffix, dir=video.parent)
    except OSError as e:
        raise InputFileError(name, f"cannot create a temporary file for adding the audio: {e.strerror or e}") from e
    os.close(fd)
    tmp2 = Path(tmp2)
    try:
        copy = container == "matroska" or audio_codec in _MP4_AUDIO_COPY
        for acodec in (["copy"] if copy else []) + ["aac"]:
            cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-nostats", "-loglevel", "error", "-y",
                   "-i", str(video), "-t", f"{float(duration):.6f}", "-i", str(audio_from),
                   "-map", "0:v:0", "-map", "1:a:0", "-c:v", "copy", "-c:a", acodec,
                   *(["-movflags", "+faststart"] if container == "mp4" else []), "-f", container, str(tmp2)]
            run = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                 start_new_session=True)
            if run.returncode == 0:
                break
        else:
            raise InputFileError(name, f"ffmpeg failed adding the audio of {audio_from} (exit code {run.returncode}): "
                                 + _tail(run.stderr.decode("utf-8", "replace").splitlines()))
        try:
            os.replace(tmp2, video)
        except OSError as e:
            raise InputFileError(name, f"cannot rename the video with audio: {e.strerror or e}") from e
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp2.unlink()
