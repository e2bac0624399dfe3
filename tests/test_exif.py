"""A photo's focal length from its EXIF (workbench.video.exif), on the real photos and on a render whose
camera is known."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from conftest import DATA, IMAGE_0010
from workbench.video.exif import exif_focal

SIZE = (640, 480)


def test_the_shared_photos_stale_exif_focal_lengths_are_refused_with_the_reason():
    """The three photos in ../shared/data with an EXIF focal length were all cropped or scaled after the
    camera wrote it, and each is refused for what was done to it; a PNG without EXIF has none."""
    said = {name: exif_focal(DATA / "portraits" / name, Image.open(DATA / "portraits" / name).size)
            for name in ("face_recognition_biden.jpg", "face_recognition_obama.jpg", "3ddfa_v2_JianzhuGuo.jpg")}
    assert all(s is not None and s.pixels is None for s in said.values())
    assert "970x2204 is not the shape of a camera's frame" in said["face_recognition_biden.jpg"].note
    assert "910x1137" in said["face_recognition_obama.jpg"].note
    assert "413x551 but its EXIF describes a 2336x4160 frame" in said["3ddfa_v2_JianzhuGuo.jpg"].note
    assert exif_focal(IMAGE_0010, (1280, 1024)) is None


@pytest.fixture(scope="module")
def portrait(model, tmp_path_factory):
    """A rendered photo taken with a portrait lens (focal 2.5x the longer side, 1600 px at 640x480), saved
    as a JPEG with the EXIF a camera writes: its 35 mm equivalent (87 mm) and its frame size."""
    from workbench.evaluate.synth import make_synthetic
    from workbench.model.expressions import expression_basis

    syn = make_synthetic(model, expression_basis(model), n_frames=1, still_frames=1, size=SIZE, seed=3,
                         focal_factor=2.5)
    exif = Image.Exif()
    tags = exif.get_ifd(0x8769)
    tags[0xA405] = round(syn.focal * math.hypot(36, 24) / math.hypot(*SIZE))  # FocalLengthIn35mmFilm
    tags[0xA002], tags[0xA003] = SIZE  # ExifImageWidth, ExifImageHeight
    frame = np.ascontiguousarray(next(iter(syn.frames))[..., ::-1])
    path = tmp_path_factory.mktemp("exif") / "portrait.jpg"
    Image.fromarray(frame).save(path, exif=exif, quality=95)
    return syn, path, exif


def test_a_photo_is_fitted_at_its_exif_focal_length(model, portrait):
    """Measured: with its EXIF the focal length is 1609 px (+0.5 %, the 35 mm equivalent is a whole
    number of mm) and the head 1441 mm away (+0.9 %); estimated from the face alone, 1178 px (-26 %) and
    1049 mm (-27 %). The identity error moves little either way (4.14 against 4.33 mm): the focal length
    was never the identity's problem (docs/fitting.md)."""
    from workbench.evaluate.fit3d import identity_error
    from workbench.fitting.fit_video import fit_file

    syn, path, _ = portrait
    truth = model.identity_mesh(syn.identity)
    used, fitted = (fit_file(path, model=model, exif=e)[0].performance for e in (True, False))
    assert used.meta["focal_from"] == "exif" and used.meta["exif_focal"]["note"] == "35 mm equivalent 87 mm"
    assert fitted.meta["focal_from"] == "fitted"
    assert abs(used.focal / syn.focal - 1) < 0.01 and abs(fitted.focal / syn.focal - 1) > 0.15
    z = syn.translation[0][2]
    assert abs(used.translation[0][2] / z - 1) < 0.02 and abs(fitted.translation[0][2] / z - 1) > 0.15
    e_used, e_fitted = (identity_error(p.identity_vertices, truth)["mean_mm"] for p in (used, fitted))
    assert e_used < e_fitted + 0.3


def test_a_cropped_or_scaled_copy_is_not_fitted_at_the_stale_focal_length(tmp_path, portrait):
    """The same EXIF on a crop or a half-size copy describes another frame: refused, and saying why."""
    _, path, exif = portrait
    img = Image.open(path)
    img.crop((0, 0, 600, 480)).save(tmp_path / "crop.jpg", exif=exif)
    img.resize((320, 240)).save(tmp_path / "half.jpg", exif=exif)
    crop, half = exif_focal(tmp_path / "crop.jpg", (600, 480)), exif_focal(tmp_path / "half.jpg", (320, 240))
    assert crop.pixels is None and "600x480 but its EXIF describes a 640x480 frame" in crop.note
    assert half.pixels is None and "scaled or cropped" in half.note


def test_workbench_fit_says_where_the_focal_length_came_from(tmp_path, portrait, capsys):
    from workbench.cli import main

    _, path, _ = portrait
    assert main(["fit", str(path), "-o", str(tmp_path / "p.npz")]) == 0
    assert "px (from the photo's EXIF: 35 mm equivalent 87 mm)" in capsys.readouterr().out
    assert main(["fit", str(path), "--focal", "1000", "-o", str(tmp_path / "q.npz")]) == 0
    assert "1000.0 px (given by --focal)" in capsys.readouterr().out
