"""The contours package after the split of contours/extract.py: old import paths give the new homes' objects."""

from __future__ import annotations

import subprocess
import sys

import workbench.contours as contours
import workbench.contours.extract as extract
from workbench.contours import chains, drawing, occlusion, polyline, scene, silhouette, surface_lines
from workbench.core import camera

#: Each name the compatibility module re-exports, and its new home.
HOMES = {
    "Camera": camera,
    "KINDS": polyline, "MIN_LENGTH_FRACTION": polyline, "Polyline": polyline,
    "GRID_CELL": occlusion,
    "Scene": scene,
    "boundary_chains": chains,
    "SUGGESTIVE_THRESHOLD": surface_lines, "feature_lines": surface_lines,
    "landmark_feature_chains": surface_lines, "mesh_boundaries": surface_lines,
    "occluding_contours": surface_lines, "radial_curvature": surface_lines, "suggestive_contours": surface_lines,
    "silhouettes": silhouette,
    "extract_contours": drawing, "remove_short": drawing,
}


def test_old_import_path_gives_the_new_homes_objects():
    assert extract.Camera is camera.Camera
    assert sorted(extract.__all__) == sorted(HOMES)
    for name, home in HOMES.items():
        assert getattr(extract, name) is getattr(home, name), name
    from workbench.contours.extract import Camera, Polyline, Scene, extract_contours  # the old spelling

    assert (Camera, Polyline, Scene, extract_contours) == (camera.Camera, polyline.Polyline, scene.Scene,
                                                            drawing.extract_contours)


def test_package_names_are_the_new_homes_objects():
    for name in contours.__all__:
        if name in HOMES:
            assert getattr(contours, name) is getattr(HOMES[name], name), name


def test_core_camera_does_not_import_contours():
    code = "import sys, workbench.core.camera; print(any(m.startswith('workbench.contours') for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
