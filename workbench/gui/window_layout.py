"""The window's widgets and their layout: the three view panels, the timeline, the workflow buttons, the status bar.

:class:`WindowLayout` is a part of :class:`~workbench.gui.app.MainWindow`
(a mixin: its methods run on the window, whose slots the widgets connect
to). The parameter panel is built by the window itself
(``MainWindow._params_panel``) and the refinement bar under the contour
view by :class:`~workbench.gui.window_contours.WindowContours`.
"""

from __future__ import annotations

from qtpy.QtCore import Qt
from qtpy.QtWidgets import (QCheckBox, QComboBox, QFrame, QGridLayout, QGroupBox, QHBoxLayout, QLabel,
                            QProgressBar, QPushButton, QSlider, QSplitter, QVBoxLayout, QWidget)

from workbench.gui.timeline import ConfidenceStrip
from workbench.gui.views import ContourView, FrameView, MeshView


class WindowLayout:
    """Builds the window's widgets (called once, from ``MainWindow.__init__``)."""

    def _header(self, title: str, *widgets) -> QWidget:
        w = QWidget()
        lay = QHBoxLayout(w)
        lay.setContentsMargins(2, 0, 2, 0)
        label = QLabel(f"<b>{title}</b>")
        lay.addWidget(label)
        lay.addStretch(1)
        for x in widgets:
            lay.addWidget(x)
        return w

    def _check(self, text: str, checked: bool, slot, tip: str = "") -> QCheckBox:
        c = QCheckBox(text)
        c.setChecked(checked)
        c.setToolTip(tip)
        c.toggled.connect(slot)
        return c

    def _build_ui(self) -> None:
        central = QWidget()
        outer = QVBoxLayout(central)
        outer.setContentsMargins(4, 4, 4, 4)
        self.setCentralWidget(central)
        outer.addWidget(self._views_row(), 1)
        outer.addLayout(self._timeline_row())
        outer.addLayout(self._workflow_row())
        self._build_status_bar()
        self.resize(1500, 820)

    def _views_row(self) -> QSplitter:
        """The frame, mesh and contour views side by side, each under its header of toggles."""
        # app.py keeps these lists (it imports this module, so they are read when the window is built)
        from workbench.gui.app import CONTOUR_KINDS, MESH_MODES

        self.frame_view = FrameView()
        self.frame_view.strokeDrawn.connect(self._stroke_drawn)
        self.frame_view.resized.connect(lambda: self._mark("frame"))  # the preview is made at the view's size
        self.chk_landmarks = self._check("Landmarks", True, self._overlay_toggled, "detected landmarks (L)")
        self.chk_wireframe = self._check("Wireframe", True, self._overlay_toggled, "fitted mesh wireframe (W)")
        self.chk_strokes = self._check("Strokes", True, self._overlay_toggled, "strokes, coloured by group (S)")
        self.chk_edit = self._check("Edit", True, self._overlay_toggled,
                                    "show the edited frame, rendered on the fly (E)")
        left = self._panel(self._header("Frame", self.chk_landmarks, self.chk_wireframe, self.chk_strokes,
                                        self.chk_edit), self.frame_view)

        self.mesh_view = MeshView()
        self.mesh_view.cameraChanged.connect(self._schedule_contours)
        self.cmb_mesh = QComboBox()
        self.cmb_mesh.addItems(MESH_MODES)
        self.cmb_mesh.setCurrentText("edited")
        self.cmb_mesh.setToolTip("original, edited, or both with a displacement-magnitude colour map (1, 2, 3)")
        self.cmb_mesh.currentTextChanged.connect(self._mesh_mode_changed)
        self.chk_expr = self._check("Expression", True, self._mesh_toggled,
                                    "the frame's expression (off: the neutral identity) (X)")
        self.chk_mesh_lm = self._check("Landmarks", True, self._mesh_toggled, "landmark vertices as points")
        middle = self._panel(self._header("Mesh", self.cmb_mesh, self.chk_expr, self.chk_mesh_lm), self.mesh_view)

        self.contour_view = ContourView()
        self.contour_view.eraseDrawn.connect(self._erase_drawn)
        self.contour_view.resized.connect(self._schedule_contours)
        self.contour_view.redrawDrawn.connect(lambda pts: self._update_enabled())
        self.kind_checks = {}
        for k in CONTOUR_KINDS:
            self.kind_checks[k] = self._check(k[:4], True, self._kinds_toggled, f"{k} lines")
        right = self._panel(self._header("Contours", *self.kind_checks.values()), self.contour_view,
                            self._refine_bar())

        self.splitter = QSplitter(Qt.Orientation.Horizontal)
        for w in (left, middle, right):
            self.splitter.addWidget(w)
        self.splitter.setSizes([1, 1, 1])
        return self.splitter

    def _timeline_row(self) -> QHBoxLayout:
        """Play, the frame slider over the confidence strip, the frame's label."""
        tl = QHBoxLayout()
        self.btn_play = QPushButton("Play")
        self.btn_play.setCheckable(True)
        self.btn_play.setToolTip("play / pause at the video's fps (Space)")
        self.btn_play.toggled.connect(self._play_toggled)
        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setMinimum(0)
        self.slider.valueChanged.connect(self.set_frame)
        self.confidence_strip = ConfidenceStrip()
        self.confidence_strip.frameClicked.connect(self.set_frame)
        track = QVBoxLayout()
        track.setSpacing(1)
        track.addWidget(self.slider)
        track.addWidget(self.confidence_strip)
        self.lbl_frame = QLabel("-")
        self.lbl_frame.setMinimumWidth(260)
        tl.addWidget(self.btn_play)
        tl.addLayout(track, 1)
        tl.addWidget(self.lbl_frame)
        return tl

    def _workflow_row(self) -> QHBoxLayout:
        """The workflow buttons, then the stage parameters."""
        bottom = QHBoxLayout()
        flow = QGroupBox("Workflow")
        g = QGridLayout(flow)
        self.btn_open = self._button("Open...", self.open_dialog, "open a video or a project (Ctrl+O)")
        self.btn_fit = self._button("Fit", self.start_fit, "fit the face model to every frame (worker thread)")
        self.btn_frontal = self._button("Most frontal frame", self.goto_frontal, "jump to the most frontal frame (F)")
        self.btn_clear = self._button("Clear strokes", self.clear_strokes, "remove the strokes (undoable)")
        self.btn_apply = self._button("Apply", self.apply, "transfer the sketch to the identity (Ctrl+Return)")
        self.btn_render = self._button("Render video...", self.render_dialog, "render the edited video (worker)")
        self.btn_result = self._button("Open result", self.open_result, "open the rendered video")
        self.btn_undo = self._button("Undo", self.undo, "undo (Ctrl+Z)")
        self.btn_redo = self._button("Redo", self.redo, "redo (Ctrl+Shift+Z)")
        for i, b in enumerate((self.btn_open, self.btn_fit, self.btn_frontal, self.btn_clear, self.btn_apply,
                               self.btn_undo, self.btn_redo, self.btn_render, self.btn_result)):
            g.addWidget(b, i // 5, i % 5)
        bottom.addWidget(flow)
        bottom.addWidget(self._params_panel(), 1)
        return bottom

    def _build_status_bar(self) -> None:
        """The status bar's permanent widgets: the running job's progress, its cancel button."""
        self.progress = QProgressBar()
        self.progress.setMaximumWidth(260)
        self.progress.setVisible(False)
        self.btn_cancel = QPushButton("Cancel")
        self.btn_cancel.setVisible(False)
        self.btn_cancel.clicked.connect(self.cancel_jobs)
        self.statusBar().addPermanentWidget(self.progress)
        self.statusBar().addPermanentWidget(self.btn_cancel)

    @staticmethod
    def _panel(header: QWidget, view: QWidget, footer: QWidget | None = None) -> QWidget:
        w = QFrame()
        w.setFrameShape(QFrame.Shape.StyledPanel)
        lay = QVBoxLayout(w)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.addWidget(header)
        lay.addWidget(view, 1)
        if footer is not None:
            lay.addWidget(footer)
        return w

    def _button(self, text, slot, tip="") -> QPushButton:
        b = QPushButton(text)
        b.setToolTip(tip)
        b.clicked.connect(slot)
        return b
