"""Exports read back by real clients: pygltflib, pxr (usd-core), pyvista/VTK, csv/json, and Blender itself."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import DATA
from workbench.export import CV_TO_GL, export

D18 = DATA / "videos" / "liveportrait_d18.mp4"
HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def fitted(tmp_path_factory, model):
    """d18 frames 0-59 fitted, with frames 20-22 made invalid (as a lost track leaves them), and the demo's
    identity edit (strokes on frame 40, sketch -> transfer)."""
    from workbench.core.paths import demo_strokes
    from workbench.fitting.fit_video import fit_file
    from workbench.sketch.sketch_edit import map_strokes
    from workbench.transfer.identity_edit import edit_identity

    d = tmp_path_factory.mktemp("export")
    perf = fit_file(D18, model=model, frames=(0, 60))[0].performance
    perf.valid[20:23] = False
    perf.confidence[20:23] = 0.0
    path = d / "d18.perf.npz"
    perf.save(path)
    edit = edit_identity(perf, map_strokes(perf, demo_strokes(), 40, performance_path=path), model.boundary_loop)
    return d, path, perf, edit


def expected_world(perf, t: int, edit=None, unit: float = 1.0) -> np.ndarray:
    """The Performance's own mesh of row ``t`` (edited when given) in the exports' world axes."""
    if edit is None:
        X = perf.camera_vertices(t)
    else:
        X = perf.camera_vertices(t, edit.edited_identity_vertices, edit.edited_expression_basis)
    return X @ CV_TO_GL.T * unit


# -- glTF ---------------------------------------------------------------------------------------------

def _accessor(gl, blob: bytes, k: int) -> np.ndarray:
    """An accessor's data, read through pygltflib's object model (float32 or uint32)."""
    import pygltflib as g

    acc = gl.accessors[k]
    view = gl.bufferViews[acc.bufferView]
    dtype = np.uint32 if acc.componentType == g.UNSIGNED_INT else np.float32
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc.type]
    start = view.byteOffset + (acc.byteOffset or 0)
    return np.frombuffer(blob, dtype, acc.count * width, start).reshape(acc.count, width)


def gltf_world(path: Path, frame_index: int) -> tuple:
    """(world vertices at key ``frame_index``, the glTF object): evaluated from pygltflib's reading."""
    import pygltflib as g
    from scipy.spatial.transform import Rotation

    gl = g.GLTF2().load(str(path))
    blob = gl.binary_blob()
    prim = gl.meshes[0].primitives[0]
    base = _accessor(gl, blob, prim.attributes.POSITION).astype(np.float64)
    targets = np.stack([_accessor(gl, blob, t["POSITION"]) for t in prim.targets]).astype(np.float64)
    anim = gl.animations[0]
    out = {}
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        out[ch.target.path] = _accessor(gl, blob, s.output).astype(np.float64)
    S = len(prim.targets)
    w = out["weights"].reshape(-1, S)[frame_index]
    q = out["rotation"][frame_index]
    V = base + np.tensordot(w, targets, axes=1)
    return V @ Rotation.from_quat(q).as_matrix().T + out["translation"][frame_index], gl


def test_glb_read_back_by_pygltflib_gives_the_performances_mesh_at_every_frame(fitted):
    d, _, perf, _ = fitted
    out = d / "plain.glb"
    summary = export(perf, out)
    assert summary.invalid_frames == [20, 21, 22] and summary.texture.startswith("mean isomap")
    for t in (0, 31, 59):
        V, gl = gltf_world(out, t)
        assert np.abs(V - expected_world(perf, t)).max() < 1e-4  # float32 in the file: 2e-5 mm seen
    names = gl.meshes[0].extras["targetNames"]
    assert len(names) == 2 * perf.expression_basis.shape[0] and "identity_edit" not in names
    w = _accessor(gl, gl.binary_blob(), gl.animations[0].samplers[2].output)
    assert w.min() >= 0 and w.max() <= 1 + 1e-6  # one-sided shapes: weights as DCC tools keep them
    times = None
    import pygltflib as g

    blob = gl.binary_blob()
    times = _accessor(gl, blob, gl.animations[0].samplers[0].input)[:, 0]
    np.testing.assert_allclose(times, np.arange(60) / perf.meta["fps"], atol=1e-6)
    cam = gl.cameras[0].perspective
    assert abs(cam.yfov - 2 * np.arctan(240 / perf.focal)) < 1e-6 and cam.aspectRatio == 1.0
    # Seen through the glTF camera (at the origin, looking down -z, image centre at (w-1)/2 in pixel
    # indices), the mesh falls where the Performance projects it: on the video frame.
    V, _ = gltf_world(out, 31)
    f_gl = 240 / np.tan(cam.yfov / 2)
    uv = np.column_stack([239.5 + f_gl * V[:, 0] / -V[:, 2], 239.5 - f_gl * V[:, 1] / -V[:, 2]])
    assert np.abs(uv - perf.project(perf.camera_vertices(31))).max() < 1e-3
    assert gl.images[0].mimeType == "image/png" and gl.materials[0].pbrMetallicRoughness.baseColorTexture.index == 0
    extras = gl.scenes[0].extras
    assert extras["invalid_frames"] == [20, 21, 22] and extras["unit"] == "mm"
    # An invalid frame holds the previous fitted frame's pose and expression.
    V20, _ = gltf_world(out, 20)
    V19, _ = gltf_world(out, 19)
    assert np.abs(V20 - V19).max() < 1e-6
    assert g  # pygltflib is the reader


def test_glb_with_an_edit_is_the_edited_performance_at_weight_one_and_dials_it(fitted):
    d, _, perf, edit = fitted
    out = d / "edited.glb"
    s = export(perf, out, edit=edit, unit="m", texture=False)
    assert s.shapes == perf.expression_basis.shape[0] + 1 and 0 <= s.edit_weight0_error < 1.0
    V, gl = gltf_world(out, 40)
    assert gl.meshes[0].extras["targetNames"][-1] == "identity_edit"
    assert np.abs(V - expected_world(perf, 40, edit, 1e-3)).max() < 1e-4 * 1e-3  # 1e-4 mm, in metres


# -- USD ----------------------------------------------------------------------------------------------

def usd_world(path: Path, frame: int) -> np.ndarray:
    """World points of the face at time code ``frame``, evaluated by pxr: UsdSkel's blend shapes, then the
    Xform's local-to-world transform."""
    from pxr import Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(path))
    mesh = stage.GetPrimAtPath("/Performance/Head/Face")
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/Performance"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    skinning = cache.GetSkinningQuery(mesh)
    skel = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/Performance/Head/Skel")))
    weights = skel.GetAnimQuery().ComputeBlendShapeWeights(frame)
    sub = skinning.GetBlendShapeMapper().Remap(weights)
    bsq = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(mesh))
    sub_weights, indices, sub_shapes = bsq.ComputeSubShapeWeights(sub)
    points = UsdGeom.Mesh(mesh).GetPointsAttr().Get(frame)
    bsq.ComputeDeformedPoints(sub_weights, indices, sub_shapes, bsq.ComputeBlendShapePointIndices(),
                              bsq.ComputeSubShapePointOffsets(), points)
    M = np.array(UsdGeom.Xformable(mesh).ComputeLocalToWorldTransform(frame))
    P = np.array(points, np.float64)
    return P @ M[:3, :3] + M[3, :3]


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_usd_read_back_by_pxr_gives_the_performances_mesh(fitted, suffix):
    from pxr import Usd, UsdGeom

    d, _, perf, edit = fitted
    out = d / f"edited{suffix}"
    s = export(perf, out, edit=edit)
    assert [p.name for p in s.extra_files] == [f"edited.isomap.png"]
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == perf.meta["fps"] and (stage.GetStartTimeCode(),
                                                                   stage.GetEndTimeCode()) == (0, 59)
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and abs(UsdGeom.GetStageMetersPerUnit(stage) - 0.001) < 1e-12
    for t in (0, 40, 59):
        assert np.abs(usd_world(out, t) - expected_world(perf, t, edit)).max() < 1e-4  # float32 points
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/Performance/Camera")).GetCamera(0)
    assert abs(cam.focalLength / cam.horizontalAperture - perf.focal / 480) < 1e-6


# -- VTKHDF -------------------------------------------------------------------------------------------

def test_vtkhdf_read_back_by_vtk_gives_the_mesh_and_its_arrays_at_each_time(fitted):
    """VTK's own vtkHDFReader steps through the time steps; pyvista wraps what it reads."""
    import pyvista as pv
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as sddp
    from vtkmodules.vtkIOHDF import vtkHDFReader

    d, _, perf, edit = fitted
    out = d / "edited.vtkhdf"
    export(perf, out, edit=edit, texture=False)
    reader = vtkHDFReader()
    reader.SetFileName(str(out))
    reader.UpdateInformation()
    assert reader.GetNumberOfSteps() == 60
    times = np.array(reader.GetOutputInformation(0).Get(sddp.TIME_STEPS()))
    np.testing.assert_allclose(times, np.arange(60) / perf.meta["fps"], atol=1e-9)
    for t in (0, 40):
        reader.SetStep(t)
        reader.Update()
        mesh = pv.wrap(reader.GetOutput())
        assert mesh.n_cells == len(perf.triangles)
        assert np.abs(mesh.points - expected_world(perf, t, edit)).max() < 1e-4
        np.testing.assert_allclose(mesh.point_data["edit_displacement"],
                                   edit.edited_identity_vertices - perf.identity_vertices, atol=1e-9)
        assert mesh.point_data["isomap_color"].shape == (perf.identity_vertices.shape[0], 3)
        assert mesh.field_data["frame"][0] == t


# -- tables -------------------------------------------------------------------------------------------

def test_csv_and_json_tables_give_pose_and_coefficients_and_mark_invalid_frames(fitted):
    from workbench.core.camera import head_angles

    d, _, perf, _ = fitted
    export(perf, d / "pose.csv", unit="cm")
    export(perf, d / "pose.json")
    rows = list(csv.DictReader(open(d / "pose.csv")))
    assert len(rows) == 60 and rows[20]["valid"] == "0" and rows[20]["yaw_deg"] == "" and rows[19]["valid"] == "1"
    yaw = head_angles(perf.rotation[31])[0]
    assert abs(float(rows[31]["yaw_deg"]) - yaw) < 1e-9
    assert abs(float(rows[31]["tz"]) - perf.translation[31, 2] / 10) < 1e-9
    names = perf.meta["expression_names"]
    assert abs(float(rows[31][f"e_{names[3]}"]) - perf.expression[31, 3]) < 1e-12
    doc = json.loads((d / "pose.json").read_text())
    assert doc["columns"][:3] == ["frame", "time_s", "valid"] and doc["rows"][21][doc["columns"].index("tx")] is None


# -- bad input ----------------------------------------------------------------------------------------

def test_the_export_command_refuses_an_unknown_extension_and_an_unwritable_place(fitted, tmp_path):
    d, path, _, _ = fitted
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "export", str(path), "-o", str(tmp_path / "x.fbx")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "unknown export format '.fbx'" in r.stderr and ".glb" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "x.fbx").exists()
    (tmp_path / "file").write_text("a file where a folder should be")
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "export", str(path), "-o",
                        str(tmp_path / "file" / "x.glb")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "export", str(path), "-o", str(path)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and path.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["file"]  # nothing partial


def test_the_export_command_writes_a_glb_of_a_frame_range(fitted, tmp_path):
    import pygltflib as g

    _, path, perf, _ = fitted
    out = tmp_path / "range.glb"
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "export", str(path), "-o", str(out), "--frames",
                        "10:30"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "frames 10-29" in r.stdout and "3 frames were not fitted (20, 21, 22)" in r.stdout
    gl = g.GLTF2().load(str(out))
    assert gl.accessors[gl.animations[0].samplers[0].input].count == 20


# -- Blender ------------------------------------------------------------------------------------------

@pytest.mark.skipif(shutil.which("blender") is None, reason="Blender is not installed (.ci/run installs it)")
def test_blender_imports_the_glb_with_its_shape_keys_animation_and_the_performances_vertices(fitted, tmp_path):
    """Debian's Blender, headless, imports the .glb with its own glTF importer."""
    d, _, perf, edit = fitted
    glb = tmp_path / "edited.glb"
    export(perf, glb, edit=edit)
    frames = [0, 30, 59]  # keys lie at frame / fps seconds: Blender's frames are the video's
    args = tmp_path / "args.json"
    seen = tmp_path / "seen.json"
    args.write_text(json.dumps({"glb": str(glb), "fps": perf.meta["fps"], "frames": frames, "out": str(seen)}))
    # Debian's Blender embeds the system Python and takes its home from the first python3 on PATH: a
    # virtualenv's or pyenv's would hide Debian's numpy from it.
    env = dict(os.environ, PATH=f"/usr/bin:/bin:{os.environ.get('PATH', '')}")
    r = subprocess.run(["blender", "-b", "--factory-startup", "--python", str(HERE / "blender" / "import_glb.py"),
                        "--", str(args)], capture_output=True, text=True, timeout=600, env=env)
    assert seen.exists(), r.stdout[-3000:] + r.stderr[-3000:]
    got = json.loads(seen.read_text())
    names = perf.meta["expression_names"]
    assert got["shape_keys"][0] == "Basis"
    assert got["shape_keys"][1:] == [n + s for n in names for s in "+-"] + ["identity_edit"]
    assert got["ranges"]["shape_keys"] == [0.0, 59.0] and got["ranges"]["object"] == [0.0, 59.0]
    assert got["cameras"] == 1
    for f in frames:
        V = np.array(got["vertices"][str(f)])
        assert V.shape == perf.identity_vertices.shape
        assert np.abs(V - expected_world(perf, f, edit)).max() < 1e-3, (f, np.abs(V - expected_world(
            perf, f, edit)).max())
