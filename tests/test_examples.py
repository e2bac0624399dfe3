"""Every script in examples/ runs (``--out DIR --small``) and writes the pictures and videos it announces.

An example is any ``examples/*.py`` whose name does not start with ``_`` (``_common.py`` is
their shared command line), so a new example is tested as soon as it is added. Each runs in
its own interpreter from the repository root, as a reader would run it. Examples whose usage
line (in the module docstring) offers ``[--performance FILE]`` get one shared fit of d18
frames 0-59 instead of each fitting d18 again.

An example announces each file it writes with a line ``wrote PATH`` on stdout.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import D18

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("*.py") if not p.name.startswith("_"))
IMAGES = (".png", ".jpg", ".jpeg")
VIDEOS = (".mp4", ".avi", ".mkv")
#: Below this pixel standard deviation a picture counts as blank (the examples' are 35-80).
MIN_STD = 10.0
#: Seconds one example may take with --small before the test gives up on it.
TIMEOUT_S = 120


@pytest.fixture(scope="session")
def small_fit(tmp_path_factory) -> Path:
    """A Performance file of d18 frames 0-59, what ``--small`` examples fit themselves."""
    from workbench.cli import main

    path = tmp_path_factory.mktemp("examples") / "d18_0_60.perf.npz"
    assert main(["fit", str(D18), "--frames", "0:60", "-o", str(path)]) == 0
    return path


def announced(stdout: str) -> list[Path]:
    """The files an example says it wrote (``wrote PATH`` lines), relative paths from the repository root."""
    return [(ROOT / m).resolve() for m in re.findall(r"^wrote (.+?)\s*$", stdout, flags=re.M)]


def video_frames(path: Path) -> tuple[int, np.ndarray | None]:
    """Number of decodable frames of a video and its middle frame."""
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return len(frames), frames[len(frames) // 2] if frames else None


def test_examples_are_found():
    names = {p.name for p in EXAMPLES}
    assert {"fit_and_overlay.py", "sketch_edit.py", "refine_side_view.py", "render_compare_2d.py"} <= names


@pytest.mark.slow
@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs_and_writes_what_it_announces(script, tmp_path, small_fit):
    cmd = [sys.executable, str(script), "--out", str(tmp_path), "--small"]
    if "[--performance" in (ast.get_docstring(ast.parse(script.read_text())) or ""):
        cmd += ["--performance", str(small_fit)]
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT_S)
    assert run.returncode == 0, f"{script.name} failed:\n{run.stdout[-2000:]}\n{run.stderr[-4000:]}"
    files = announced(run.stdout)
    media = [f for f in files if f.suffix.lower() in IMAGES + VIDEOS]
    assert media, f"{script.name} announced no picture or video ('wrote PATH' lines):\n{run.stdout}"
    for f in files:
        assert f.is_relative_to(tmp_path.resolve()), f"{script.name} wrote {f} outside --out {tmp_path}"
        assert f.is_file() and f.stat().st_size > 0, f"{script.name} announced {f} but it is missing or empty"
        if f.suffix.lower() in IMAGES:
            img = cv2.imread(str(f))
            assert img is not None, f"{f} is not a readable picture"
            assert img.std() > MIN_STD, f"{f} looks blank (pixel std {img.std():.1f})"
        elif f.suffix.lower() in VIDEOS:
            n, middle = video_frames(f)
            assert n > 0, f"{f} has no decodable frame"
            assert middle.std() > MIN_STD, f"{f} looks blank (middle frame's pixel std {middle.std():.1f})"
