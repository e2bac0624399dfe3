"""Kept for compatibility: the old home of the contour extraction (paper sec. 7), now split by idea.

This module only re-exports the public names it used to define, so that
``from workbench.contours.extract import ...`` keeps working for code
outside the repository. New code imports from the new homes:

- :class:`~workbench.core.camera.Camera`: :mod:`workbench.core.camera`
  (with the rotations :func:`~workbench.core.camera.rot_x`,
  :func:`~workbench.core.camera.rot_y`);
- :class:`Polyline`, :data:`KINDS`, :data:`MIN_LENGTH_FRACTION`: :mod:`workbench.contours.polyline`;
- :data:`GRID_CELL` and the numba occlusion kernels: :mod:`workbench.contours.occlusion`;
- :class:`Scene` and the hidden-line removal: :mod:`workbench.contours.scene`;
- :func:`boundary_chains` and the zero-crossing chains: :mod:`workbench.contours.chains`;
- :func:`occluding_contours`, :func:`suggestive_contours` (DeCarlo et al. 2003),
  :func:`radial_curvature`, :func:`mesh_boundaries`, :func:`feature_lines`,
  :func:`landmark_feature_chains`, :data:`SUGGESTIVE_THRESHOLD`: :mod:`workbench.contours.surface_lines`;
- :func:`silhouettes`: :mod:`workbench.contours.silhouette`;
- :func:`extract_contours`, :func:`remove_short`: :mod:`workbench.contours.drawing`.

The former private helpers (``_chain``, ``_trace_outline``, ...) are not
re-exported; they were never part of the interface.
"""

from workbench.contours.chains import boundary_chains
from workbench.contours.drawing import extract_contours, remove_short
from workbench.contours.occlusion import GRID_CELL
from workbench.contours.polyline import KINDS, MIN_LENGTH_FRACTION, Polyline
from workbench.contours.scene import Scene
from workbench.contours.silhouette import silhouettes
from workbench.contours.surface_lines import (
    SUGGESTIVE_THRESHOLD,
    feature_lines,
    landmark_feature_chains,
    mesh_boundaries,
    occluding_contours,
    radial_curvature,
    suggestive_contours,
)
from workbench.core.camera import Camera

__all__ = [
    "GRID_CELL", "KINDS", "MIN_LENGTH_FRACTION", "SUGGESTIVE_THRESHOLD", "Camera", "Polyline", "Scene",
    "boundary_chains", "extract_contours", "feature_lines", "landmark_feature_chains", "mesh_boundaries",
    "occluding_contours", "radial_curvature", "remove_short", "silhouettes", "suggestive_contours",
]
