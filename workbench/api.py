"""The few calls a script needs, one per stage of the paper, re-exported by :mod:`workbench`.

>>> import workbench as wb                                                  # doctest: +SKIP
>>> perf = wb.fit_video("face.mp4")                                         # doctest: +SKIP
>>> sketch = wb.map_strokes(perf, "strokes.json")                           # doctest: +SKIP
>>> edit = wb.edit_identity(perf, sketch)                                   # doctest: +SKIP
>>> wb.render_video("face.mp4", perf, edit, "edited.mp4")                   # doctest: +SKIP

Each call is a thin composition of the stage packages' own functions, with the same checks the
command line makes (it is what ``workbench fit``, ``sketch``, ``edit``, ``render``, ``contours``
and ``refine`` do, without the printing).
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["load_model", "fit_video", "map_strokes", "edit_identity", "render_video", "view", "contour_lines",
           "refine"]


def load_model(path: str | os.PathLike | None = None):
    """The face model (:class:`workbench.model.FaceModel`) from ``path``, ``$WORKBENCH_MODEL_DIR`` or
    ``../shared/models/sfm``."""
    from workbench.model.sfm import load_model as _load

    return _load(path) if path is not None else _load()


def fit_video(path: str | os.PathLike, *, frames: tuple | None = None, detector: str | None = None,
              face="largest", model=None, options=None):
    """Track and fit a video (or photo): its :class:`~workbench.fitting.Performance`.

    Parameters
    ----------
    path : path-like
    frames : (start, stop), optional
        Frames ``start <= i < stop`` only (``first_frame`` is then ``start``).
    detector : str, optional
        A landmark-detector plugin (default dlib).
    face : {"largest", "center"} or int
        Which face where there are several (int: the k-th from the left, from 1).
    model : FaceModel, optional
    options : FitOptions, optional
    """
    from workbench.fitting.fit import FitOptions
    from workbench.fitting.fit_video import fit_file

    result, _ = fit_file(path, model=model, frames=frames, detector=detector, face=face,
                         options=options or FitOptions())
    return result.performance


def map_strokes(perf, strokes, frame: int | None = None, *, matcher: str = "hmm", sigma: float | None = None,
                weight: float | None = None, performance_path: str | os.PathLike | None = None):
    """Map strokes drawn on one frame to landmark groups and deform them: a
    :class:`~workbench.sketch.SketchEdit` (:func:`workbench.sketch.map_strokes`).

    Parameters
    ----------
    perf : Performance
    strokes : path-like or Sketch
        A stroke file (docs/formats.md) or a :class:`~workbench.sketch.Sketch`.
    frame : int, optional
        Must equal the frame the strokes were drawn on, if given.
    matcher : str
        A stroke-matcher plugin (``hmm``, ``geometry``, ``learned``).
    sigma, weight : float, optional
        Emission width (outer-eye-corner distances) and eq. 7's shape weight.
    performance_path : path-like, optional
        The Performance's file: its checksum is recorded in the edit, and errors name it.
    """
    from workbench.sketch.sketch_edit import map_strokes as _map

    return _map(perf, strokes, frame, matcher=matcher, sigma=sigma, weight=weight, performance_path=performance_path)


def edit_identity(perf, sketch_edit, *, method: str = "dt", model=None, transfer_expression: bool = False):
    """Deform the identity by a sketch edit (paper sec. 6): an :class:`~workbench.transfer.IdentityEdit`
    (:func:`workbench.transfer.edit_identity`).

    Parameters
    ----------
    perf : Performance
    sketch_edit : SketchEdit
        From :func:`map_strokes`.
    method : str
        A transfer-solver plugin: ``dt`` (the paper's), ``biharmonic``, ``arap``.
    model : FaceModel, optional
        Its mask boundary stays fixed (default :func:`load_model`).
    transfer_expression : bool
        Also carry the expression shapes over to the edited identity.
    """
    from workbench.transfer.identity_edit import edit_identity as _edit

    model = model or load_model()
    return _edit(perf, sketch_edit, model.boundary_loop, method=method, transfer_expression=transfer_expression)


def render_video(video: str | os.PathLike, perf, edit, output: str | os.PathLike, *, background: str = "warp",
                 model=None, force: bool = False):
    """Render the edited face into every frame of ``video`` and write ``output`` (atomically): the
    :class:`~workbench.render.RenderSummary`.

    ``edit`` None re-renders the fit as it is. ``background`` "warp" moves the background with the
    face's outline, "none" leaves it. The video must be the footage ``perf`` was fitted on (``force``
    makes that a warning).
    """
    from workbench.core.io import check_outputs
    from workbench.render.video_render import render_video as _render
    from workbench.video.io import open_frames

    check_outputs([output], [video])
    model = model or load_model()
    return _render(open_frames(video), perf, output, texcoords=model.texcoords, edit=edit, background=background,
                   force=force)


def view(mesh: np.ndarray, yaw: float = 0.0, pitch: float = 0.0, size: tuple = (800, 800)):
    """A camera (:class:`workbench.core.camera.Camera`) that frames ``mesh`` (N, 3) mm from ``yaw``,
    ``pitch`` degrees, ``size`` (width, height) pixels."""
    from workbench.core.camera import Camera

    return Camera.look_at(np.asarray(mesh, dtype=np.float64), yaw, pitch, int(size[0]), int(size[1]))


def _mesh(mesh):
    """(V, F) of an IdentityEdit (its edited identity) or a (V, F) pair."""
    if hasattr(mesh, "edited_identity_vertices"):
        return mesh.edited_identity_vertices, mesh.triangles
    V, F = mesh
    return np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)


def contour_lines(mesh, camera, **options) -> list:
    """The line drawing of ``mesh`` (an IdentityEdit, or (V (N, 3), F (M, 3))) seen by ``camera``
    (:func:`view`): a list of :class:`~workbench.contours.Polyline` (paper sec. 7).

    (Not named ``contours``: that is the stage package, ``workbench.contours``.)"""
    from workbench.contours.drawing import extract_contours

    V, F = _mesh(mesh)
    return extract_contours(V, F, camera, **options)


def refine(edit, camera, erase: dict, redraw: np.ndarray):
    """Erase part of the edited identity's contour lines seen by ``camera`` and redraw it along ``redraw``
    (m, 2) pixels: the re-solved :class:`~workbench.transfer.IdentityEdit` (paper sec. 7).

    ``erase`` is the eraser stroke, ``{"stroke": [[x, y], ...], "width": px}`` (docs/formats.md).
    """
    from workbench.contours.refinement import refine as _refine

    return _refine(edit, camera, contour_lines(edit, camera), erase, np.asarray(redraw, dtype=np.float64))
