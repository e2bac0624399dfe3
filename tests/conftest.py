"""Shared fixtures: the face model and fits of the real data in ../shared/data (computed once)."""

from __future__ import annotations

import pytest

from workbench.core.paths import shared_dir
from workbench.model.landmarks import read_pts  # noqa: F401 (tests import it from here)

DATA = shared_dir() / "data"
D18 = DATA / "videos" / "liveportrait_d18.mp4"
IMAGE_0010 = DATA / "faces" / "eos_300w" / "image_0010.png"


@pytest.fixture(scope="session")
def model():
    from workbench.model.sfm import load_model

    return load_model()


@pytest.fixture(scope="session")
def d18_fit(model):
    """(FitResult, LandmarkTrack) of all 216 frames of d18 with the extended basis."""
    from workbench.fitting.fit_video import fit_file

    return fit_file(D18, model=model, basis="extended")


@pytest.fixture(scope="session")
def d18_fit_sfm(model, d18_fit):
    """Same landmarks, fitted with the SFM's 6 blendshapes only."""
    from workbench.fitting.fit import fit_landmarks
    from workbench.model.expressions import expression_basis

    track = d18_fit[1]
    return fit_landmarks(model, expression_basis(model, "sfm"), track.landmarks, track.valid, (480, 480))


@pytest.fixture(scope="session")
def d18_bench_edit(model, d18_fit):
    """(SketchEdit, IdentityEdit) of the bench's sketch (bigger mouth, raised brow, wider jaw) on d18 frame 40."""
    from workbench.evaluate.bench_transfer import bench_edit

    return bench_edit(d18_fit[0].performance, 40, model)


@pytest.fixture(scope="session")
def other_footage(tmp_path_factory):
    """Another clip with d18's frame size and frame count: d13's first 216 frames, squeezed to 480x480."""
    import cv2

    from workbench.video.io import open_frames

    path = tmp_path_factory.mktemp("footage") / "other.avi"
    src = open_frames(D18.parent / "liveportrait_d13.mp4")
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (480, 480))
    for _, f in src.frames(0, 216):
        w.write(cv2.resize(f, (480, 480), interpolation=cv2.INTER_AREA))
    w.release()
    return path


# -- the third-party plugin package of docs/plugins.md, pip-installed into a folder -------------------------

def _doc_files() -> dict:
    """The files of docs/plugins.md's third-party package: fenced blocks that start with '# file: NAME'."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "plugins.md").read_text()
    return {m.group(1): m.group(2) for m in re.finditer(r"```\w*\n# file: (\S+)\n(.*?)```", text, re.S)}


@pytest.fixture(scope="session")
def third_party(tmp_path_factory):
    """A folder on which the docs' ``nearest-matcher`` package is pip-installed (``--target``)."""
    import subprocess
    import sys

    src, target = tmp_path_factory.mktemp("nearest-src"), tmp_path_factory.mktemp("site")
    files = _doc_files()
    assert set(files) == {"pyproject.toml", "nearest_matcher.py"}
    for name, text in files.items():
        (src / name).write_text(text)
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(src)], check=True, capture_output=True)
    return target
