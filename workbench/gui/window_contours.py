"""The contour view (right): its lines, extracted in a worker, and the refinement tools drawn on them.

:class:`WindowContours` is a part of :class:`~workbench.gui.app.MainWindow`
(a mixin). The lines are those of the middle view's mesh from its camera,
extracted 0.15 s after the mesh or the camera stops changing, one
extraction at a time (:class:`~workbench.gui.controller.ContourRequests`
merges the requests made meanwhile).

Refinement: brushing over a line (Erase) selects its longest erased run
(:func:`workbench.contours.refinement.select_run`); the redrawn course (Redraw)
then re-solves the identity in a worker
(:func:`workbench.gui.project.compute_refine`).
"""

from __future__ import annotations

import numpy as np
from qtpy.QtWidgets import QHBoxLayout, QLabel, QToolButton, QWidget

from workbench.core.errors import WorkbenchError
from workbench.gui import project as proj
from workbench.gui.job_functions import contour_lines
from workbench.gui.workers import Job


class WindowContours:
    """The contour lines' requests and results, the refinement bar and what its tools do."""

    def _schedule_contours(self) -> None:
        """The mesh or the camera changed: extract the lines once they have been still for 0.15 s."""
        if self.session is not None:
            self._contour_timer.start()

    def _contour_mesh(self) -> tuple:
        V, Ve = self.meshes()
        use_edit = Ve is not None and self.mesh_view.mode != "original"
        return (Ve if use_edit else V), ("edited" if use_edit else "original", self.chk_expr.isChecked())

    def _request_contours(self) -> None:
        """Extract the contour lines of the shown mesh and camera in a worker (the newest request wins)."""
        s = self.session
        if s is None:
            return
        w, h = max(self.contour_view.width(), 64), max(self.contour_view.height(), 64)
        cam = self.mesh_view.contour_camera(w, h)
        V, source = self._contour_mesh()
        key = (source, s.frame if source[1] else -1, id(s.edit), w, h, tuple(np.round(cam.R, 9).ravel()),
               tuple(np.round(cam.t, 6)), cam.f)
        if not self.contour_requests.request(key):
            return
        if self._features is None:
            from workbench.contours.surface_lines import landmark_feature_chains

            self._features = landmark_feature_chains(s.model)
        job = Job("contours", contour_lines, np.array(V), s.perf.triangles, cam, self._features)
        self.jobs.start(job, on_done=self._for_session(lambda r, src=source: self._contours_done(r, src)),
                        on_error=self._contours_failed)

    def _contours_failed(self, message: str) -> None:
        self.status(f"contours: {message.splitlines()[0]}")

    def _contours_done(self, result, source) -> None:
        lines, cam, seconds = result
        self._contour_source = source
        self.contour_view.set_lines(lines, cam)
        if self._erase is not None:  # the lines changed under the selection
            self._erase = None
            self.contour_view.clear_refinement()
        self.contour_ms = 1000 * seconds

    # ---------------------------------------------------------------------------------------------------
    # refinement

    def _refine_bar(self) -> QWidget:
        w = QWidget()
        lay = QHBoxLayout(w)
        lay.setContentsMargins(2, 0, 2, 0)
        lay.addWidget(QLabel("Refine:"))
        self.tool_erase = QToolButton()
        self.tool_erase.setText("Erase")
        self.tool_erase.setToolTip("brush over a contour line to select it for redrawing")
        self.tool_redraw = QToolButton()
        self.tool_redraw.setText("Redraw")
        self.tool_redraw.setToolTip("draw the line's new course")
        for b in (self.tool_erase, self.tool_redraw):
            b.setCheckable(True)
            b.toggled.connect(self._tool_toggled)
            lay.addWidget(b)
        self.btn_refine = self._button("Apply refinement", self.apply_refinement,
                                       "re-solve the identity with the redrawn line")
        lay.addWidget(self.btn_refine)
        lay.addStretch(1)
        return w

    def _tool_toggled(self, on: bool) -> None:
        sender = self.sender()
        if on:
            for b in (self.tool_erase, self.tool_redraw):
                if b is not sender:
                    b.blockSignals(True)
                    b.setChecked(False)
                    b.blockSignals(False)
            # Refinement works on the neutral edited identity (the contour map's mesh, docs/contours.md).
            if self.chk_expr.isChecked():
                self.chk_expr.setChecked(False)
                self.status("refinement draws on the neutral identity: expression off")
            if self.cmb_mesh.currentText() == "original":
                self.cmb_mesh.setCurrentText("edited")
        tool = "erase" if self.tool_erase.isChecked() else "redraw" if self.tool_redraw.isChecked() else None
        self.contour_view.brush_px = self.session.params.brush_px if self.session else 14.0
        self.contour_view.set_tool(tool)

    def _erase_drawn(self, points) -> None:
        from workbench.contours.refinement import select_run

        erase = {"stroke": np.asarray(points, float).tolist(), "width": float(self.contour_view.brush_px)}
        try:
            line, a, b = select_run(self.contour_view.lines, erase)
        except WorkbenchError as exc:
            self._erase = None
            self.contour_view.selected = None
            self.status(str(exc))
            return
        self._erase = erase
        self.contour_view.selected = line.points2d[a:b]
        self.status(f"selected {b - a} points of a {line.kind} line: now redraw it")
        self.tool_redraw.setChecked(True)
        self._update_enabled()

    def apply_refinement(self) -> None:
        """Re-solve the identity with the erased run redrawn (a worker); the result is a new, undoable edit."""
        s, cv = self.session, self.contour_view
        if s is None or self.jobs.running("refine"):
            return
        if s.edit is None:
            self.show_error("Refine", "apply a sketch first: refinement changes an edit")
            return
        if self._erase is None or cv.redraw_stroke is None:
            self.show_error("Refine", "erase a line (brush over it) and redraw it first")
            return
        if self._contour_source != ("edited", False):
            self.show_error("Refine", "the contour view must show the neutral edited identity (wait for it)")
            return
        self.status("refining...")
        self.jobs.start(Job("refine", proj.compute_refine, s.edit, cv.camera, list(cv.lines), self._erase,
                            np.asarray(cv.redraw_stroke, float)),
                        on_done=self._for_session(self._refine_done, same_state=True),
                        on_error=lambda msg: self.show_error("Refinement failed", msg))

    def _refine_done(self, edit) -> None:
        self.session.commit_edit(edit, "refinement")
        self.status(f"refined: {len(edit.meta.get('refinements', []))} refinement(s), constraint residual "
                    f"{edit.meta.get('constraint_residual_mm', float('nan')):.3f} mm")
        self.tool_redraw.setChecked(False)
        self._edit_changed()
