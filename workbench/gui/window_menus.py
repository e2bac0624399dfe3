"""The window's menu bar: File, Edit, View and Teaching, with their keyboard shortcuts.

:class:`WindowMenus` is a part of :class:`~workbench.gui.app.MainWindow`
(a mixin: the actions call the window's slots). The Teaching entries open
the dialogs of :mod:`workbench.gui.teaching`.
"""

from __future__ import annotations

from qtpy.QtGui import QAction, QKeySequence


class WindowMenus:
    """Builds the menus (called once, from ``MainWindow.__init__``) and opens the teaching views."""

    def _build_menus(self) -> None:
        from workbench.gui.app import MESH_MODES  # app.py keeps the list (it imports this module)

        mb = self.menuBar()

        def act(menu, text, slot, shortcut=None, checkable=False, checked=False):
            a = QAction(text, self)
            if shortcut:
                a.setShortcut(QKeySequence(shortcut))
            a.setCheckable(checkable)
            if checkable:
                a.setChecked(checked)
                a.toggled.connect(slot)
            else:
                a.triggered.connect(slot)
            menu.addAction(a)
            return a

        f = mb.addMenu("&File")
        act(f, "&Open video or project...", self.open_dialog, "Ctrl+O")
        act(f, "&Save project", self.save_project, "Ctrl+S")
        act(f, "Save project &as...", self.save_project_as, "Ctrl+Shift+S")
        f.addSeparator()
        act(f, "Load strokes...", self.load_strokes_dialog)
        act(f, "Save strokes...", self.save_strokes_dialog)
        f.addSeparator()
        act(f, "&Render video...", self.render_dialog, "Ctrl+R")
        act(f, "Open rendered result", self.open_result)
        act(f, "Save screenshot...", self.screenshot_dialog)
        f.addSeparator()
        act(f, "&Quit", self.close, "Ctrl+Q")

        e = mb.addMenu("&Edit")
        act(e, "&Undo", self.undo, QKeySequence.StandardKey.Undo)
        act(e, "&Redo", self.redo, "Ctrl+Shift+Z")
        act(e, "Apply sketch", self.apply, "Ctrl+Return")
        act(e, "Clear strokes", self.clear_strokes)
        act(e, "Fit video", self.start_fit)
        act(e, "Cancel running job", self.cancel_jobs, "Esc")

        v = mb.addMenu("&View")
        for key, chk in (("L", self.chk_landmarks), ("W", self.chk_wireframe), ("S", self.chk_strokes),
                         ("E", self.chk_edit), ("X", self.chk_expr)):
            act(v, f"Toggle {chk.text().lower()}", chk.toggle, key)
        for i, m in enumerate(MESH_MODES):
            act(v, f"Mesh: {m}", lambda _=False, m=m: self.cmb_mesh.setCurrentText(m), str(i + 1))
        act(v, "Most frontal frame", self.goto_frontal, "F")
        act(v, "Reset mesh camera", self.reset_camera, "R")
        act(v, "Play / pause", self.btn_play.toggle, "Space")
        act(v, "Next frame", lambda: self.step(1), "Right")
        act(v, "Previous frame", lambda: self.step(-1), "Left")

        t = mb.addMenu("&Teaching")
        self.act_residuals = act(t, "D_t residual vectors (x4)", self._residuals_toggled, "D", checkable=True)
        act(t, "HMM emissions and Viterbi path", lambda: self._teaching().show_hmm())
        act(t, "Displacement heat map", lambda: self.cmb_mesh.setCurrentText("both"))
        act(t, "Isomaps: frame, mean, hole mask", self._show_isomaps)
        self.act_tracks = act(t, "Background control points and flow tracks", self._tracks_toggled,
                              checkable=True)
        act(t, "Expression coefficients over time", lambda: self._teaching().show_expressions())

    def _show_isomaps(self) -> None:
        self._ensure_mean_isomap(force=True)
        self._teaching().show_isomaps()

    def _teaching(self):
        from workbench.gui.teaching import TeachingViews

        if self.teaching is None:
            self.teaching = TeachingViews(self)
        return self.teaching
