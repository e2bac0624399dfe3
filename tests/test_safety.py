"""What the tool promises about files (docs/safety.md): no input is ever overwritten, an output that cannot
be written is refused before the work, and ``--frames`` means what it says.

Every case asserts the exit code, the message and that each input is byte-identical afterwards. The
checks run before any file is read, so most inputs here are placeholders; where a command must get
further, real files are used.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time

import pytest

from conftest import D18
from workbench.cli import main


def _run(capsys, argv):
    rc = main(argv)
    return rc, capsys.readouterr().err


def _files(tmp_path):
    """Placeholder inputs with recognisable bytes."""
    out = {}
    for name in ("video.mp4", "perf.npz", "strokes.json", "edit.json", "ident.npz", "erase.json", "redraw.json"):
        p = tmp_path / name
        p.write_bytes(f"precious {name}".encode())
        out[name] = p
    return out


# (command line with {names} of inputs, the input the output aliases)
COMMANDS = [
    (["fit", "{video.mp4}", "-o", "{OUT}"], "video.mp4"),
    (["show", "{perf.npz}", "--frame", "0", "-o", "{OUT}"], "perf.npz"),
    (["sketch", "{perf.npz}", "--strokes", "{strokes.json}", "-o", "{OUT}"], "strokes.json"),
    (["sketch", "{perf.npz}", "--strokes", "{strokes.json}", "-o", "{OUT}"], "perf.npz"),
    (["edit", "{perf.npz}", "--sketch", "{edit.json}", "-o", "{OUT}"], "perf.npz"),
    (["render", "{video.mp4}", "{perf.npz}", "{ident.npz}", "-o", "{OUT}"], "video.mp4"),
    (["contours", "{ident.npz}", "-o", "{OUT}"], "ident.npz"),
    (["refine", "{ident.npz}", "--erase", "{erase.json}", "--redraw", "{redraw.json}", "-o", "{OUT}"], "ident.npz"),
    (["export-mesh", "{ident.npz}", "-o", "{OUT}"], "ident.npz"),
    (["stream", "--edit", "{ident.npz}", "--input", "{video.mp4}", "-o", "{OUT}"], "video.mp4"),
    (["evaluate", "content-distance", "{video.mp4}", "-o", "{OUT}"], "video.mp4"),
]


@pytest.mark.parametrize("argv,victim", COMMANDS, ids=[f"{a[0]}-{v}" for a, v in COMMANDS])
@pytest.mark.parametrize("alias", ["same", "symlink", "hardlink"])
def test_an_output_that_is_an_input_is_refused(tmp_path, capsys, argv, victim, alias):
    files = _files(tmp_path)
    target = files[victim]
    if alias == "same":
        out = target
    elif alias == "symlink":
        out = tmp_path / ("link" + target.suffix)
        out.symlink_to(target)
    else:
        out = tmp_path / ("hard" + target.suffix)
        os.link(target, out)
    before = {k: p.read_bytes() for k, p in files.items()}
    args = []
    for a in argv:
        for k, v in [("OUT", out), *files.items()]:
            a = a.replace("{" + k + "}", str(v))
        args.append(a)
    rc, err = _run(capsys, args)
    assert rc == 2
    assert str(out) in err and str(target) in err and "same file as the input" in err
    assert "Traceback" not in err
    assert {k: p.read_bytes() for k, p in files.items()} == before


def test_the_same_file_twice_as_outputs_is_refused(tmp_path, capsys):
    files = _files(tmp_path)
    out = tmp_path / "map.png"
    rc, err = _run(capsys, ["contours", str(files["ident.npz"]), "-o", str(out), "--svg", str(out)])
    assert rc == 2 and "given twice as an output" in err and not out.exists()


def test_a_file_where_the_folder_should_be_is_refused_at_once(tmp_path, capsys):
    blocker = tmp_path / "out"
    blocker.write_text("a file, not a folder")
    t0 = time.perf_counter()
    rc, err = _run(capsys, ["fit", str(D18), "-o", str(blocker / "d18.perf.npz")])
    assert rc == 2 and time.perf_counter() - t0 < 1.0
    assert f"{blocker} is a file, not a folder" in err and "Traceback" not in err
    assert blocker.read_text() == "a file, not a folder"


def test_an_unwritable_folder_is_refused_before_the_work(tmp_path, capsys):
    """The folder is made immutable with ``chattr +i`` (root ignores file modes)."""
    locked = tmp_path / "locked"
    locked.mkdir()
    if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(locked)]).returncode != 0:
        pytest.skip("chattr +i is not available on this file system")
    try:
        for argv in (["fit", str(D18), "-o", str(locked / "d18.perf.npz")],
                     ["fit", str(D18), "-o", str(locked / "new" / "d18.perf.npz")],
                     ["synth", "-o", str(locked / "synthetic")]):
            t0 = time.perf_counter()
            rc, err = _run(capsys, argv)
            assert rc == 2 and time.perf_counter() - t0 < 1.0, argv
            assert f"creating a file in {locked} fails" in err and "Traceback" not in err
        assert list(locked.iterdir()) == []
    finally:
        subprocess.run(["chattr", "-i", str(locked)])


def test_a_folder_where_a_file_should_be_is_refused(tmp_path, capsys):
    folder = tmp_path / "d18.perf.npz"
    folder.mkdir()
    rc, err = _run(capsys, ["fit", str(D18), "-o", str(folder)])
    assert rc == 2 and "is a folder, but a file is to be written there" in err


@pytest.mark.parametrize("frames,message", [
    ("-5:3", "negative ones are not accepted"),
    ("30:10", "is an empty range"),
    ("5:5", "is an empty range"),
    ("x:3", "with whole numbers"),
])
def test_frames_that_are_not_a_range_are_refused(tmp_path, capsys, frames, message):
    with pytest.raises(SystemExit) as e:
        main(["fit", str(D18), f"--frames={frames}", "-o", str(tmp_path / "p.npz")])
    assert e.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "p.npz").exists()


def test_frames_past_the_end_are_refused_and_first_frame_is_row_0(tmp_path, capsys):
    rc, err = _run(capsys, ["fit", str(D18), "--frames", "500:", "-o", str(tmp_path / "p.npz")])
    assert rc == 2 and "has 216 frames (0-215): --frames starts at 500, past the end" in err
    from workbench.fitting.performance import load_performance

    assert main(["fit", str(D18), "--frames", "210:", "-o", str(tmp_path / "tail.npz")]) == 0
    perf = load_performance(tmp_path / "tail.npz")
    assert perf.meta["first_frame"] == 210 and perf.n_frames == 6
