"""VideoEncoder: H.264 / lossless / PNG-sequence round trips, audio carry-over, atomicity, errors."""

from __future__ import annotations

import os
import re
import subprocess
import tracemalloc
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from workbench.core.errors import InputFileError
from workbench.video.encode import VideoEncoder, _probe, ffmpeg_exe, fps_fraction, has_audio
from workbench.video.io import open_frames


def gradient(i: int, w: int = 320, h: int = 240) -> np.ndarray:
    """(h, w, 3) uint8 BGR: smooth gradients moving by a few pixels per frame `i`."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    b = 128 + 100 * np.sin((x + 4 * i) / 23.0)
    g = 255 * y / max(h - 1, 1)
    r = 128 + 100 * np.cos((x + y - 3 * i) / 31.0)
    return np.dstack([b, g, r]).clip(0, 255).astype(np.uint8)


def noisy(i: int, w: int = 320, h: int = 240) -> np.ndarray:
    """A gradient with full-range noise: any lossy step would change it."""
    rng = np.random.default_rng(i)
    return (gradient(i, w, h) ^ rng.integers(0, 256, (h, w, 3), dtype=np.uint8) & 0x0F).astype(np.uint8)


def read_all(path) -> tuple:
    src = open_frames(path)
    return src, [f for _, f in src.frames()]


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def make_input(path, audio: bool, seconds: float = 1.0) -> None:
    """A small test video (testsrc, 30 fps), with a 440 Hz sine track of `seconds` if `audio`."""
    cmd = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y",
           "-f", "lavfi", "-i", "testsrc=size=160x120:rate=30:duration=1"]
    if audio:
        cmd += ["-f", "lavfi", "-i", f"sine=frequency=440:duration={seconds}", "-c:a", "aac"]
    cmd += ["-c:v", "libx264", "-pix_fmt", "yuv420p", str(path)]
    subprocess.run(cmd, check=True, stdin=subprocess.DEVNULL)


def top_level_boxes(path) -> list:
    """Types of the top-level boxes of an MP4 file, in file order."""
    types, data = [], Path(path).read_bytes()
    pos = 0
    while pos + 8 <= len(data):
        size, kind = int.from_bytes(data[pos:pos + 4], "big"), data[pos + 4:pos + 8]
        if size == 1:
            size = int.from_bytes(data[pos + 8:pos + 16], "big")
        types.append(kind)
        pos += size if size else len(data)
    return types


def duration(path) -> float:
    m = re.search(r"Duration: (\d+):(\d+):([\d.]+)", _probe(path))
    return int(m[1]) * 3600 + int(m[2]) * 60 + float(m[3])


# ---------------------------------------------------------------- round trips


def test_lossy_mp4_round_trip(tmp_path):
    out = tmp_path / "lossy.mp4"
    frames = [gradient(i) for i in range(30)]
    with VideoEncoder(out, 30, (320, 240)) as enc:
        for f in frames:
            enc.write(f)
    assert enc.output_size == (320, 240)
    src, got = read_all(out)
    assert (src.width, src.height, src.frame_count, len(got)) == (320, 240, 30, 30)
    assert src.fps == pytest.approx(30.0)
    assert min(psnr(a, b) for a, b in zip(frames, got)) > 35
    info = _probe(out)
    assert "Video: h264" in info and "yuv420p" in info
    boxes = top_level_boxes(out)  # +faststart: the index (moov) precedes the data (mdat)
    assert boxes.index(b"moov") < boxes.index(b"mdat")


def test_preset_ultrafast_and_bad_preset(tmp_path):
    frames = [gradient(i) for i in range(20)]
    with VideoEncoder(tmp_path / "fast.mp4", 30, (320, 240), preset="ultrafast") as enc:
        for f in frames:
            enc.write(f)
    _, got = read_all(tmp_path / "fast.mp4")
    assert len(got) == 20 and min(psnr(a, b) for a, b in zip(frames, got)) > 35
    with pytest.raises(ValueError, match="preset must be one of ultrafast"):
        VideoEncoder(tmp_path / "x.mp4", 30, (320, 240), preset="warp9")
    assert not (tmp_path / "x.mp4").exists()


def _x264_options(path) -> str:
    """The settings libx264 wrote into its stream (an SEI message)."""
    return Path(path).read_bytes()[:200000].split(b"options: ")[1].split(b"\x00")[0].decode()


def test_x264_params_reach_libx264_and_bad_ones_are_refused(tmp_path):
    frames = [gradient(i) for i in range(20)]
    out = tmp_path / "tuned.mp4"
    with VideoEncoder(out, 30, (320, 240), preset="superfast", crf=17,
                      x264_params="mbtree=1:rc-lookahead=10:deblock=2,2:partitions=i8x8") as enc:
        for f in frames:
            enc.write(f)
    opts = _x264_options(out)
    # superfast alone has no mbtree and no lookahead; the params are over it.
    assert "mbtree=1" in opts and "rc_lookahead=10" in opts and "deblock=1:2:2" in opts and "analyse=0x3:0x2" in opts  # P/B: 8x8 intra only
    assert "subme=1" in opts and "crf=17.0" in opts
    _, got = read_all(out)
    assert len(got) == 20 and min(psnr(a, b) for a, b in zip(frames, got)) > 35
    for bad in ("mbtree", "a=1;rm", "deblock=1:2", ""):
        with pytest.raises(ValueError, match="x264_params must be key=value"):
            VideoEncoder(tmp_path / "x.mp4", 30, (320, 240), x264_params=bad)
    # An option libx264 does not know (it would only warn and encode without it): libx264's own message.
    for bad in ("warp9=1", "deblock=2,2:me=warp"):
        with pytest.raises(ValueError, match="libx264 does not take .*Error parsing option"):
            VideoEncoder(tmp_path / "x.mp4", 30, (320, 240), x264_params=bad)
    assert not (tmp_path / "x.mp4").exists()


@pytest.mark.parametrize("suffix", [".mp4", ".mkv"])
def test_lossless_round_trip_bit_exact(tmp_path, suffix):
    out = tmp_path / f"exact{suffix}"
    frames = [noisy(i) for i in range(12)]
    with VideoEncoder(out, 25, (320, 240), lossless=True) as enc:
        for f in frames:
            enc.write(f)
    src, got = read_all(out)
    assert len(got) == 12 and src.fps == pytest.approx(25.0)
    assert all(np.array_equal(a, b) for a, b in zip(frames, got))
    assert "Video: h264" in _probe(out)


def test_png_sequence_round_trip(tmp_path):
    frames = [noisy(i, 64, 48) for i in range(5)]
    out = tmp_path / "seq"  # no suffix: a PNG sequence
    with VideoEncoder(out, 30, (64, 48)) as enc:
        for f in frames:
            enc.write(f)
    names = sorted(os.listdir(out))
    assert names == [f"frame_{i:06d}.png" for i in range(5)]
    assert all(np.array_equal(f, open_frames(out / n).read(0)) for f, n in zip(frames, names))
    # An existing directory (an earlier, longer sequence) is replaced as a whole: no stale frames.
    with VideoEncoder(out, 30, (64, 48)) as enc:
        for f in frames[:2]:
            enc.write(f[::-1].copy())
    assert sorted(os.listdir(out)) == names[:2]
    assert np.array_equal(open_frames(out / names[1]).read(0), frames[1][::-1])
    assert sorted(os.listdir(tmp_path)) == ["seq"]


def test_png_sequence_refuses_a_directory_with_other_files(tmp_path):
    (tmp_path / "notes.txt").write_text("keep me")
    with pytest.raises(InputFileError, match="other than a PNG sequence"):
        VideoEncoder(tmp_path, 30, (8, 8))
    assert (tmp_path / "notes.txt").read_text() == "keep me"


def test_odd_size(tmp_path):
    w, h = 321, 241
    frames = [gradient(i, w, h) for i in range(10)]
    with VideoEncoder(tmp_path / "odd.mp4", 30, (w, h)) as enc:
        for f in frames:
            enc.write(f)
    assert enc.output_size == (322, 242)
    src, got = read_all(tmp_path / "odd.mp4")
    assert (src.width, src.height, len(got)) == (322, 242, 10)
    assert min(psnr(a, b[:h, :w]) for a, b in zip(frames, got)) > 35
    # The padding replicates the last column / row.
    assert psnr(frames[0][:, -1], got[0][:h, -1]) > 30 and psnr(frames[0][-1], got[0][-1, :w]) > 30
    # Lossless (4:4:4) needs no padding.
    with VideoEncoder(tmp_path / "odd.mkv", 30, (w, h), lossless=True) as enc:
        for f in frames[:3]:
            enc.write(f)
    src, got = read_all(tmp_path / "odd.mkv")
    assert (src.width, src.height) == (w, h)
    assert all(np.array_equal(a, b) for a, b in zip(frames, got))


def test_fps_kept_exactly(tmp_path):
    assert fps_fraction(29.97) == Fraction(30000, 1001)
    assert fps_fraction(30000 / 1001) == Fraction(30000, 1001)
    assert fps_fraction(23.976) == Fraction(24000, 1001)
    assert fps_fraction(30) == 30 and fps_fraction(12.5) == Fraction(25, 2)
    assert fps_fraction(Fraction(2997, 100)) == Fraction(2997, 100)
    with pytest.raises(ValueError):
        fps_fraction(0)
    out = tmp_path / "ntsc.mp4"
    with VideoEncoder(out, 29.97, (64, 48)) as enc:
        for i in range(6):
            enc.write(gradient(i, 64, 48))
    assert open_frames(out).fps == pytest.approx(30000 / 1001, abs=1e-9)
    assert "29.97 fps" in _probe(out)


# ---------------------------------------------------------------- audio


@pytest.mark.parametrize("suffix", [".mp4", ".mkv"])
def test_audio_carried_over(tmp_path, suffix):
    src = tmp_path / "with_audio.mp4"
    make_input(src, audio=True, seconds=1)
    assert has_audio(src)
    # 45 frames (1.5 s) with 1 s of audio: every frame is kept (no -shortest cut of the video).
    out = tmp_path / f"long{suffix}"
    with VideoEncoder(out, 30, (160, 120), audio_from=src) as enc:
        for i in range(45):
            enc.write(gradient(i, 160, 120))
    assert has_audio(out)
    assert open_frames(out).frame_count == 45 and len(read_all(out)[1]) == 45
    # 15 frames (0.5 s): the audio is cut at the video's end.
    out = tmp_path / f"short{suffix}"
    with VideoEncoder(out, 30, (160, 120), audio_from=src) as enc:
        for i in range(15):
            enc.write(gradient(i, 160, 120))
    assert has_audio(out) and duration(out) < 0.7
    assert sorted(os.listdir(tmp_path)) == sorted([src.name, f"long{suffix}", f"short{suffix}"])


def test_no_audio_in_input_no_audio_out(tmp_path):
    src = tmp_path / "silent.mp4"
    make_input(src, audio=False)
    assert not has_audio(src)
    out = tmp_path / "out.mp4"
    with VideoEncoder(out, 30, (160, 120), audio_from=src) as enc:
        for i in range(5):
            enc.write(gradient(i, 160, 120))
    assert not has_audio(out) and open_frames(out).frame_count == 5


def test_has_audio_missing_file(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        has_audio(tmp_path / "nope.mp4")
    with pytest.raises(InputFileError, match="not found"):
        VideoEncoder(tmp_path / "out.mp4", 30, (8, 8), audio_from=tmp_path / "nope.mp4")
    assert os.listdir(tmp_path) == []


# ---------------------------------------------------------------- atomicity and errors


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
@pytest.mark.parametrize("name", ["out.mp4", "out.mkv", "frames"])
def test_interruption_leaves_nothing(tmp_path, error, name):
    out = tmp_path / name
    # Without an earlier file: nothing appears.
    with pytest.raises(error):
        with VideoEncoder(out, 30, (64, 48), lossless=name.endswith("mkv")) as enc:
            for i in range(5):
                enc.write(gradient(i, 64, 48))
            raise error("stop")
    assert os.listdir(tmp_path) == []
    # With an earlier file (or sequence): it keeps its bytes.
    if out.suffix:
        out.write_bytes(b"earlier output")
    else:
        out.mkdir()
        (out / "frame_000000.png").write_bytes(b"earlier frame")
    with pytest.raises(error):
        with VideoEncoder(out, 30, (64, 48)) as enc:
            for i in range(5):
                enc.write(gradient(i, 64, 48))
            raise error("stop")
    assert os.listdir(tmp_path) == [name]
    if out.suffix:
        assert out.read_bytes() == b"earlier output"
    else:
        assert os.listdir(out) == ["frame_000000.png"]
        assert (out / "frame_000000.png").read_bytes() == b"earlier frame"


def test_bad_output_location(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_bytes(b"x")
    for bad in (blocker / "out.mp4", blocker / "frames"):
        with pytest.raises(InputFileError) as err:
            VideoEncoder(bad, 30, (64, 48))
        assert err.value.path == str(bad) and str(bad) in str(err.value)
    with pytest.raises(InputFileError, match="unsupported output type"):
        VideoEncoder(tmp_path / "out.avi", 30, (64, 48))
    assert os.listdir(tmp_path) == ["a_file"]


def test_ffmpeg_dying_mid_stream(tmp_path):
    out = tmp_path / "out.mp4"
    out.write_bytes(b"earlier output")
    with pytest.raises(InputFileError, match="ffmpeg") as err:
        with VideoEncoder(out, 30, (320, 240)) as enc:
            enc.write(gradient(0))
            enc._proc.kill()  # as if ffmpeg crashed or the disk filled up
            enc._proc.wait()
            for i in range(1, 100):
                enc.write(gradient(i))
    assert err.value.path == str(out)
    assert os.listdir(tmp_path) == ["out.mp4"] and out.read_bytes() == b"earlier output"


def test_usage_errors(tmp_path):
    out = tmp_path / "out.mp4"
    with pytest.raises(ValueError, match="shape"):
        with VideoEncoder(out, 30, (64, 48)) as enc:
            enc.write(np.zeros((64, 48, 3), np.uint8))  # (w, h) swapped
    with pytest.raises(ValueError, match="no frames"):
        with VideoEncoder(out, 30, (64, 48)):
            pass
    assert os.listdir(tmp_path) == []


def test_memory_does_not_grow_with_frames(tmp_path):
    frame = gradient(0)
    with VideoEncoder(tmp_path / "long.mp4", 30, (320, 240)) as enc:
        for _ in range(5):
            enc.write(frame)
        tracemalloc.start()
        try:
            for _ in range(150):  # 150 x 230 KB = 35 MB if frames were kept
                enc.write(frame)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
    assert peak < 2_000_000
    assert open_frames(tmp_path / "long.mp4").frame_count == 155
