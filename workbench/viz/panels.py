"""Pictures of a fit for notebooks and figures: the window's three views (video frame | 3D mesh | contour
lines) as one image, without Qt or OpenGL (the workbench's own rasteriser draws the mesh).

>>> from workbench.core.camera import Camera
>>> from workbench.model import load_model
>>> from workbench.viz.panels import shaded_mesh
>>> m = load_model()
>>> img = shaded_mesh(m.mean, m.triangles, Camera.look_at(m.mean, 0, 0, 64, 48))
>>> img.shape, img.dtype.name, bool((img < 255).any())
((48, 64, 3), 'uint8', True)
"""

from __future__ import annotations

import numpy as np

__all__ = ["shaded_mesh", "line_drawing", "three_views", "show"]


def shaded_mesh(V: np.ndarray, F: np.ndarray, camera) -> np.ndarray:
    """Mesh ``V`` (N, 3) mm, triangles ``F`` (M, 3), seen by ``camera``: (h, w, 3) uint8 BGR, grey, lit from
    the camera, so that folds and spikes show; white where there is no face."""
    from workbench.render import rasterize

    X = V @ camera.R.T + camera.t
    r = rasterize(camera.project(V), X[:, 2], F, camera.width, camera.height)
    n = np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])
    N = np.zeros_like(X)
    for k in range(3):
        np.add.at(N, F[:, k], n)
    N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
    inside = r.triangle >= 0
    tri = F[np.maximum(r.triangle, 0)]
    normal = np.einsum("hwk,hwkd->hwd", r.bary, N[tri])
    toward = -(X[tri] * r.bary[..., None]).sum(2)  # from the surface point to the camera
    lit = np.abs(np.einsum("hwd,hwd->hw", normal, toward)) / np.maximum(
        np.linalg.norm(normal, axis=2) * np.linalg.norm(toward, axis=2), 1e-12)
    grey = np.where(inside, 60 + 180 * lit, 255).astype(np.uint8)
    return np.ascontiguousarray(np.repeat(grey[..., None], 3, axis=2))


def line_drawing(V: np.ndarray, F: np.ndarray, camera, *, kinds=("silhouette", "occluding", "feature")):
    """The contour lines (paper sec. 7) of ``V`` seen by ``camera``: (h, w, 3) uint8 BGR, ink on white."""
    from workbench.contours import extract_contours, render_image

    lines = [ln for ln in extract_contours(V, F, camera) if kinds is None or ln.kind in kinds]
    return np.ascontiguousarray(render_image(lines, camera.width, camera.height)[:, :, ::-1])


def three_views(frame: np.ndarray, perf, t: int, *, edit=None, size: int = 360, yaw: float = 30.0) -> np.ndarray:
    """The window's three views of row ``t`` as one (size, 3 size, 3) uint8 BGR image.

    Parameters
    ----------
    frame : (h, w, 3) uint8
        The video frame of row ``t`` (BGR).
    perf : Performance
    edit : IdentityEdit, optional
        Draw the edited face (its frame-``t`` mesh) in the second and third views.
    size : int
        Pixels per view (square).
    yaw : float
        Degrees the mesh and line views turn from the front, so that depth shows.

    Returns
    -------
    (size, 3 size, 3) uint8
        Frame with the fitted mesh drawn on it | the frame's mesh, shaded | its contour lines.
    """
    import cv2

    from workbench.core.camera import Camera
    from workbench.viz.overlay import draw_overlay

    if edit is None:
        V = perf.vertices(t)
    else:
        V = perf.vertices(t, edit.edited_identity_vertices, edit.edited_expression_basis)
    over = draw_overlay(frame, perf, t)
    h, w = over.shape[:2]
    k = size / max(h, w)
    over = cv2.resize(over, (int(round(w * k)), int(round(h * k))), interpolation=cv2.INTER_AREA)
    pad = np.full((size, size, 3), 255, np.uint8)
    y0, x0 = (size - over.shape[0]) // 2, (size - over.shape[1]) // 2
    pad[y0:y0 + over.shape[0], x0:x0 + over.shape[1]] = over
    cam = Camera.look_at(V, yaw, 0.0, size, size)
    return np.hstack([pad, shaded_mesh(V, perf.triangles, cam), line_drawing(V, perf.triangles, cam)])


def show(image: np.ndarray, title: str | None = None, *, width: float = 12.0):
    """Show a BGR ``image`` with matplotlib (inline in a notebook); the figure."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(width, width * image.shape[0] / image.shape[1]))
    ax.imshow(image[:, :, ::-1])
    ax.set_axis_off()
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig
