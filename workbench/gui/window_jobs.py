"""The worker jobs the window starts: fitting, rendering, the mean isomap, the background tracks, the prefetch.

:class:`WindowJobs` is a part of :class:`~workbench.gui.app.MainWindow`
(a mixin). The jobs run the functions of :mod:`workbench.gui.job_functions`
in :mod:`workbench.gui.workers` threads; the long ones show the status
bar's progress bar and Cancel button. A result comes back on the GUI thread
and is dropped if the session it was made for is no longer the open one
(:meth:`WindowJobs._for_session`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from qtpy.QtCore import QTimer, QUrl
from qtpy.QtGui import QDesktopServices
from qtpy.QtWidgets import QFileDialog

from workbench.core.errors import WorkbenchError
from workbench.gui import project as proj
from workbench.gui.job_functions import anchor_tracks, fit_video, render_edit
from workbench.gui.workers import Job

#: The jobs that get the progress bar and the Cancel button (the others take a second or less).
LONG_JOBS = ("fit", "render", "mean isomap", "tracks")
#: The jobs Cancel (and Esc) stops.
CANCELLABLE = ("fit", "render", "tracks")


class WindowJobs:
    """Starts the window's worker jobs and takes their results."""

    def _prefetch(self) -> None:
        """Decode the video into the frame cache in a worker (scrubbing then never waits for a seek)."""
        from workbench.gui.frames import decode_frames

        s, cache = self.session, self.composer.cache
        if s.source.is_image:
            return

        def keep(item, cache=cache):
            i, frame = item
            cache.put(i, frame)

        self.jobs.start(Job("prefetch", decode_frames, s.video, s.first_frame, s.first_frame + s.perf.n_frames,
                            cache.budget, wants_progress=True), on_partial=keep,
                        on_error=lambda msg: self.status(f"prefetch: {msg.splitlines()[0]}"))

    def start_fit(self, _=False, video=None) -> None:
        """Fit ``video`` (default the open one's) in a worker, after asking which face if it has several."""
        video = Path(video) if video else (self.session.video if self.session else None)
        if video is None:
            self.show_error("Fit", "open a video first")
            return
        if self.jobs.running("fit") or self.jobs.running("faces"):
            return
        from workbench.fitting.fit_video import find_faces

        # Which face: the detection the fit makes on its first frame with a face; several are offered.
        self.status(f"looking for faces in {video}")
        self._start(Job("faces", find_faces, video), lambda found, v=video: self._faces_found(v, *found),
                    "Fit failed")

    def _faces_found(self, video, index: int, frame: np.ndarray, boxes: np.ndarray) -> None:
        from workbench.gui.faces import FacePicker

        if len(boxes) < 2:
            self._start_fit_of(video, "largest")
            return
        picker = self._face_picker = FacePicker(frame, boxes, index, self)
        picker.accepted.connect(lambda: self._start_fit_of(video, picker.choice))
        picker.rejected.connect(lambda: self.status("fit cancelled: no face chosen"))
        picker.open()  # window-modal, not blocking: the event loop (and a test) goes on

    def _start_fit_of(self, video, face) -> None:
        out = proj.fit_output_path(video)
        which = f"face #{face} from the left" if isinstance(face, int) else f"the {face} face"
        self.status(f"fitting {which} in {video} (the Performance goes to {out})")
        self._start(Job("fit", fit_video, video, out, face=face, wants_progress=True),
                    lambda path, v=video: self._fit_done(v, path), "Fit failed")

    def _fit_done(self, video, perf_path) -> None:
        from workbench.fitting.performance import load_performance

        try:
            self.set_session(proj.Session(video, load_performance(perf_path), perf_path, force=self.force))
        except WorkbenchError as exc:
            self.show_error("Fit", str(exc))
            return
        perf = self.session.perf
        low = int((perf.valid & ~perf.trusted).sum())
        n_faces = perf.meta.get("faces_found") or 1
        self.status(f"fitted {video}: {int(perf.valid.sum())}/{perf.n_frames} frames"
                    + (f", face #{perf.meta.get('face')} from the left of {n_faces}" if n_faces > 1 else "")
                    + (f" ({low} with low landmark confidence: orange on the timeline, rendered unedited)"
                       if low else "") + f", saved {perf_path}")

    def render_dialog(self) -> None:
        if self.session is None:
            return
        default = str(Path("out") / "gui" / f"{self.session.video.stem}_edited.mp4")
        path, _ = QFileDialog.getSaveFileName(self, "Render the edited video", default, "MP4 video (*.mp4)")
        if path:
            self.start_render(path)

    def start_render(self, output) -> None:
        """Render the edited video to ``output`` in a worker (as ``workbench render``)."""
        s = self.session
        if s is None or self.jobs.running("render") or not self._writable("Render", output):
            return
        self.status(f"rendering {output}")
        self._start(Job("render", render_edit, s.video, s.perf, output, s.edit, s.params, s.model.texcoords,
                        wants_progress=True), self._for_session(self._render_done),
                    "Render failed")

    def _render_done(self, result) -> None:
        path, summary = result
        self.session.rendered = path
        self.status(f"wrote {path}: {summary.frames} frames, {summary.edited} re-rendered")
        self._update_enabled()

    def open_result(self) -> None:
        """Open the last rendered video with the desktop's player."""
        if self.session is not None and self.session.rendered is not None:
            QDesktopServices.openUrl(QUrl.fromLocalFile(str(Path(self.session.rendered).resolve())))

    def _for_session(self, fn, *, same_state: bool = False):
        """``fn`` wrapped to run only if the session it was started for is still the open one.

        With ``same_state``, also only if its edit state has not changed meanwhile (an undo, a new
        stroke): a transfer or refinement result is made from that state and would undo the change.
        """
        session = self.session
        state = session.state if session is not None else None

        def call(*args):
            if self.session is not session:
                return
            if same_state and session.state is not state:
                self.status("the sketch or edit changed while it was computed: result dropped, apply again")
                self._update_enabled()
                return
            fn(*args)

        return call

    def _start(self, job: Job, on_done, error_title: str) -> Job:
        self.progress.setRange(0, 0)
        return self.jobs.start(job, on_done=on_done, on_error=lambda msg: self.show_error(error_title, msg),
                               on_progress=self._job_progress, on_cancel=lambda: self.status(f"{job.name} cancelled"))

    def _job_progress(self, done: int, total: int, text: str) -> None:
        if total > 0:
            self.progress.setRange(0, total)
            self.progress.setValue(min(done, total))
        if text:
            self.progress.setFormat(f"{text} %p%")

    def _jobs_changed(self) -> None:
        long_jobs = [j for j in self.jobs.jobs if j.name in LONG_JOBS]
        self.progress.setVisible(bool(long_jobs))
        self.btn_cancel.setVisible(bool(long_jobs))
        if long_jobs:
            self.btn_cancel.setText(f"Cancel {long_jobs[0].name}")
        self.transfer.jobs_changed()  # a transfer that waited for the running one may start now
        # Requests that came while the contour job ran are served once it is gone from the list (in its
        # done callback it is still listed, and a request made there would only be marked pending again).
        if self.jobs.running("contours") is None and self.contour_requests.finished():
            self._request_contours()
        self._update_enabled()

    def cancel_jobs(self) -> None:
        """Cancel the running fit, render and background tracking (the status bar's Cancel, Esc)."""
        for j in self.jobs.jobs:
            if j.name in CANCELLABLE:
                j.cancel()

    def _ensure_mean_isomap(self, force: bool = False) -> None:
        """The on-the-fly edited frame needs the video's mean isomap: computed once, in a worker.

        Without ``force`` only once there is an edit (the teaching view asks for it with ``force``).
        """
        s = self.session
        if s is None or (s.edit is None and not force) or s.mean_isomap is not None \
                or self.jobs.running("mean isomap"):
            return
        from workbench.render.compose import RenderSettings

        size = RenderSettings().size_for(s.source.height)
        self._start(Job("mean isomap", proj.compute_mean_isomap, s.video, self.composer.stable, s.model.texcoords,
                        size), lambda r, s=s: self._mean_isomap_done(s, r), "Mean isomap failed")

    def _mean_isomap_done(self, session, result) -> None:
        if session is not self.session:  # made for a video closed meanwhile: start the open one's
            QTimer.singleShot(0, self._ensure_mean_isomap)
            return
        if self.session is not None:
            self.session.mean_isomap = result
            self._mark("frame")
            if self.teaching is not None:
                self.teaching.refresh()

    def _tracks_toggled(self, on: bool) -> None:
        self.frame_view.show_tracks = on
        if on and self.session is not None:
            s = self.session
            start, stop = max(0, s.frame - 30), s.frame + 1
            self._start(Job("tracks", anchor_tracks, s.video, s.perf, s.first_frame, start, stop,
                            wants_progress=True), self._for_session(self._tracks_done), "Background tracks failed")
        self.frame_view.update()

    def _tracks_done(self, tracks) -> None:
        self.frame_view.tracks = tracks
        self.status(f"{len(tracks)} background control points tracked over the last 30 frames")
        self.frame_view.update()
