"""Contour maps of a mesh seen by a camera (paper sec. 7, "Contour rendering").

A hybrid line drawing made of the mesh's silhouette, occluding contours,
suggestive contours (DeCarlo et al. 2003), shape (mesh) boundaries and,
optionally, feature lines through given vertex chains (the landmark groups).
:func:`extract_contours` finds the lines on the surface seen by a
:class:`Camera` and removes their hidden parts (a :class:`Scene` holds what
every line kind needs); each line is a :class:`Polyline`. :func:`render_png`,
:func:`write_svg` and :func:`write_json` draw and store them (the JSON with
the face and barycentric coordinates of every point, so that an edited line
can be lifted back onto the mesh: :func:`from_json`);
:func:`refine` re-solves an edited identity after a stretch of its contour
map was erased and redrawn (contour-based refinement, :func:`undo_refinement`).
"""

from workbench.contours.contourmap import (
    STYLES,
    from_json,
    load_json,
    render_image,
    render_png,
    svg_text,
    to_json,
    write_json,
    write_svg,
)
from workbench.contours.drawing import extract_contours, remove_short
from workbench.contours.polyline import KINDS, Polyline
from workbench.contours.refinement import REFINE_WEIGHTS, erased_mask, refine, select_run, undo_refinement
from workbench.contours.scene import Scene
from workbench.contours.silhouette import silhouettes
from workbench.contours.surface_lines import (
    feature_lines,
    landmark_feature_chains,
    mesh_boundaries,
    occluding_contours,
    suggestive_contours,
)
from workbench.core.camera import Camera

__all__ = [
    "KINDS", "REFINE_WEIGHTS", "STYLES", "Camera", "Polyline", "Scene", "erased_mask", "extract_contours",
    "feature_lines", "from_json", "landmark_feature_chains", "load_json", "mesh_boundaries", "occluding_contours",
    "refine", "remove_short", "render_image", "render_png", "select_run", "silhouettes", "suggestive_contours",
    "svg_text", "to_json", "undo_refinement", "write_json", "write_svg",
]
