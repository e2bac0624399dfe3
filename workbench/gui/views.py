"""The window's three views: the video frame (left), the 3D mesh (middle), the contour lines (right).

The frame and contour views are plain Qt widgets that paint a numpy image
(through a ``QImage`` that shares its memory) with vector overlays on top;
updating them replaces one image, never a scene. The mesh view is a
pyvistaqt ``QtInteractor`` whose actors are made once: frames and edits
overwrite their point arrays in place.

Coordinates: image pixels have their centres at integers (as in every
workbench file), so widget position ``p`` maps to image ``(p - offset) / s - 0.5``.
"""

from __future__ import annotations

import time

import numpy as np
from qtpy.QtCore import QEvent, QPointF, QRectF, Qt, QTimer, Signal
from qtpy.QtGui import QColor, QImage, QPainter, QPainterPath, QPen, QTransform
from qtpy.QtWidgets import QSizePolicy, QToolTip, QVBoxLayout, QWidget

from workbench.viz.sketch_view import GROUP_COLOURS, REJECTED

#: Overlay colours (RGB) of the frame view.
LANDMARK_RGB = (0, 220, 0)
RESIDUAL_RGB = (255, 60, 60)
ANCHOR_RGB = (255, 200, 0)


def group_colour(index: int | None) -> QColor:
    """The stroke colour of a landmark group (the library's sketch picture's palette); grey when rejected."""
    b, g, r = REJECTED if index is None else GROUP_COLOURS[index % len(GROUP_COLOURS)]
    return QColor(r, g, b)


def _path(points: np.ndarray) -> QPainterPath:
    path = QPainterPath()
    if len(points):
        path.moveTo(QPointF(*points[0]))
        for x, y in points[1:]:
            path.lineTo(QPointF(x, y))
    return path


class ImageView(QWidget):
    """A widget that shows one image scaled to fit (aspect kept) and lets the mouse draw strokes on it.

    Signals
    -------
    strokeDrawn(points, times)
        A finished stroke: (n, 2) float image pixels and (n,) seconds since its start.
    """

    strokeDrawn = Signal(object, object)
    resized = Signal()

    def __init__(self, parent=None, *, background=(40, 40, 40)):
        super().__init__(parent)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMinimumSize(240, 240)
        self.setMouseTracking(True)
        self._bg = QColor(*background)
        self._array: np.ndarray | None = None  # keeps the QImage's memory alive
        self._size = (0, 0)
        self._qimage: QImage | None = None
        self.drawing_enabled = True
        self.pen_colour = QColor(255, 255, 255)
        self._live: list | None = None  # the stroke being drawn: [(x, y, t), ...]
        self._t0 = 0.0
        self.paint_count = 0

    # -- image -------------------------------------------------------------------------------------

    def set_image(self, image: np.ndarray, *, bgr: bool = True, size: tuple | None = None) -> None:
        """Show an (h, w, 3) uint8 image (BGR unless ``bgr`` is False); the widget repaints soon.

        ``size`` (width, height): the pixel grid the image stands for, when it was made smaller
        than that (a preview at the view's resolution); overlays and strokes stay in that grid.
        """
        img = np.ascontiguousarray(image)
        h, w = img.shape[:2]
        fmt = QImage.Format.Format_BGR888 if bgr else QImage.Format.Format_RGB888
        self._array = img
        self._size = (w, h) if size is None else (int(size[0]), int(size[1]))
        self._qimage = QImage(img.data, w, h, int(img.strides[0]), fmt)
        self.update()

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the image's pixel grid (see :meth:`set_image`)."""
        return (0, 0) if self._array is None else self._size

    def image_rect(self) -> tuple[float, float, float]:
        """(offset x, offset y, scale) of the image in the widget."""
        w, h = self.image_size
        if not w:
            return 0.0, 0.0, 1.0
        s = min(self.width() / w, self.height() / h)
        return (self.width() - s * w) / 2, (self.height() - s * h) / 2, s

    def to_image(self, x: float, y: float) -> np.ndarray:
        ox, oy, s = self.image_rect()
        return np.array([(x - ox) / s - 0.5, (y - oy) / s - 0.5])

    def to_widget(self, p: np.ndarray) -> np.ndarray:
        ox, oy, s = self.image_rect()
        return (np.asarray(p, float) + 0.5) * s + [ox, oy]

    def image_transform(self) -> QTransform:
        ox, oy, s = self.image_rect()
        return QTransform(s, 0, 0, s, ox + 0.5 * s, oy + 0.5 * s)

    # -- painting ----------------------------------------------------------------------------------

    def paintEvent(self, event) -> None:  # noqa: N802 - Qt's name
        p = QPainter(self)
        p.fillRect(self.rect(), self._bg)
        if self._qimage is not None:
            ox, oy, s = self.image_rect()
            w, h = self.image_size
            p.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, s * w < 0.99 * self._array.shape[1])
            p.drawImage(QRectF(ox, oy, w * s, h * s), self._qimage)
            p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
            p.setTransform(self.image_transform())
            self.paint_overlays(p)
            if self._live and len(self._live) > 1:
                p.setPen(self._pen(self.pen_colour, 2.5))
                p.drawPath(_path(np.array(self._live)[:, :2]))
        p.end()
        self.paint_count += 1

    def paint_overlays(self, p: QPainter) -> None:
        """Draw overlays in image coordinates (subclasses)."""

    def resizeEvent(self, event) -> None:  # noqa: N802
        super().resizeEvent(event)
        self.resized.emit()

    @staticmethod
    def _pen(colour: QColor, width: float, dashed: bool = False) -> QPen:
        pen = QPen(colour, width)
        pen.setCosmetic(True)  # width in screen pixels, whatever the image's scale
        pen.setCapStyle(Qt.PenCapStyle.RoundCap)
        pen.setJoinStyle(Qt.PenJoinStyle.RoundJoin)
        if dashed:
            pen.setStyle(Qt.PenStyle.DashLine)
        return pen

    # -- drawing with the mouse --------------------------------------------------------------------

    def mousePressEvent(self, event) -> None:  # noqa: N802
        if event.button() == Qt.MouseButton.LeftButton and self.drawing_enabled and self._qimage is not None:
            self._t0 = time.perf_counter()
            pos = event.position()
            self._live = [(*self.to_image(pos.x(), pos.y()), 0.0)]
            event.accept()
            return
        super().mousePressEvent(event)

    def mouseMoveEvent(self, event) -> None:  # noqa: N802
        if self._live is not None:
            pos = event.position()
            x, y = self.to_image(pos.x(), pos.y())
            if (x, y) != self._live[-1][:2]:
                self._live.append((x, y, time.perf_counter() - self._t0))
                self.update()
            event.accept()
            return
        super().mouseMoveEvent(event)

    def mouseReleaseEvent(self, event) -> None:  # noqa: N802
        if self._live is not None and event.button() == Qt.MouseButton.LeftButton:
            pos = event.position()
            x, y = self.to_image(pos.x(), pos.y())
            if (x, y) != self._live[-1][:2]:
                self._live.append((x, y, time.perf_counter() - self._t0))
            live, self._live = np.array(self._live), None
            self.update()
            self.strokeDrawn.emit(live[:, :2].copy(), live[:, 2].copy())
            event.accept()
            return
        super().mouseReleaseEvent(event)


class FrameView(ImageView):
    """The video frame with landmarks, strokes (coloured by group), residual vectors and anchor tracks.

    The wireframe is drawn into the image itself (:mod:`workbench.gui.frames`): thousands of edges
    are cheaper for OpenCV than for QPainter.
    """

    def __init__(self, parent=None):
        super().__init__(parent)
        self.landmarks: np.ndarray | None = None
        self.residual: tuple | None = None  # (fitted (68, 2), detected (68, 2))
        self.residual_gain = 4.0
        self.strokes: list = []  # [(points (n, 2), group index or None, tooltip)]
        self.tracks: list = []  # [(k, 2) positions], anchor flow tracks
        self.show_landmarks = True
        self.show_strokes = True
        self.show_residuals = False
        self.show_tracks = False
        self.banner = ""

    def paint_overlays(self, p: QPainter) -> None:
        if self.show_tracks:
            p.setPen(self._pen(QColor(*ANCHOR_RGB), 1.5))
            for tr in self.tracks:
                if len(tr) > 1:
                    p.drawPath(_path(tr))
                if len(tr):
                    p.drawEllipse(QPointF(*tr[-1]), 2.5, 2.5)
        if self.show_residuals and self.residual is not None:
            fitted, detected = self.residual
            ok = np.all(np.isfinite(fitted), axis=1) & np.all(np.isfinite(detected), axis=1)
            p.setPen(self._pen(QColor(*RESIDUAL_RGB), 1.5))
            for a, b in zip(fitted[ok], detected[ok]):
                tip = a + self.residual_gain * (b - a)
                p.drawLine(QPointF(*a), QPointF(*tip))
        if self.show_landmarks and self.landmarks is not None:
            p.setPen(Qt.PenStyle.NoPen)
            p.setBrush(QColor(*LANDMARK_RGB))
            ox, oy, s = self.image_rect()
            r = 2.5 / max(s, 1e-6)
            for x, y in self.landmarks[np.all(np.isfinite(self.landmarks), axis=1)]:
                p.drawEllipse(QPointF(x, y), r, r)
            p.setBrush(Qt.BrushStyle.NoBrush)
        if self.show_strokes:
            for pts, group, _ in self.strokes:
                if len(pts) > 1 and np.all(np.isfinite(pts)):
                    p.setPen(self._pen(group_colour(group), 2.5, dashed=group is None))
                    p.drawPath(_path(pts))
        if self.banner:
            p.resetTransform()
            p.setPen(QColor(255, 230, 120))
            p.drawText(8, 18, self.banner)

    def stroke_at(self, x: float, y: float, radius_px: float = 8.0) -> int | None:
        """The stroke nearest widget position (x, y) within ``radius_px`` screen pixels, or None."""
        best, best_d = None, radius_px
        q = np.array([x, y])
        for k, (pts, _, _) in enumerate(self.strokes):
            if len(pts) < 1 or not np.all(np.isfinite(pts)):
                continue
            w = self.to_widget(pts)
            if len(w) == 1:
                d = np.linalg.norm(w[0] - q)
            else:
                a, b = w[:-1], w[1:]
                ab = b - a
                t = np.clip(((q - a) * ab).sum(1) / np.maximum((ab**2).sum(1), 1e-12), 0, 1)
                d = np.linalg.norm(a + t[:, None] * ab - q, axis=1).min()
            if d <= best_d:
                best, best_d = k, d
        return best

    def tooltip_at(self, x: float, y: float) -> str:
        """The hover text at widget position (x, y): the stroke's group, or why it was rejected."""
        k = self.stroke_at(x, y)
        return "" if k is None else self.strokes[k][2]

    def event(self, event) -> bool:
        if event.type() == QEvent.Type.ToolTip:
            text = self.tooltip_at(event.pos().x(), event.pos().y())
            if text:
                QToolTip.showText(event.globalPos(), text, self)
            else:
                QToolTip.hideText()
                event.ignore()
            return True
        return super().event(event)


class ContourView(ImageView):
    """The contour lines of the middle view's mesh and camera, and the refinement tools.

    The lines are drawn by :func:`workbench.contours.contourmap.render_image` at the widget's own
    size, so a widget pixel is a contour-map pixel (the refinement's erase brush and redrawn stroke
    are in those pixels).

    ``tool`` is None (look only), "erase" (the mouse brushes over a line; ``eraseDrawn`` is
    emitted) or "redraw" (the mouse draws the new line; ``redrawDrawn``).
    """

    eraseDrawn = Signal(object)
    redrawDrawn = Signal(object)

    def __init__(self, parent=None):
        super().__init__(parent, background=(255, 255, 255))
        self.lines: list = []
        self.camera = None
        self.kinds = {"silhouette", "occluding", "suggestive", "boundary", "feature"}
        self.tool: str | None = None
        self.erase_stroke: np.ndarray | None = None
        self.selected: np.ndarray | None = None  # (k, 2) the erased run
        self.redraw_stroke: np.ndarray | None = None
        self.brush_px = 14.0
        self.drawing_enabled = False
        self.strokeDrawn.connect(self._on_stroke)

    def set_tool(self, tool: str | None) -> None:
        self.tool = tool
        self.drawing_enabled = tool is not None
        self.pen_colour = QColor(220, 40, 40) if tool == "erase" else QColor(20, 160, 60)
        self.update()

    def clear_refinement(self) -> None:
        self.erase_stroke = self.selected = self.redraw_stroke = None
        self.update()

    def set_lines(self, lines: list, camera) -> None:
        """Show ``lines`` extracted with ``camera`` (whose image size is this widget's)."""
        from workbench.contours.contourmap import render_image

        self.lines, self.camera = list(lines), camera
        shown = [ln for ln in self.lines if ln.kind in self.kinds]
        self.set_image(render_image(shown, camera.width, camera.height), bgr=False)

    def set_kinds(self, kinds) -> None:
        self.kinds = set(kinds)
        if self.camera is not None:
            self.set_lines(self.lines, self.camera)

    def paint_overlays(self, p: QPainter) -> None:
        if self.erase_stroke is not None and len(self.erase_stroke) > 1:
            pen = self._pen(QColor(220, 40, 40, 70), self.brush_px)
            pen.setCosmetic(False)
            p.setPen(pen)
            p.drawPath(_path(self.erase_stroke))
        if self.selected is not None:
            p.setPen(self._pen(QColor(255, 140, 0), 3.0))
            p.drawPath(_path(self.selected))
        if self.redraw_stroke is not None:
            p.setPen(self._pen(QColor(20, 160, 60), 2.5))
            p.drawPath(_path(self.redraw_stroke))

    def _on_stroke(self, points, times) -> None:
        if self.tool == "erase":
            self.erase_stroke, self.selected, self.redraw_stroke = points, None, None
            self.eraseDrawn.emit(points)
        elif self.tool == "redraw":
            self.redraw_stroke = points
            self.redrawDrawn.emit(points)
        self.update()


class MeshView(QWidget):
    """The fitted mesh in model space (orbit, zoom), original, edited, or both with a displacement map.

    Signals
    -------
    cameraChanged()
        The camera moved (emitted at most every 100 ms while orbiting).
    """

    cameraChanged = Signal()
    SKIN = (0.86, 0.74, 0.66)
    GREY = (0.75, 0.75, 0.78)

    def __init__(self, parent=None):
        super().__init__(parent)
        from pyvistaqt import QtInteractor

        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        # auto_update=False: the window renders when something changed, not on a timer
        self.plotter = QtInteractor(self, auto_update=False, multi_samples=1)
        self.plotter.set_background("white")
        lay.addWidget(self.plotter)
        self.setMinimumSize(240, 240)
        self.mode = "edited"
        self.show_landmarks = True
        self.surface = None
        self._throttle = QTimer(self)
        self._throttle.setSingleShot(True)
        self._throttle.setInterval(100)
        self._throttle.timeout.connect(self.cameraChanged.emit)
        self._last_pose = None

    def build(self, V: np.ndarray, F: np.ndarray) -> None:
        """Make the actors once for a mesh of this topology (frames and edits then update in place)."""
        import pyvista as pv
        from vtkmodules.vtkFiltersCore import vtkPolyDataNormals

        p = self.plotter
        p.clear()
        p.enable_lightkit()  # clear() removes the lights too
        faces = np.column_stack([np.full(len(F), 3), F]).ravel()
        self.surface = pv.PolyData(np.asarray(V, float).copy(), faces)
        self.surface.point_data["displacement mm"] = np.zeros(len(V))
        self.surface.set_active_scalars("displacement mm")
        # Smooth normals are recomputed from the same PolyData on each render, so point updates
        # show shaded correctly (add_mesh(smooth_shading=True) would shade a copy).
        self._normals = vtkPolyDataNormals()
        self._normals.SetInputData(self.surface)
        self._normals.SplittingOff()
        self.surface_actor = p.add_mesh(self._normals, scalars="displacement mm", cmap="inferno", clim=(0, 1),
                                        show_scalar_bar=True, name="surface",
                                        scalar_bar_args={"title": "mm", "vertical": True,
                                                         "position_x": 0.85, "position_y": 0.1, "height": 0.6,
                                                         "width": 0.08})
        self.scalar_bar = p.scalar_bars["mm"]
        self.original = pv.PolyData(np.asarray(V, float).copy(), faces)
        self.original_actor = p.add_mesh(self.original, style="wireframe", color=(0.55, 0.65, 0.95),
                                         line_width=1, name="original")
        self.lm = pv.PolyData(np.zeros((1, 3)))
        self.lm_actor = p.add_mesh(self.lm, color=(0.9, 0.1, 0.1), point_size=7, render_points_as_spheres=True,
                                   name="landmarks")
        self.info = p.add_text("", position=(8, 8), font_size=9, color="black", name="info")
        p.view_xy()
        p.camera.AddObserver("ModifiedEvent", self._on_camera_modified)

    def update_mesh(self, V: np.ndarray, V_edit: np.ndarray | None, landmarks: np.ndarray | None,
                    text: str = "") -> None:
        """Show one frame: ``V`` the original mesh, ``V_edit`` the edited one (None: no edit yet).

        Overwrites the actors' point arrays; the scene is not rebuilt.
        """
        mode = self.mode if V_edit is not None else "original"
        shown = V if mode == "original" else V_edit
        self.surface.points[:] = shown
        disp = np.zeros(len(V)) if V_edit is None else np.linalg.norm(V_edit - V, axis=1)
        self.surface.point_data["displacement mm"][:] = disp
        self.surface.Modified()
        mapper = self.surface_actor.GetMapper()
        heat = mode == "both"
        mapper.SetScalarVisibility(heat)
        if heat:
            mapper.SetScalarRange(0.0, max(float(disp.max()), 1e-3))
        self.scalar_bar.SetVisibility(heat)
        self.surface_actor.GetProperty().SetColor(*(self.SKIN if mode == "edited" else self.GREY))
        self.original.points[:] = V
        self.original.Modified()
        self.original_actor.SetVisibility(heat)
        if landmarks is not None and len(landmarks) and self.show_landmarks:
            if len(landmarks) != self.lm.n_points:
                import pyvista as pv

                self.lm = pv.PolyData(np.asarray(landmarks, float))
                self.lm_actor = self.plotter.add_mesh(self.lm, color=(0.9, 0.1, 0.1), point_size=7,
                                                      render_points_as_spheres=True, name="landmarks",
                                                      reset_camera=False)
            else:
                self.lm.points[:] = landmarks
                self.lm.Modified()
            self.lm_actor.SetVisibility(True)
        else:
            self.lm_actor.SetVisibility(False)
        self.info.SetInput(text)
        self.plotter.render()

    def displayed_points(self) -> np.ndarray:
        """The surface's current vertex positions (what the view shows)."""
        return np.array(self.surface.points)

    # -- camera ------------------------------------------------------------------------------------

    def camera_pose(self) -> dict:
        c = self.plotter.camera
        return {"position": list(map(float, c.GetPosition())), "focal_point": list(map(float, c.GetFocalPoint())),
                "up": list(map(float, c.GetViewUp())), "view_angle": float(c.GetViewAngle()),
                "parallel": bool(c.GetParallelProjection()), "parallel_scale": float(c.GetParallelScale())}

    def set_camera_pose(self, pose: dict) -> None:
        c = self.plotter.camera
        c.SetPosition(*pose["position"])
        c.SetFocalPoint(*pose["focal_point"])
        c.SetViewUp(*pose["up"])
        c.SetViewAngle(pose.get("view_angle", 30.0))
        c.SetParallelProjection(bool(pose.get("parallel", False)))
        c.SetParallelScale(pose.get("parallel_scale", 1.0))
        self.plotter.renderer.ResetCameraClippingRange()
        self.plotter.render()

    def _on_camera_modified(self, *_):
        # VTK modifies the camera on every render (clipping range): only a pose change counts.
        pose = self.camera_pose()
        if pose != self._last_pose:
            self._last_pose = pose
            if not self._throttle.isActive():
                self._throttle.start()

    def contour_camera(self, width: int, height: int):
        """The library :class:`~workbench.core.camera.Camera` of this view's camera for a w x h image."""
        return vtk_to_camera(self.camera_pose(), width, height)


def vtk_to_camera(pose: dict, width: int, height: int):
    """A VTK camera pose (position, focal point, view up, vertical view angle) as the library's Camera.

    VTK looks along ``d = focal - position`` with ``up`` up the screen, so screen right is ``d x up``;
    the library's camera has x right, y down, z forward: ``R = [right; -up; d]``, ``t = -R position``.
    """
    from workbench.core.camera import Camera

    pos = np.asarray(pose["position"], float)
    d = np.asarray(pose["focal_point"], float) - pos
    d /= np.linalg.norm(d)
    up = np.asarray(pose["up"], float)
    up = up - (up @ d) * d
    up /= np.linalg.norm(up)
    R = np.vstack([np.cross(d, up), -up, d])
    t = -R @ pos
    if pose.get("parallel"):
        return Camera(R=R, t=t, width=width, height=height, scale=(height / 2.0) / pose["parallel_scale"])
    f = (height / 2.0) / np.tan(np.radians(pose["view_angle"]) / 2.0)
    return Camera(R=R, t=t, width=width, height=height, f=f)
