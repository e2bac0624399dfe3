"""Bad input: each case gets a clear message naming the file, a non-zero exit, and no partial output."""

from __future__ import annotations

import json
import shutil
import struct
import zlib

import cv2
import numpy as np
import pytest

from conftest import D18, DATA
from workbench.cli import main
from workbench.fitting.performance import load_performance


def _run(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err
    return rc, err


def _png_with_size(path, w, h):
    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                     + chunk(b"IEND", b""))


def _bad_inputs(tmp_path):
    text = tmp_path / "notes.mp4"
    text.write_text("this is not a video\n" * 50)
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    truncated = tmp_path / "truncated.mp4"
    truncated.write_bytes(D18.read_bytes()[:100_000])
    zero = tmp_path / "zero.png"
    _png_with_size(zero, 0, 10)
    wall = tmp_path / "wall.avi"  # a video without any face: smooth noise
    rng = np.random.default_rng(1)
    w = cv2.VideoWriter(str(wall), cv2.VideoWriter_fourcc(*"MJPG"), 10, (160, 120))
    for _ in range(5):
        w.write(cv2.GaussianBlur(rng.integers(0, 255, (120, 160, 3), dtype=np.uint8), (9, 9), 3))
    w.release()
    return {
        "not a video": (text, "not a video or image"),
        "empty": (empty, "empty"),
        "truncated": (truncated, "not a video or image"),
        "zero size": (zero, "frame size of zero"),
        "no face": (wall, "no face found in any of its 5 frames"),
        "dog": (DATA / "faces" / "dlib_examples" / "dogs.jpg", "no face found"),
    }


@pytest.mark.parametrize("case", ["not a video", "empty", "truncated", "zero size", "no face", "dog"])
def test_fit_rejects_bad_input(tmp_path, capsys, case):
    path, message = _bad_inputs(tmp_path)[case]
    out = tmp_path / "out.perf.npz"
    rc, err = _run(capsys, ["fit", str(path), "-o", str(out)])
    assert rc != 0
    assert str(path) in err and message in err
    assert not out.exists()
    assert not list(tmp_path.glob(".out*"))  # no temporary file left behind


def test_failed_fit_keeps_an_existing_output(tmp_path, capsys):
    out = tmp_path / "keep.perf.npz"
    out.write_bytes(b"precious")
    bad = tmp_path / "bad.mp4"
    bad.write_text("garbage")
    rc, _ = _run(capsys, ["fit", str(bad), "-o", str(out)])
    assert rc != 0 and out.read_bytes() == b"precious"


def test_corrupt_model_file(tmp_path, capsys, monkeypatch, model):
    d = tmp_path / "model"
    shutil.copytree(model.directory, d)
    data = (d / "sfm_shape_3448.bin").read_bytes()
    (d / "sfm_shape_3448.bin").write_bytes(data[:-5000])
    monkeypatch.setenv("WORKBENCH_MODEL_DIR", str(d))
    rc, err = _run(capsys, ["models", "info"])
    assert rc != 0 and "sfm_shape_3448.bin" in err and "truncated" in err
    out = tmp_path / "x.perf.npz"
    rc, err = _run(capsys, ["fit", str(DATA / "faces" / "eos_300w" / "image_0010.png"), "-o", str(out)])
    assert rc != 0 and "sfm_shape_3448.bin" in err and not out.exists()


def _small_perf(tmp_path, model):
    from workbench.fitting.fit_video import fit_file

    result, _ = fit_file(DATA / "faces" / "eos_300w" / "image_0010.png", model=model)
    path = tmp_path / "photo.perf.npz"
    result.performance.save(path)
    return path


def test_performance_of_another_version(tmp_path, capsys, model):
    path = _small_perf(tmp_path, model)
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data["meta"]))
    meta["version"] = 99
    data["meta"] = np.array(json.dumps(meta))
    old = tmp_path / "future.perf.npz"
    np.savez(old, **data)
    out = tmp_path / "o.png"
    rc, err = _run(capsys, ["show", str(old), "-o", str(out)])
    assert rc != 0 and str(old) in err and "version 99" in err and not out.exists()


def test_performance_file_that_is_not_one(tmp_path, capsys):
    bad = tmp_path / "bad.perf.npz"
    bad.write_text("nope")
    rc, err = _run(capsys, ["show", str(bad), "-o", str(tmp_path / "o.png")])
    assert rc != 0 and str(bad) in err and "not a workbench Performance file" in err


def test_performance_round_trip_and_model_check(tmp_path, model):
    from workbench.core.errors import FormatVersionError
    from workbench.fitting.performance import ARRAYS, OPTIONAL, load_performance

    path = _small_perf(tmp_path, model)
    perf = load_performance(path, model_checksum=model.checksum)
    with np.load(path) as z:
        assert set(ARRAYS) | set(OPTIONAL) | {"meta"} == set(z.files)
        assert z["landmarks"].shape == (1, 68, 2) and z["expression_basis"].shape == (18, 3448, 3)
    assert perf.meta["model_checksum"] == model.checksum and perf.meta["version"] == 2
    with pytest.raises(FormatVersionError, match="checksum"):
        load_performance(path, model_checksum="0" * 16)


def test_outputs_get_ordinary_permissions(tmp_path):
    import os
    import stat

    from workbench.core.io import atomic_path

    out = tmp_path / "x.txt"
    with atomic_path(out) as tmp:
        tmp.write_text("ok")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask


def _corrupt_mjpeg(path, n=20, bad=(10,)):
    """An MJPG AVI of d18's first ``n`` frames whose frames ``bad`` have their JPEG data zeroed."""
    src = cv2.VideoCapture(str(D18))
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (480, 480))
    for _ in range(n):
        w.write(src.read()[1])
    w.release()
    data = bytearray(path.read_bytes())
    soi = [i for i in range(len(data) - 1) if data[i] == 0xFF and data[i + 1] == 0xD8]
    for k in bad:
        data[soi[k]:soi[k] + 2000] = bytes(2000)
    path.write_bytes(bytes(data))


def test_corrupt_frame_in_the_middle_is_reported_and_passed_through(tmp_path, model, capsys):
    from workbench.fitting.fit_video import fit_file
    from workbench.video.io import open_frames

    video = tmp_path / "damaged.avi"
    _corrupt_mjpeg(video)
    result, track = fit_file(video, model=model)
    perf = result.performance
    assert track.reasons == {10: "frame could not be decoded"}
    assert perf.valid.sum() == 19 and not perf.valid[10]
    perf_path = tmp_path / "damaged.perf.npz"
    perf.save(perf_path)
    out = tmp_path / "out.mp4"
    assert main(["render", str(video), str(perf_path), "-o", str(out), "--background", "none"]) == 0
    text = capsys.readouterr().out
    assert "20 frames, 19 re-rendered, 1 passed through" in text and "frame 10" in text
    assert open_frames(out).frame_count == 20


def test_video_cut_short_is_fitted_up_to_the_cut(tmp_path, model, capsys):
    video = tmp_path / "cut.avi"
    _corrupt_mjpeg(video, n=12, bad=(8, 9, 10, 11))
    out = tmp_path / "cut.perf.npz"
    assert main(["fit", str(video), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "cut short: frames 8-11 cannot be decoded (it declares 12); fitted frames 0-7" in text
    perf = load_performance(out)
    assert perf.n_frames == 8 and perf.valid.all() and perf.meta["cut_short"]["undecodable_from"] == 8
    # A range with no decodable frame at all is refused.
    rc, err = _run(capsys, ["fit", str(video), "--frames", "8:12", "-o", str(tmp_path / "none.npz")])
    assert rc == 2 and str(video) in err and "truncated or corrupt video: frames 8-11" in err
    assert not (tmp_path / "none.npz").exists()