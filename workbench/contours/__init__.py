"""Contour maps of a mesh seen by a camera (paper sec. 7, "Contour rendering").

A hybrid line drawing made of the mesh's silhouette, occluding contours,
suggestive contours (DeCarlo et al. 2003), shape (mesh) boundaries and,
optionally, feature lines through given vertex chains (the landmark groups).
:mod:`workbench.contours.extract` finds the lines on the surface and removes
their hidden parts; :mod:`workbench.contours.contourmap` draws them (PNG,
SVG) and stores them (JSON, with the face and barycentric coordinates of
every point, so that an edited line can be lifted back onto the mesh).
"""

from workbench.contours.contourmap import (
    STYLES,
    from_json,
    load_json,
    render_png,
    to_json,
    write_json,
    write_svg,
)
from workbench.contours.extract import (
    KINDS,
    Camera,
    Polyline,
    Scene,
    extract_contours,
    feature_lines,
    landmark_feature_chains,
    mesh_boundaries,
    occluding_contours,
    remove_short,
    silhouettes,
    suggestive_contours,
)

__all__ = [
    "KINDS", "STYLES", "Camera", "Polyline", "Scene", "extract_contours", "feature_lines", "from_json",
    "landmark_feature_chains", "load_json", "mesh_boundaries", "occluding_contours", "remove_short",
    "render_png", "silhouettes", "suggestive_contours", "to_json", "write_json", "write_svg",
]
