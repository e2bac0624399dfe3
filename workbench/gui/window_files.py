"""The window's files: the project file, stroke files and screenshots, each checked before it is written.

:class:`WindowFiles` is a part of :class:`~workbench.gui.app.MainWindow`
(a mixin). Every output goes through the command line's pre-flight
(:meth:`WindowFiles._writable`, docs/safety.md), so the window never writes
over the video, the Performance or the open project.
"""

from __future__ import annotations

from pathlib import Path

from qtpy.QtWidgets import QApplication, QFileDialog

from workbench.core.errors import WorkbenchError
from workbench.gui import project as proj


class WindowFiles:
    """Saves and loads projects and strokes, saves screenshots."""

    def _writable(self, title: str, output, *, project: bool = True) -> bool:
        """The pre-flight of the command line (docs/safety.md): whether ``output`` may be written.

        False, with the error shown under ``title``, when ``output`` is one of the session's files (the
        project file too, unless ``project`` is False: saving a project rewrites it in place,
        atomically) or cannot be written.
        """
        from workbench.core.io import check_outputs

        s = self.session
        inputs = [] if s is None else [s.video, s.performance_path] + ([s.project_path] if project else [])
        try:
            check_outputs([output], inputs)
        except WorkbenchError as exc:
            self.show_error(title, str(exc))
            return False
        return True

    def save_project(self) -> Path | None:
        """Save the project where it was opened or last saved (else ask where); returns the file or None."""
        if self.session is None:
            return None
        if self.session.project_path is None:
            return self.save_project_as()
        return self.save_project_to(self.session.project_path)

    def save_project_as(self) -> Path | None:
        """Ask where, then save the project there; returns the file or None."""
        if self.session is None:
            return None
        default = str(self.session.video.with_suffix(proj.PROJECT_SUFFIX).name)
        path, _ = QFileDialog.getSaveFileName(self, "Save the project", default, "workbench project (*.wbproj)")
        return self.save_project_to(path) if path else None

    def save_project_to(self, path) -> Path | None:
        """Save the project (with the view settings) to ``path``; returns the file, or None on an error shown."""
        s = self.session
        if not self._writable("Save project", path, project=False):
            return None
        s.view = self.view_settings()
        try:
            out = s.save(path)
        except (WorkbenchError, OSError) as exc:
            self.show_error("Save project", str(exc))
            return None
        self.setWindowTitle(f"workbench - {out}")
        self.status(f"saved {out}")
        return out

    def load_strokes_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Load a stroke file", "", "Stroke files (*.json)")
        if path:
            self.load_strokes(path)

    def load_strokes(self, path) -> bool:
        """Replace the strokes by a stroke file's (undoable) and go to their frame; False on an error shown."""
        from workbench.sketch.strokes import load_sketch

        if self.session is None:
            return False
        try:
            sk = load_sketch(path)
            self.session.set_sketch(sk, path)
        except WorkbenchError as exc:
            self.show_error("Load strokes", str(exc))
            return False
        self.set_frame(sk.frame)
        self._mark("strokes", "frame")
        return True

    def save_strokes_dialog(self) -> None:
        if self.session is None:
            return
        path, _ = QFileDialog.getSaveFileName(self, "Save the strokes", "strokes.json", "Stroke files (*.json)")
        if path and self._writable("Save strokes", path):
            self.session.sketch.save(path)
            self.status(f"saved {path}")

    def screenshot_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save a screenshot", "workbench.png", "PNG (*.png)")
        if path:
            self.save_screenshot(path)

    def save_screenshot(self, path) -> Path:
        """Render every view and save a picture of the whole window."""
        self.wait_idle()
        self.mesh_view.plotter._render()  # noqa: SLF001 - pyvistaqt's synchronous render
        QApplication.instance().processEvents()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if not self.grab().save(str(path)):
            raise WorkbenchError(f"{path}: cannot write the screenshot")
        return path
