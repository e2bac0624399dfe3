"""The hybrid line drawing of a mesh for a camera (paper sec. 7, "Contour rendering"): every line kind, cleaned up.

:func:`extract_contours` gives the silhouette, occluding contours,
suggestive contours (DeCarlo et al. 2003), boundaries and feature lines of
a mesh, hidden parts removed and short fragments dropped. Every line is a
:class:`~workbench.contours.polyline.Polyline` of points on the surface:
each point has its 3D position (model frame, mm), its pixel position, the
face it lies in and its barycentric coordinates in that face.

Where each part lives:

- :mod:`workbench.core.camera`: the :class:`~workbench.core.camera.Camera`;
- :mod:`workbench.contours.polyline`: :class:`Polyline` and its splitting helpers;
- :mod:`workbench.contours.scene`: the :class:`Scene` (projections, normals,
  mask, curvature) and the hidden-line removal, with the numba kernels of
  :mod:`workbench.contours.occlusion`;
- :mod:`workbench.contours.chains`: zero crossings and boundary loops chained into polylines;
- :mod:`workbench.contours.surface_lines`: occluding, suggestive, boundary and feature lines;
- :mod:`workbench.contours.silhouette`: the outline traced along the mask's border;
- this module: all kinds together and the clean-up.

Clean-up
--------
:func:`remove_short` drops fragments shorter than 1.5 % of the image
diagonal (the edge-map preprocessing of Zitnick & Dollar 2014 that the paper
applies: short edge fragments are noise). Smoothing, their other step, is
not applied: the lines are already smooth (zero crossings interpolated
inside faces), and moving the points would detach ``points2d`` from the
surface points that ``faces``/``bary`` name.
"""

from __future__ import annotations

import numpy as np

from workbench.contours.polyline import KINDS, MIN_LENGTH_FRACTION, Polyline
from workbench.contours.scene import Scene
from workbench.contours.silhouette import partition_silhouette
from workbench.contours.surface_lines import (
    SUGGESTIVE_THRESHOLD,
    feature_lines,
    mesh_boundaries,
    occluding_contours,
    suggestive_contours,
)
from workbench.core.camera import Camera

def remove_short(polylines: list, min_length_px: float | None = None, min_points: int = 2, *,
                 image_size: tuple | None = None) -> list[Polyline]:
    """Drop short, noisy fragments (the edge-map preprocessing of Zitnick & Dollar 2014 that the paper applies).

    Rule: a polyline is kept when it has at least ``min_points`` points and
    its 2D length is at least ``min_length_px`` pixels; by default
    (``min_length_px=None``) 1.5 % of the diagonal of ``image_size = (w, h)``
    (12 px for an 800 x 800 image).
    """
    if min_length_px is None:
        if image_size is None:
            raise ValueError("remove_short needs min_length_px or image_size")
        min_length_px = MIN_LENGTH_FRACTION * float(np.hypot(*image_size))
    return [p for p in polylines if len(p) >= min_points and p.length_px >= min_length_px]


def extract_contours(V: np.ndarray, F: np.ndarray, cam: Camera, *, kinds=KINDS, features: dict | None = None,
                     suggestive_threshold: float = SUGGESTIVE_THRESHOLD, min_length_px: float | None = None,
                     min_points: int = 2, step_px: float = 2.0, silhouette_px: float = 1.5,
                     exclusive: bool = True, depth_tol: float = 0.002, curvature_radius: int = 5,
                     visibility: str = "ray", scene: Scene | None = None) -> list[Polyline]:
    """The hybrid line drawing of a mesh for a camera, hidden parts removed and short fragments dropped.

    Parameters
    ----------
    V : (N, 3) float
    F : (F, 3) int
    cam : Camera
    kinds : iterable of str
        Line kinds to extract (subset of :data:`KINDS`).
    features : dict of name -> vertex ids, optional
        Vertex chains for the ``"feature"`` lines (e.g.
        :func:`~workbench.contours.surface_lines.landmark_feature_chains`); none without.
    suggestive_threshold : float
        See :func:`~workbench.contours.surface_lines.suggestive_contours`.
    min_length_px, min_points : see :func:`remove_short` (default 1.5 % of the image diagonal).
    step_px : float
        Maximum image distance between consecutive points.
    silhouette_px : float
        See :func:`~workbench.contours.silhouette.silhouettes`.
    exclusive : bool
        Each point in one line only: the silhouette pieces are cut out of the
        occluding and boundary lines (default). False keeps those lines whole
        (the silhouette then repeats their outline parts).
    depth_tol, curvature_radius, visibility : see :class:`~workbench.contours.scene.Scene`
        (ignored when ``scene`` is given).

    Returns
    -------
    list of Polyline
        Ordered by kind as in :data:`KINDS`.
    """
    kinds = tuple(kinds)
    unknown = set(kinds) - set(KINDS)
    if unknown:
        raise ValueError(f"unknown line kinds {sorted(unknown)} (known: {', '.join(KINDS)})")
    sc = scene if scene is not None else Scene(V, F, cam, depth_tol=depth_tol, curvature_radius=curvature_radius,
                                               visibility=visibility)
    want_sil = "silhouette" in kinds
    occ = occluding_contours(V, F, cam, step_px=step_px, scene=sc) if ("occluding" in kinds or want_sil) else []
    bnd = mesh_boundaries(V, F, cam, step_px=step_px, scene=sc) if ("boundary" in kinds or want_sil) else []
    sil = []
    if want_sil:
        sil, rest = partition_silhouette(sc, occ + bnd, silhouette_px)
        if exclusive:
            occ = [p for p in rest if p.kind == "occluding"]
            bnd = [p for p in rest if p.kind == "boundary"]
    out = {"silhouette": sil, "occluding": occ, "boundary": bnd, "suggestive": [], "feature": []}
    if "suggestive" in kinds:
        out["suggestive"] = suggestive_contours(V, F, cam, threshold=suggestive_threshold, step_px=step_px, scene=sc)
    if "feature" in kinds and features:
        out["feature"] = feature_lines(V, F, cam, features, step_px=step_px, scene=sc)
    lines = [p for k in KINDS if k in kinds for p in out[k]]
    if min_length_px is None:
        min_length_px = MIN_LENGTH_FRACTION * float(np.hypot(sc.cam.width, sc.cam.height))
    return remove_short(lines, min_length_px, min_points)
