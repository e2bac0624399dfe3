"""The workbench window: video frame, 3D fitted mesh and contour lines side by side.

Layout: left the frame (:class:`~workbench.gui.views.FrameView`), middle the
mesh (:class:`~workbench.gui.views.MeshView`), right the contour lines of the
middle view's mesh from its camera (:class:`~workbench.gui.views.ContourView`);
below them the timeline, the workflow buttons and the stage parameters, and
the status bar with a progress bar and a cancel button for the running job.

:class:`MainWindow` keeps the widgets, their signals and the drawing of the
frame and mesh views; it asks the Qt-free objects of
:mod:`workbench.gui.controller` what to do (the speculative transfer, the
contour-request coalescing, the playback clock, the refresh schedule). Its
other parts are mixins, one module each: the widgets' layout
(:mod:`~workbench.gui.window_layout`), the menus
(:mod:`~workbench.gui.window_menus`), the worker jobs
(:mod:`~workbench.gui.window_jobs`), the files
(:mod:`~workbench.gui.window_files`) and the contour view with its
refinement tools (:mod:`~workbench.gui.window_contours`).

Threads: fitting, transfer, refinement, the mean isomap, contour extraction
and video rendering run in :mod:`workbench.gui.workers` jobs (library code
only, :mod:`workbench.gui.job_functions`); everything that touches Qt or VTK
happens on the GUI thread. A frame change only marks the window dirty: one
zero-delay timer then updates the views once, so a fast slider drag shows
the latest frame instead of queueing every one it passed.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from qtpy.QtCore import Qt, QTimer, Signal
from qtpy.QtWidgets import (QApplication, QComboBox, QDoubleSpinBox, QFileDialog, QGridLayout, QGroupBox, QLabel,
                            QMainWindow, QMessageBox, QWidget)

from workbench import plugins
from workbench.core.errors import WorkbenchError
from workbench.gui import project as proj
from workbench.gui.controller import ContourRequests, PlaybackClock, RefreshSchedule, SpeculativeTransfer
from workbench.gui.frames import FrameComposer
from workbench.gui.window_contours import WindowContours
from workbench.gui.window_files import WindowFiles
from workbench.gui.window_jobs import WindowJobs
from workbench.gui.window_layout import WindowLayout
from workbench.gui.window_menus import WindowMenus
from workbench.gui.workers import Job, JobRunner

CONTOUR_KINDS = ("silhouette", "occluding", "suggestive", "boundary", "feature")
MESH_MODES = ("original", "edited", "both")
#: While the frame changes fast (playing, dragging), the mesh view renders at most this often: its
#: software-OpenGL render would otherwise halve the frame view's rate on a small machine.
MESH_INTERVAL_S = 0.1
VIDEO_FILTER = "Videos and projects (*.mp4 *.avi *.mov *.mkv *.webm *.wbproj *.png *.jpg);;All files (*)"


class MainWindow(WindowLayout, WindowMenus, WindowJobs, WindowFiles, WindowContours, QMainWindow):
    """The workbench window (see the module docstring). ``open_path`` loads a video or a project."""

    sessionChanged = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setWindowTitle("workbench")
        self.session: proj.Session | None = None
        self.composer: FrameComposer | None = None
        self.jobs = JobRunner(self)
        self.jobs.changed.connect(self._jobs_changed)
        self.last_error = ""
        self.force = False  # open a Performance with other footage (a warning), as render --force
        self._face_picker = None  # the open "choose the face" dialog, if any
        self._error_box: QMessageBox | None = None
        self._features = None
        self._contour_source = None  # ("edited" | "original", with expression?) of the shown lines
        self._erase = None  # (erase region, selected run points)
        # The decisions (workbench.gui.controller); the timers below only wake them up.
        self.refresh_schedule = RefreshSchedule(MESH_INTERVAL_S)
        self.playback = PlaybackClock()
        self.contour_requests = ContourRequests(lambda: self.jobs.running("contours") is not None)
        self.transfer = SpeculativeTransfer(session=lambda: self.session, start=self._start_transfer,
                                            running=lambda: self.jobs.running("transfer") is not None,
                                            commit=self._apply_done, error=self.show_error, status=self.status)
        self._refresh_timer = QTimer(self)
        self._refresh_timer.setSingleShot(True)
        self._refresh_timer.setInterval(0)
        self._refresh_timer.timeout.connect(self._refresh)
        self._mesh_timer = QTimer(self)
        self._mesh_timer.setSingleShot(True)
        self._mesh_timer.timeout.connect(self._refresh)
        self._play_timer = QTimer(self)
        self._play_timer.timeout.connect(self._play_step)
        self._contour_timer = QTimer(self)  # contours wait until the mesh stops changing for a moment
        self._contour_timer.setSingleShot(True)
        self._contour_timer.setInterval(150)
        self._contour_timer.timeout.connect(self._request_contours)
        self.teaching = None
        self.frame_rendered = False  # whether the frame view shows the edit rendered into the frame
        self.contour_ms = float("nan")  # time of the last contour extraction
        self._build_ui()
        self._build_menus()
        self._update_enabled()

    # ---------------------------------------------------------------------------------------------------
    # the parameter panel (the other widgets: window_layout.py)

    def _params_panel(self) -> QWidget:
        box = QGroupBox("Parameters")
        grid = QGridLayout(box)
        d = proj.Parameters()
        self.param_widgets = {}

        def register(name, widget, changed, tip):
            widget.setToolTip(tip)
            changed.connect(self._params_changed)
            self.param_widgets[name] = widget
            return widget

        def spin(name, lo, hi, step, decimals, tip):
            s = QDoubleSpinBox()
            s.setRange(lo, hi)
            s.setSingleStep(step)
            s.setDecimals(decimals)
            s.setValue(getattr(d, name))
            return register(name, s, s.valueChanged, tip)

        def combo(name, items, tip):
            c = QComboBox()
            c.addItems(items)
            c.setCurrentText(getattr(d, name))
            return register(name, c, c.currentTextChanged, tip)

        rows = [
            ("sigma", spin("sigma", 0.01, 1.0, 0.01, 3, "sketch: emission width, face units (docs/sketch.md)")),
            ("shape w", spin("shape_weight", 0.0, 5.0, 0.01, 3, "sketch: eq. 7 shape-prior weight")),
            ("matcher", combo("matcher", plugins.names("workbench.sketch_matchers"),
                              "sketch-matcher plugin (docs/plugins.md)")),
            ("method", combo("method", plugins.names("workbench.transfer_solvers"),
                             "transfer-solver plugin (docs/transfer.md)")),
            ("w_s", spin("ws", 0.0, 100.0, 0.1, 3, "transfer: smoothness weight")),
            ("w_r", spin("wr", 0.0, 100.0, 0.05, 3, "transfer: identity weight")),
            ("w_l", spin("wl", 0.0, 100.0, 0.1, 3, "transfer: landmark weight")),
            ("jaw mm", spin("jaw_release", 0.0, 200.0, 1.0, 1, "transfer: boundary released around an edited jaw")),
            ("mode", combo("mode", ["direct", "isomap"], "render mode (docs/render.md)")),
            ("background", combo("background", ["warp", "none"], "background warp of the rendered video")),
            ("brush px", spin("brush_px", 2.0, 80.0, 1.0, 0, "refinement: erase brush width")),
        ]
        for i, (label, w) in enumerate(rows):
            grid.addWidget(QLabel(label), i // 4, 2 * (i % 4))
            grid.addWidget(w, i // 4, 2 * (i % 4) + 1)
        return box

    # ---------------------------------------------------------------------------------------------------
    # opening

    def open_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open a video or a project", "", VIDEO_FILTER)
        if path:
            self.open_path(path)

    def open_path(self, path) -> bool:
        """Open a project (``.wbproj``) or a video; a video without a Performance beside it is fitted first."""
        path = Path(path)
        try:
            if path.suffix == proj.PROJECT_SUFFIX:
                self.set_session(proj.open_project(path, force=self.force))
                self.status(f"opened {path}")
                return True
            from workbench.video.io import open_frames

            open_frames(path)  # a video that does not open fails here, with the library's message
            perf_path = proj.find_performance(path)
            if perf_path is None:
                self.start_fit(video=path)
                return True
            from workbench.fitting.performance import load_performance

            self.set_session(proj.Session(path, load_performance(perf_path), perf_path, force=self.force))
            self.status(f"opened {path} with {perf_path}")
            return True
        except WorkbenchError as exc:
            self.show_error("Cannot open", str(exc))
            return False

    def set_session(self, session: proj.Session) -> None:
        """Show a session: build the mesh actors once, set the timeline, parameters and view settings."""
        self.stop()
        if self.composer is not None:
            self.composer.cache.close()
        old = self.jobs.running("prefetch")
        if old is not None:
            old.cancel()
        self.session = session
        self.composer = FrameComposer(session)
        self._prefetch()
        self._features = None
        self.contour_requests.reset()
        self.transfer.reset()
        perf = session.perf
        self.playback.load(perf.n_frames, session.fps)
        self.mesh_view.build(perf.identity_vertices, perf.triangles)
        self._set_params_widgets(session.params)
        self._apply_view_settings(session.view)
        self.slider.blockSignals(True)
        self.slider.setMaximum(perf.n_frames - 1)
        self.slider.setValue(session.frame)
        self.slider.blockSignals(False)
        self.confidence_strip.set_performance(perf)
        self.confidence_strip.set_frame(session.frame)
        self.setWindowTitle(f"workbench - {session.project_path or session.video}")
        self._ensure_mean_isomap()
        self.contour_view.clear_refinement()
        self._mark("all")
        self.sessionChanged.emit()

    def _set_params_widgets(self, params: proj.Parameters) -> None:
        for name, w in self.param_widgets.items():
            w.blockSignals(True)
            v = getattr(params, name)
            if isinstance(w, QComboBox):
                w.setCurrentText(v)
            else:
                w.setValue(v)
            w.blockSignals(False)

    def _apply_view_settings(self, view: dict) -> None:
        ov = view.get("overlays", {})
        for key, chk in (("landmarks", self.chk_landmarks), ("wireframe", self.chk_wireframe),
                         ("strokes", self.chk_strokes), ("edit", self.chk_edit), ("expression", self.chk_expr),
                         ("mesh_landmarks", self.chk_mesh_lm)):
            chk.blockSignals(True)
            chk.setChecked(bool(ov.get(key, chk.isChecked())))
            chk.blockSignals(False)
        kinds = view.get("contour_kinds")
        for k, chk in self.kind_checks.items():
            chk.blockSignals(True)
            chk.setChecked(kinds is None or k in kinds)
            chk.blockSignals(False)
        self.contour_view.kinds = {k for k, c in self.kind_checks.items() if c.isChecked()}
        self.cmb_mesh.blockSignals(True)
        self.cmb_mesh.setCurrentText(view.get("mesh_mode", self.cmb_mesh.currentText()))
        self.cmb_mesh.blockSignals(False)
        self._sync_view_flags()
        if "camera" in view:
            self.mesh_view.set_camera_pose(view["camera"])

    def view_settings(self) -> dict:
        """The view settings a project file keeps (overlays, mesh mode, contour kinds, mesh camera)."""
        return {"overlays": {"landmarks": self.chk_landmarks.isChecked(), "wireframe": self.chk_wireframe.isChecked(),
                             "strokes": self.chk_strokes.isChecked(), "edit": self.chk_edit.isChecked(),
                             "expression": self.chk_expr.isChecked(), "mesh_landmarks": self.chk_mesh_lm.isChecked()},
                "mesh_mode": self.cmb_mesh.currentText(),
                "contour_kinds": sorted(k for k, c in self.kind_checks.items() if c.isChecked()),
                "camera": self.mesh_view.camera_pose()}

    # ---------------------------------------------------------------------------------------------------
    # frames and the timeline (which frame when: controller.PlaybackClock)

    def set_frame(self, t: int) -> None:
        s = self.session
        if s is None:
            return
        t = self.playback.clip(t)
        if self.slider.value() != t:
            self.slider.setValue(t)  # comes back here through valueChanged
            return
        s.frame = t
        self.confidence_strip.set_frame(t)
        self._mark("frame", "mesh")

    def step(self, k: int) -> None:
        """Go ``k`` frames forwards (backwards if negative), stopping at the ends."""
        if self.session is not None:
            self.set_frame(self.playback.step(self.session.frame, k))

    def goto_frontal(self) -> None:
        if self.session is not None:
            self.set_frame(proj.most_frontal_frame(self.session.perf))

    def _play_toggled(self, on: bool) -> None:
        if on and self.session is not None:
            self.playback.play(self.session.frame)
            self._play_timer.start(self.playback.tick_ms)
            self.btn_play.setText("Pause")
        else:
            self.playback.pause()
            self._play_timer.stop()
            self.btn_play.setText("Play")

    def stop(self) -> None:
        self.btn_play.setChecked(False)

    def _play_step(self) -> None:
        t = self.playback.frame_due()
        if t is not None:
            self.set_frame(t)

    # ---------------------------------------------------------------------------------------------------
    # refresh (coalesced: controller.RefreshSchedule)

    def _mark(self, *what) -> None:
        self.refresh_schedule.mark(*what)
        if not self._refresh_timer.isActive():
            self._refresh_timer.start()

    def refresh_now(self) -> None:
        """Update every dirty view at once (tests and screenshots call it instead of waiting)."""
        self._refresh_timer.stop()
        self._mesh_timer.stop()
        self._refresh(force=True)

    def _refresh(self, force: bool = False) -> None:
        s = self.session
        if s is None:
            return
        dirty = self.refresh_schedule.take()
        t = s.frame
        if "strokes" in dirty:
            self._update_strokes()
            self.transfer.speculate()
        if "frame" in dirty or "strokes" in dirty:
            self._update_frame_view(t)
        if "mesh" in dirty:
            wait_ms = self.refresh_schedule.mesh_wait_ms(force)
            if wait_ms is not None:
                self._mesh_timer.start(wait_ms)
            else:
                self._update_mesh_view(t)
                self.refresh_schedule.mesh_shown()
        self.lbl_frame.setText(f"frame {t} / {s.perf.n_frames - 1}   fit: {s.frame_status(t)}")
        self._update_enabled()

    def _update_frame_view(self, t: int) -> None:
        s, fv = self.session, self.frame_view
        ratio = fv.devicePixelRatioF()
        scale = self.composer.display_scale(int(fv.width() * ratio), int(fv.height() * ratio))
        try:
            img, rendered = self.composer.compose(t, edited=self.chk_edit.isChecked(),
                                                  wireframe=self.chk_wireframe.isChecked(), scale=scale)
        except WorkbenchError as exc:
            self.status(str(exc))
            return
        fv.set_image(img, size=(s.source.width, s.source.height))
        fv.landmarks = s.perf.landmarks[t] if s.perf.valid[t] else None
        fv.residual = (s.perf.fitted_landmarks[t], s.perf.landmarks[t]) if s.perf.valid[t] else None
        on_sketch = t == s.sketch.frame
        fv.strokes = self._stroke_items() if on_sketch else []
        notes = []
        if s.edit is not None and self.chk_edit.isChecked():
            notes.append("edit rendered" if rendered else
                         ("computing the mean isomap..." if s.mean_isomap is None else "edit: no fit here"))
        if s.sketch.strokes and not on_sketch:
            notes.append(f"strokes on frame {s.sketch.frame}")
        fv.banner = "   ".join(notes)
        self.frame_rendered = rendered

    def _stroke_items(self) -> list:
        s = self.session
        out = []
        gi = {n: i for i, n in enumerate(s.groups.names)}
        matches = s.mapping.matches if s.mapping is not None else [None] * len(s.sketch.strokes)
        for k, (stroke, (group, reason), m) in enumerate(zip(s.sketch.strokes, s.stroke_labels(), matches)):
            if group is None:
                tip = f"stroke {k}: rejected - {reason}"
            else:
                tip = f"stroke {k}: {group} (d = {m.distance:.3f}, P = {m.probability:.3f})"
            out.append((stroke.points, gi.get(group), tip))
        return out

    def _update_strokes(self) -> None:
        s = self.session
        labels = s.stroke_labels()
        if labels:
            last, reason = labels[-1]
            self.status(f"{len(labels)} stroke(s); the last one: " + (last or f"rejected ({reason})"))

    def meshes(self, t: int | None = None) -> tuple:
        """(original V, edited V or None) in model space as the mesh view shows them for frame t."""
        s = self.session
        t = s.frame if t is None else t
        expr = self.chk_expr.isChecked()
        V = s.perf.vertices(t) if expr else s.perf.identity_vertices
        if s.edit is None:
            return V, None
        I_hat, B = s.edit.edited_identity_vertices, s.edit.edited_expression_basis
        return V, (s.perf.vertices(t, I_hat, B) if expr else I_hat)

    def _update_mesh_view(self, t: int) -> None:
        s = self.session
        V, Ve = self.meshes(t)
        lv = s.perf.landmark_vertices[t]
        lv = lv[lv >= 0]
        shown = V if (Ve is None or self.mesh_view.mode == "original") else Ve
        text = f"frame {t}"
        if Ve is not None:
            text += f"   largest displacement {np.linalg.norm(Ve - V, axis=1).max():.1f} mm"
        self.mesh_view.update_mesh(V, Ve, shown[lv] if len(lv) else None, text)
        self._schedule_contours()

    # ---------------------------------------------------------------------------------------------------
    # strokes, apply, undo

    def _stroke_drawn(self, points, times) -> None:
        s = self.session
        if s is None:
            return
        try:
            s.add_stroke(points, times)
        except WorkbenchError as exc:
            self.show_error("Stroke", str(exc))
            return
        self._mark("strokes", "frame")

    def clear_strokes(self) -> None:
        if self.session is not None and self.session.sketch.strokes:
            self.session.clear_strokes()
            self._mark("strokes", "frame")

    # The transfer starts as soon as the mapped strokes (or the parameters) change, so that Apply
    # usually finds its result ready: when to start, keep or drop it is controller.SpeculativeTransfer's.

    def _start_transfer(self, key: tuple, inputs: dict) -> None:
        self.jobs.start(Job("transfer", proj.compute_apply, **inputs),
                        on_done=self._for_session(lambda edit: self.transfer.done(key, edit)),
                        on_error=self._for_session(lambda msg: self.transfer.failed(key, msg)))

    def apply(self) -> None:
        """Commit the transfer of the mapped sketch (computed in a worker); the middle view updates."""
        if self.transfer.apply():  # now waiting for the transfer: Apply is disabled meanwhile
            self._update_enabled()

    def _apply_done(self, edit, params: proj.Parameters) -> None:
        s = self.session
        s.commit_edit(edit, "apply", applied=params)
        tm = edit.meta.get("timings", {})
        self.status(f"applied: largest displacement {edit.displacement.max():.2f} mm, "
                    f"{edit.meta.get('n_constraints')} constraints, factorisation "
                    f"{1000 * tm.get('factorise_s', 0):.0f} ms")
        self._edit_changed()

    def _edit_changed(self) -> None:
        self._ensure_mean_isomap()
        self._erase = None
        self.contour_view.clear_refinement()
        self._mark("all")

    def undo(self) -> None:
        if self.session is not None:
            label = self.session.undo()
            self.status(f"undid {label}" if label else "nothing to undo")
            self._edit_changed()

    def redo(self) -> None:
        if self.session is not None:
            label = self.session.redo()
            self.status(f"redid {label}" if label else "nothing to redo")
            self._edit_changed()

    # ---------------------------------------------------------------------------------------------------
    # toggles and parameters

    def _sync_view_flags(self) -> None:
        fv = self.frame_view
        fv.show_landmarks = self.chk_landmarks.isChecked()
        fv.show_strokes = self.chk_strokes.isChecked()
        self.mesh_view.mode = self.cmb_mesh.currentText()
        self.mesh_view.show_landmarks = self.chk_mesh_lm.isChecked()

    def _overlay_toggled(self, _=None) -> None:
        self._sync_view_flags()
        self._mark("frame")

    def _mesh_toggled(self, _=None) -> None:
        self._sync_view_flags()
        self._mark("mesh")

    def _mesh_mode_changed(self, _=None) -> None:
        self._sync_view_flags()
        self._mark("mesh")

    def _kinds_toggled(self, _=None) -> None:
        self.contour_view.set_kinds(k for k, c in self.kind_checks.items() if c.isChecked())

    def _residuals_toggled(self, on: bool) -> None:
        self.frame_view.show_residuals = on
        self.frame_view.update()

    def _params_changed(self, _=None) -> None:
        if self.session is None:
            return
        kw = {n: (w.currentText() if isinstance(w, QComboBox) else float(w.value()))
              for n, w in self.param_widgets.items()}
        try:
            self.session.set_params(replace(self.session.params, **kw))
        except WorkbenchError as exc:
            self.show_error("Parameters", str(exc))
        self.contour_view.brush_px = self.session.params.brush_px
        self._mark("strokes", "frame")

    def reset_camera(self) -> None:
        self.mesh_view.plotter.view_xy()
        self.mesh_view.plotter.render()

    # ---------------------------------------------------------------------------------------------------
    # waiting (tests, screenshots)

    def wait_idle(self, timeout_s: float = 120.0) -> bool:
        """Process events until no job runs and no refresh is pending (screenshots, tests)."""
        app = QApplication.instance()
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            app.processEvents()
            if not self.jobs.busy and not self._refresh_timer.isActive() and not self._contour_timer.isActive() \
                    and not self.refresh_schedule.dirty:
                return True
            time.sleep(0.01)
        return False

    # ---------------------------------------------------------------------------------------------------
    # messages

    def status(self, text: str) -> None:
        self.statusBar().showMessage(text, 15000)

    def show_error(self, title: str, message: str) -> None:
        """The library's message in a (non-blocking) dialog; the window keeps working."""
        self.last_error = message
        self.status(f"{title}: {message.splitlines()[0] if message else ''}")
        if self._error_box is not None:
            self._error_box.close()
        box = QMessageBox(QMessageBox.Icon.Critical, title, message, QMessageBox.StandardButton.Ok, self)
        box.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        box.open()
        self._error_box = box
        box.finished.connect(lambda _=0: setattr(self, "_error_box", None))

    def _update_enabled(self) -> None:
        s = self.session
        has = s is not None
        busy_fit = self.jobs.running("fit") is not None
        self.btn_fit.setEnabled(has and not busy_fit)
        for b in (self.btn_frontal, self.btn_clear, self.btn_play):
            b.setEnabled(has)
        self.btn_apply.setEnabled(has and s.mapping is not None and bool(s.mapping.edited.any())
                                  and not self.transfer.apply_requested and not s.is_applied)
        self.btn_undo.setEnabled(has and bool(s.undo_stack))
        self.btn_redo.setEnabled(has and bool(s.redo_stack))
        self.btn_render.setEnabled(has and not self.jobs.running("render"))
        self.btn_result.setEnabled(has and s.rendered is not None)
        self.btn_refine.setEnabled(has and s.edit is not None and self._erase is not None
                                   and self.contour_view.redraw_stroke is not None)
        for b in (self.tool_erase, self.tool_redraw):
            b.setEnabled(has and s.edit is not None)

    def closeEvent(self, event) -> None:  # noqa: N802
        self.stop()
        for timer in (self._refresh_timer, self._mesh_timer, self._contour_timer):
            timer.stop()
        self.jobs.shutdown()
        if self.composer is not None:
            self.composer.cache.close()
        self.mesh_view.plotter.close()
        super().closeEvent(event)


def run(path=None, *, screenshot=None, size=(1500, 820), force=False) -> int:
    """Open the window (on ``path``, a video or a project); with ``screenshot``, save one and exit.

    ``force`` opens a Performance with footage it was not fitted on (a warning), as ``render --force``.
    """
    app = QApplication.instance() or QApplication([])
    win = MainWindow()
    win.force = force
    win.resize(*size)
    win.show()
    ok = True
    if path:
        ok = win.open_path(path)
    if screenshot:
        app.processEvents()
        win.wait_idle(600.0)
        if win.session is not None and win.session.edit is not None:
            win.wait_idle(600.0)
        out = win.save_screenshot(screenshot)
        print(f"wrote {out}")
        rc = 0 if ok and win.session is not None and not win.last_error else 2
        if win.last_error:
            print(f"workbench gui: error: {win.last_error}", file=__import__("sys").stderr)
        win.close()
        return rc
    return app.exec()
