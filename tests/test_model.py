"""Loading the Surrey Face Model without eos, and its failure modes."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from workbench.core.errors import ModelFileError
from workbench.model import sfm
from workbench.model.expressions import expression_basis


def test_loads_all_parts(model):
    assert model.n_vertices == 3448
    assert model.identity_basis.shape == (63, 3448, 3)
    assert model.eigenvalues.shape == (63,) and np.all(np.diff(model.eigenvalues) <= 0)
    assert model.triangles.shape == (6736, 3)
    assert model.texcoords.shape == (3448, 2)
    assert 0.0 <= model.texcoords.min() and model.texcoords.max() <= 1.0
    assert model.blendshapes.shape == (6, 3448, 3)
    assert model.blendshape_names == ("anger", "disgust", "fear", "happiness", "sadness", "surprise")
    # iBUG 9 (chin) is vertex 33 in the 1-based file; 61 and 65 (inner mouth corners) are undefined.
    assert model.landmark_to_vertex[8] == 33
    assert model.landmark_to_vertex[60] == -1 and model.landmark_to_vertex[64] == -1
    assert model.inner_landmarks.size == 49
    assert model.contour_right.size == 17 and model.contour_left.size == 17


def test_rescaled_basis_matches_eigenvalues(model):
    # Each orthonormal component scaled by sqrt(eigenvalue): its squared norm is the eigenvalue.
    norms = np.sum(model.identity_basis.reshape(63, -1) ** 2, axis=1)
    np.testing.assert_allclose(norms, model.eigenvalues, rtol=1e-4)


def test_boundary_loop_is_the_jaw_line(model):
    # The SFM face mask's outer boundary is one loop of 112 vertices that holds
    # all 34 model-contour vertices.
    assert model.boundary_loop.size == 112
    assert np.isin(model.contour_right, model.boundary_loop).all()
    assert np.isin(model.contour_left, model.boundary_loop).all()


def test_mean_face_geometry_in_mm(model):
    # The subject's right outer eye corner (iBUG 37) is at negative x; eyes ~92 mm apart.
    L = model.landmark_to_vertex
    r, l = model.mean[L[36]], model.mean[L[45]]
    assert r[0] < 0 < l[0]
    assert 85 < np.linalg.norm(l - r) < 100
    assert model.mean[L[30], 2] > model.mean[L[36], 2]  # nose tip nearer the viewer than the eyes


def test_identity_mesh_is_linear(model):
    u = np.zeros(63)
    u[0] = 1.0
    np.testing.assert_allclose(model.identity_mesh(u) - model.mean, model.identity_basis[0])


def test_model_dir_setting(monkeypatch, tmp_path, model):
    shutil.copytree(model.directory, tmp_path / "m")
    monkeypatch.setenv(sfm.MODEL_DIR_ENV, str(tmp_path / "m"))
    assert sfm.default_model_dir() == tmp_path / "m"
    assert sfm.load_model().checksum == model.checksum


@pytest.mark.parametrize("name", [sfm.SHAPE_FILE, sfm.BLENDSHAPE_FILE, sfm.MAPPING_FILE, sfm.CONTOUR_FILE])
def test_missing_file_is_named(tmp_path, model, name):
    d = tmp_path / "m"
    shutil.copytree(model.directory, d)
    (d / name).unlink()
    with pytest.raises(ModelFileError, match=name):
        sfm.load_model(d)


@pytest.mark.parametrize("name", [sfm.SHAPE_FILE, sfm.BLENDSHAPE_FILE])
def test_truncated_file_is_named(tmp_path, model, name):
    d = tmp_path / "m"
    shutil.copytree(model.directory, d)
    data = (d / name).read_bytes()
    (d / name).write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match=f"{name}.*truncated"):
        sfm.load_model(d)


def test_corrupt_mapping_is_named(tmp_path, model):
    d = tmp_path / "m"
    shutil.copytree(model.directory, d)
    (d / sfm.MAPPING_FILE).write_text("[landmark_mappings\n9 = = 33\n")
    with pytest.raises(ModelFileError, match="ibug_to_sfm.txt.*TOML"):
        sfm.load_model(d)


def test_extended_basis_acts_where_named(model):
    b = expression_basis(model, "extended")
    assert b.size == 18 and b.names[:6] == model.blendshape_names
    L = model.landmark_to_vertex
    shape = dict(zip(b.names, b.shapes))
    # Jaw opening drops the chin by > 10 mm and leaves the brows and eyes still.
    assert shape["jaw_open"][L[8], 1] < -10.0
    assert np.abs(shape["jaw_open"][L[17:27]]).max() < 1e-6
    # A right blink closes the right eye (upper lid down ~ to the lower lid) and not the left.
    drop = -shape["blink_right"][L[37], 1]
    gap = model.mean[L[37], 1] - model.mean[L[41], 1]
    assert 0.8 * gap < drop < 1.0 * gap
    assert np.abs(shape["blink_right"][L[42:48]]).max() < 1e-6
    # A left brow raise lifts the left brow 8 mm; the right brow does not move.
    np.testing.assert_allclose(shape["brow_raise_left"][L[22:27], 1], 8.0, atol=1e-6)
    assert np.abs(shape["brow_raise_left"][L[17:22]]).max() < 1e-6
    # The mask boundary stays put for mouth actions other than the jaw.
    assert np.abs(shape["lip_stretch"][model.boundary_loop]).max() < 1e-6
