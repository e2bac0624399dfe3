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
    (["export", "{perf.npz}", "-o", "{OUT}"], "perf.npz"),
    (["export", "{perf.npz}", "--edit", "{ident.npz}", "-o", "{OUT}"], "ident.npz"),
    (["fit", "{video.mp4}", "--landmarks", "{strokes.json}", "-o", "{OUT}"], "strokes.json"),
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
                     ["synth", "-o", str(locked / "synthetic")],
                     ["bench", "fit", "--learn-offsets", str(locked / "landmark_offsets_dlib.json")],
                     ["export", str(tmp_path / "any.perf.npz"), "-o", str(locked / "d18.glb")],
                     ["export", str(tmp_path / "any.perf.npz"), "-o", str(locked / "d18.usda")]):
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
    assert perf.first_frame == 210 and perf.n_frames == 6


def _bad_edit(path, edit, n, perf_checksum):
    """``edit`` saved with ``n`` vertices: 3000 cuts the mesh (its triangles then point past the end);
    3548 adds 100 unused vertices (consistent on its own, but not the face model's)."""
    import json

    import numpy as np

    from workbench.transfer.identity_edit import ARRAYS

    arrays = {k: np.asarray(getattr(edit, k)) for k in ARRAYS}
    for k in ("identity_vertices", "edited_identity_vertices"):
        V = arrays[k]
        arrays[k] = V[:n] if n < len(V) else np.vstack([V, V[: n - len(V)] + 1.0])
    meta = dict(edit.meta, format="workbench.identity_edit", version=1, performance_checksum=perf_checksum)
    np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)


@pytest.mark.parametrize("n", [3000, 3548])
def test_identity_edits_of_the_wrong_size_are_refused_by_every_command(tmp_path, capsys, d18_fit, d18_bench_edit, n):
    from workbench.core.io import file_checksum

    perf = tmp_path / "d18.perf.npz"
    d18_fit[0].performance.save(perf)
    bad = tmp_path / f"edit_{n}.npz"
    _bad_edit(bad, d18_bench_edit[1], n, file_checksum(perf))
    erase, redraw = tmp_path / "erase.json", tmp_path / "redraw.json"
    erase.write_text('{"polygon": [[0, 0], [10, 0], [10, 10]]}')
    redraw.write_text('{"points": [[0, 0], [5, 5]]}')
    before = bad.read_bytes()
    for argv in (["contours", str(bad), "-o", str(tmp_path / "c.png")],
                 ["export-mesh", str(bad), "-o", str(tmp_path / "m.obj")],
                 ["render", str(D18), str(perf), str(bad), "-o", str(tmp_path / "r.mp4")],
                 ["show", str(perf), "--edit", str(bad), "--frame", "3", "-o", str(tmp_path / "s.png")],
                 ["refine", str(bad), "--erase", str(erase), "--redraw", str(redraw), "-o", str(tmp_path / "f.npz")],
                 ["stream", "--edit", str(bad), "--input", str(D18), "--max-frames", "2", "-o", str(tmp_path / "x.mp4")]):
        rc, err = _run(capsys, argv)
        assert rc == 2, (argv[0], err)
        assert str(bad) in err and ("vertices" in err or "indices outside" in err), (argv[0], err)
        assert "Traceback" not in err
    assert bad.read_bytes() == before
    assert not any((tmp_path / f).exists() for f in ("c.png", "m.obj", "r.mp4", "s.png", "f.npz", "x.mp4"))


def test_a_performance_of_other_footage_is_refused_unless_forced(tmp_path, capsys, d18_fit, other_footage):
    perf = tmp_path / "d18.perf.npz"
    d18_fit[0].performance.save(perf)
    out = tmp_path / "r.mp4"
    rc, err = _run(capsys, ["render", str(other_footage), str(perf), "-o", str(out), "--background", "none"])
    assert rc == 2 and "is not the footage the Performance was fitted on" in err and "--force" in err
    assert not out.exists()
    rc, err = _run(capsys, ["show", str(perf), "--video", str(other_footage), "--frame", "3", "-o", str(tmp_path / "s.png")])
    assert rc == 2 and "is not the footage" in err
    rc, err = _run(capsys, ["show", str(perf), "--video", str(other_footage), "--frame", "3", "-o",
                            str(tmp_path / "s.png"), "--force"])
    assert rc == 0 and "warning:" in err and (tmp_path / "s.png").exists()
    # The footage it was fitted on, re-encoded (MJPG), is the same footage.
    import cv2

    from workbench.video.io import open_frames

    copy = tmp_path / "copy.avi"
    w = cv2.VideoWriter(str(copy), cv2.VideoWriter_fourcc(*"MJPG"), 30, (480, 480))
    for _, f in open_frames(D18).frames(0, 216):
        w.write(f)
    w.release()
    assert _run(capsys, ["show", str(perf), "--video", str(copy), "--frame", "3", "-o", str(tmp_path / "c.png")])[0] == 0


def test_a_performance_shorter_than_the_video_says_so(tmp_path, capsys):
    perf = tmp_path / "head.perf.npz"
    assert main(["fit", str(D18), "--frames", "0:8", "-o", str(perf)]) == 0
    capsys.readouterr()
    assert main(["render", str(D18), str(perf), "-o", str(tmp_path / "r.mp4"), "--background", "none"]) == 0
    assert "the Performance covers frames 0-7 of the video's 216: only those were written" in capsys.readouterr().out


def _two_performances(tmp_path, d18_fit):
    """d18's Performance saved, and another file of it with a different checksum (another fit)."""
    import copy

    perf = tmp_path / "d18.perf.npz"
    d18_fit[0].performance.save(perf)
    other = copy.copy(d18_fit[0].performance)
    other.meta = dict(other.meta, note="another fit")
    other.save(tmp_path / "other.perf.npz")
    return perf, tmp_path / "other.perf.npz"


def test_a_sketch_edit_of_another_performance_is_refused_by_show(tmp_path, capsys, d18_fit):
    from workbench.core.paths import demo_strokes

    perf, other_path = _two_performances(tmp_path, d18_fit)
    sk = tmp_path / "sketch.json"
    assert main(["sketch", str(perf), "--strokes", str(demo_strokes()), "-o", str(sk)]) == 0
    capsys.readouterr()
    rc, err = _run(capsys, ["show", str(other_path), "--edit", str(sk), "-o", str(tmp_path / "m.png")])
    assert rc == 2 and "was made for another Performance file" in err and str(sk) in err
    assert main(["show", str(perf), "--edit", str(sk), "-o", str(tmp_path / "m.png")]) == 0


@pytest.mark.parametrize("damage", ["vertices", "triangles", "frames", "nan"])
def test_a_performance_whose_arrays_do_not_fit_is_refused(tmp_path, capsys, d18_fit, damage):
    import json

    import numpy as np

    from workbench.fitting.performance import ARRAYS, OPTIONAL

    perf = d18_fit[0].performance
    arrays = {k: np.asarray(getattr(perf, k)) for k in ARRAYS + OPTIONAL}
    if damage == "vertices":
        arrays["identity_vertices"] = arrays["identity_vertices"][:3000]
    elif damage == "triangles":
        arrays["triangles"] = arrays["triangles"] + 5000
    elif damage == "frames":
        arrays["rotation"] = arrays["rotation"][:10]
    else:
        arrays["identity_vertices"] = arrays["identity_vertices"].copy()
        arrays["identity_vertices"][7] = np.nan
    bad = tmp_path / "bad.perf.npz"
    meta = dict(perf.meta, format="workbench.performance", version=2)
    np.savez_compressed(bad, meta=np.array(json.dumps(meta)), **arrays)
    for argv in (["show", str(bad), "--frame", "3", "-o", str(tmp_path / "s.png")],
                 ["render", str(D18), str(bad), "-o", str(tmp_path / "r.mp4")],
                 ["sketch", str(bad), "--strokes", str(tmp_path / "none.json"), "-o", str(tmp_path / "k.json")]):
        rc, err = _run(capsys, argv)
        assert rc == 2 and str(bad) in err and "Traceback" not in err, (argv[0], err)


def test_several_faces_the_choice_is_said_and_can_be_made(tmp_path, capsys):
    """dlib_examples/bald_guys.jpg: a group photo."""
    import numpy as np

    from workbench.fitting.performance import load_performance

    photo = D18.parents[1] / "faces" / "dlib_examples" / "bald_guys.jpg"
    xs = {}
    for face in ("largest", "1", "2"):
        out = tmp_path / f"{face}.perf.npz"
        assert main(["fit", str(photo), "--face", face, "-o", str(out)]) == 0
        text = capsys.readouterr().out
        assert "faces found, fitted" in text and "from the left" in text
        perf = load_performance(out)
        assert perf.meta["faces_found"] > 1 and perf.meta["face"] >= 1
        xs[face] = float(np.nanmean(perf.landmarks[0, :, 0]))
    assert xs["1"] < xs["2"]  # counted from the left
    n = load_performance(tmp_path / "largest.perf.npz").meta["faces_found"]
    rc, err = _run(capsys, ["fit", str(photo), "--face", str(n + 1), "-o", str(tmp_path / "x.npz")])
    assert rc == 2 and f"{n} faces were found" in err and not (tmp_path / "x.npz").exists()


def test_export_mesh_refuses_another_videos_performance(tmp_path, capsys, d18_fit, d18_bench_edit):
    import copy

    from workbench.core.io import file_checksum

    perf, other_path = _two_performances(tmp_path, d18_fit)
    edit = copy.copy(d18_bench_edit[1])
    edit.meta = dict(edit.meta, performance_checksum=file_checksum(perf))
    edit_path = tmp_path / "edit.npz"
    edit.save(edit_path)
    rc, err = _run(capsys, ["export-mesh", str(edit_path), "--frame", "3", "--performance", str(other_path),
                            "-o", str(tmp_path / "m.obj")])
    assert rc == 2 and "was made for another Performance file" in err and not (tmp_path / "m.obj").exists()
    rc, err = _run(capsys, ["export-mesh", str(edit_path), "--frame", "999", "--performance", str(perf),
                            "-o", str(tmp_path / "m.obj")])
    assert rc == 2 and "has no frame 999" in err
    assert main(["export-mesh", str(edit_path), "--frame", "3", "--performance", str(perf),
                 "-o", str(tmp_path / "m.obj")]) == 0


def test_a_truncated_faststart_mp4_fits_every_decodable_frame_at_its_true_index(tmp_path, capsys, d18_fit):
    """The index (moov) precedes the data, so a cut file still opens and declares 216 frames. Before, a
    seek past the first undecodable frame landed on an earlier one, and later frames were fitted to
    the wrong pictures (1.8-9.8 px off); now each index comes from the frame's timestamp."""
    import imageio_ffmpeg
    import numpy as np

    from workbench.fitting.performance import load_performance

    whole = tmp_path / "faststart.mp4"
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(D18), "-c", "copy",
                    "-movflags", "+faststart", str(whole)], check=True)
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(whole.read_bytes()[:int(whole.stat().st_size * 0.75)])
    before = cut.read_bytes()
    out = tmp_path / "cut.perf.npz"
    assert main(["fit", str(cut), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "cut short: frames 150-215 cannot be decoded (it declares 216); fitted frames 0-149" in text
    perf, full = load_performance(out), d18_fit[0].performance
    assert perf.n_frames == 150 and perf.valid.all() and cut.read_bytes() == before
    # The tracked landmarks of every fitted frame are those of the whole video's fit of that frame.
    px = np.linalg.norm(perf.landmarks - full.landmarks[:150], axis=-1)
    assert np.nanmax(px) < 0.5


@pytest.fixture
def small_disk(tmp_path):
    """A 512 KB tmpfs (a real file system that is nearly full for a video); skipped where mounting is not allowed."""
    where = tmp_path / "small"
    where.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(where)], capture_output=True).returncode:
        pytest.skip("mounting a tmpfs is not allowed here")
    yield where
    subprocess.run(["umount", str(where)], check=True)


def test_a_render_too_big_for_the_disk_is_refused_before_the_work(tmp_path, capsys, d18_fit, d18_bench_edit, small_disk):
    perf = tmp_path / "d18.perf.npz"
    d18_fit[0].performance.save(perf)
    import copy

    from workbench.core.io import file_checksum

    ident = tmp_path / "ident.npz"
    edit = copy.copy(d18_bench_edit[1])
    edit.meta = dict(edit.meta, performance_checksum=file_checksum(perf))
    edit.save(ident)
    out = small_disk / "edited.mp4"
    t0 = time.perf_counter()
    rc, err = _run(capsys, ["render", str(D18), str(perf), str(ident), "-o", str(out)])
    assert rc == 2 and time.perf_counter() - t0 < 1.0
    assert str(out) in err and "216 frames of 480x480 need about 1.0 MB" in err and "MB free" in err
    assert not any(small_disk.iterdir())
    rc, err = _run(capsys, ["stream", "--edit", str(ident), "--input", str(D18), "-o", str(out)])
    assert rc == 2 and "216 frames of 480x480 need about" in err and not any(small_disk.iterdir())
    # Fewer frames fit.
    assert main(["stream", "--edit", str(ident), "--input", str(D18), "-o", str(out), "--max-frames", "20"]) == 0
    assert out.is_file()


def test_free_space_is_asked_of_the_real_file_system(tmp_path):
    from workbench.core.errors import InputFileError
    from workbench.core.io import check_free_space

    check_free_space(tmp_path / "new" / "out.mp4", 1000, "a test")
    with pytest.raises(InputFileError, match="need about 1000000000000.0 MB"):
        check_free_space(tmp_path / "new" / "out.mp4", 10 ** 18, "a test")


def test_strokes_of_another_video_are_refused(tmp_path, capsys, d18_fit):
    import json

    from workbench.core.paths import demo_strokes
    from workbench.gui.project import open_project

    perf = tmp_path / "d18.perf.npz"
    d18_fit[0].performance.save(perf)
    doc = json.loads(demo_strokes().read_text())
    for change, message in [({"image_size": [640, 480]}, "drawn on [640, 480] frames; the video's are [480, 480]"),
                            ({"frame": 400}, "drawn on frame 400; the Performance has frames 0-215")]:
        strokes = tmp_path / "strokes.json"
        strokes.write_text(json.dumps(dict(doc, **change)))
        before = strokes.read_bytes()
        rc, err = _run(capsys, ["sketch", str(perf), "--strokes", str(strokes), "-o", str(tmp_path / "e.json")])
        assert rc == 2 and str(strokes) in err and message in err
        assert strokes.read_bytes() == before and not (tmp_path / "e.json").exists()
    # A project file whose strokes do not fit its Performance.
    project = tmp_path / "p.wbproj"
    project.write_text(json.dumps({"format": "workbench.gui_project", "version": 1, "video": str(D18),
                                   "performance": str(perf), "strokes": dict(doc, image_size=[640, 480])}))
    from workbench.core.errors import InputFileError

    with pytest.raises(InputFileError, match="p.wbproj.*drawn on \\[640, 480\\] frames"):
        open_project(project)
