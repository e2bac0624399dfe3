"""The window's Qt-free decisions (workbench/gui/controller.py), driven without Qt, a QApplication or a clock.

Fakes stand in for the window: a session whose strokes are an identity
(every change makes a new state object, as :class:`Session` does), a job
list the callbacks fill, and a clock the test moves. Each test checks the
values the window would act on.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from workbench.core.errors import WorkbenchError
from workbench.gui.controller import ContourRequests, PlaybackClock, RefreshSchedule, SpeculativeTransfer
from workbench.gui.project import Parameters


def test_the_controller_imports_no_qt():
    code = ("import sys, workbench.gui.controller; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('PySide6', 'qtpy', 'PyQt5', 'PyQt6', "
            "'shiboken6', 'vtk', 'pyvista', 'pyvistaqt')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# -- the speculative transfer ----------------------------------------------------------------------------


class FakeMapping:
    def __init__(self, edited: bool):
        self.edited = np.array([edited, False])


class FakeSession:
    """What SpeculativeTransfer reads of a Session: state (identity), params (equality), mapping, is_applied."""

    def __init__(self):
        self.state = object()
        self.params = Parameters()
        self.mapping = FakeMapping(True)
        self.applied = None  # the parameters the current edit was applied with, for exactly these strokes

    def draw(self) -> None:
        """A new stroke: a new EditState, not applied."""
        self.state, self.applied = object(), None

    @property
    def is_applied(self) -> bool:
        return self.applied is not None and self.applied == self.params

    def apply_inputs(self) -> dict:
        if self.mapping is None:
            raise WorkbenchError("draw strokes on a fitted frame first")
        if not self.mapping.edited.any():
            raise WorkbenchError("no stroke maps to a landmark group: nothing to apply")
        return {"state": self.state, "params": self.params}


class Window:
    """The window's side of SpeculativeTransfer: a job list and what it was told to do."""

    def __init__(self):
        self.session = FakeSession()
        self.running: list[tuple] = []  # keys of the transfer jobs still in the runner
        self.started: list[tuple] = []
        self.inputs: list[dict] = []
        self.commits: list[tuple] = []
        self.errors: list[tuple] = []
        self.messages: list[str] = []
        self.transfer = SpeculativeTransfer(session=lambda: self.session, start=self._start,
                                            running=lambda: bool(self.running), commit=self._commit,
                                            error=lambda title, msg: self.errors.append((title, msg)),
                                            status=self.messages.append)

    def _start(self, key, inputs) -> None:
        self.running.append(key)
        self.started.append(key)
        self.inputs.append(inputs)

    def _commit(self, edit, params) -> None:
        self.commits.append((edit, params))
        self.session.state, self.session.applied = object(), params  # Session.commit_edit: a new state

    def finish(self, edit=None, error: str | None = None) -> None:
        """The running job ends as the worker runner delivers it: the result first, then the job is gone."""
        key = self.running[0]
        if error is None:
            self.transfer.done(key, edit)
        else:
            self.transfer.failed(key, error)
        self.running.pop(0)
        self.transfer.jobs_changed()


def test_the_transfer_starts_on_a_stroke_and_apply_commits_its_ready_result():
    w = Window()
    t, s = w.transfer, w.session
    assert t.phase == "idle" and not t.for_now
    t.speculate()  # the strokes changed (the window's refresh)
    assert len(w.started) == 1 and w.started[0] == (s.state, s.params) and w.started[0][0] is s.state
    assert w.inputs[0]["state"] is s.state
    assert t.phase == "computing" and t.for_now
    t.speculate()  # another refresh, same strokes: no second job
    w.transfer.jobs_changed()
    assert len(w.started) == 1
    w.finish("edit 1")
    assert t.phase == "ready" and t.result == "edit 1" and w.commits == []  # nothing committed before Apply
    assert t.apply() is False  # committed at once, nothing to wait for
    assert w.commits == [("edit 1", Parameters())] and not t.apply_requested
    assert s.is_applied and t.phase == "stale"  # the commit made a new state: that transfer is history
    t.speculate()
    assert len(w.started) == 1  # an applied sketch is not transferred again
    assert t.apply() is False and w.messages[-1].startswith("already applied") and len(w.commits) == 1


def test_apply_before_the_result_waits_for_it_and_commits_it():
    w = Window()
    t = w.transfer
    t.speculate()
    assert t.apply() is True  # waits (the window disables Apply meanwhile)
    assert t.apply_requested and w.messages[-1] == "transferring the sketch to the identity..."
    assert len(w.started) == 1  # the running job is for these strokes: no second one
    w.finish("edit 1")
    assert w.commits == [("edit 1", Parameters())] and not t.apply_requested


def test_apply_with_no_transfer_yet_starts_one():
    w = Window()
    assert w.transfer.apply() is True and len(w.started) == 1 and w.transfer.phase == "computing"
    w.finish("edit 1")
    assert w.commits == [("edit 1", Parameters())]


def test_a_stale_result_is_discarded_when_the_strokes_changed_meanwhile():
    w = Window()
    t, s = w.transfer, w.session
    t.speculate()
    first = w.started[0]
    s.draw()  # another stroke while the first transfer computes
    t.speculate()
    assert t.again and len(w.started) == 1  # one job at a time: the next waits for this one to be gone
    assert t.phase == "stale"
    t.done(first, "edit of the old strokes")  # delivered while the job is still in the runner
    assert t.phase == "stale" and len(w.started) == 1
    w.running.pop(0)
    t.jobs_changed()  # the job is gone: the waiting transfer starts, for the new strokes
    assert not t.again and len(w.started) == 2 and w.started[1][0] is s.state
    assert t.phase == "computing" and t.result is None  # the old result is dropped
    assert t.apply() is True and w.commits == []  # Apply waits for the new one, never takes the old
    w.finish("edit of the new strokes")
    assert w.commits == [("edit of the new strokes", Parameters())]


def test_apply_then_a_stroke_commits_only_the_newest_transfer():
    w = Window()
    t, s = w.transfer, w.session
    t.speculate()
    assert t.apply() is True
    s.draw()
    t.speculate()  # the window's refresh after the stroke
    w.finish("edit of the old strokes")  # for strokes that are gone: not committed, run again
    assert w.commits == [] and t.apply_requested and len(w.started) == 2 and w.started[1][0] is s.state
    w.finish("edit of the new strokes")
    assert w.commits == [("edit of the new strokes", Parameters())] and not t.apply_requested


def test_a_parameter_change_makes_the_transfer_stale_an_equal_one_does_not():
    w = Window()
    t, s = w.transfer, w.session
    t.speculate()
    w.finish("edit 1")
    s.params = replace(s.params, ws=s.params.ws)  # a new object, equal: still the same transfer
    assert t.phase == "ready"
    s.params = replace(s.params, ws=2.0)
    assert t.phase == "stale"
    t.speculate()
    assert len(w.started) == 2 and w.started[1][1].ws == 2.0 and t.phase == "computing"


def test_an_undo_back_to_the_transferred_strokes_makes_its_result_ready_again():
    w = Window()
    t, s = w.transfer, w.session
    t.speculate()
    w.finish("edit 1")
    before = s.state
    s.draw()
    assert t.phase == "stale"
    s.state = before  # Session.undo brings back the very EditState object the transfer was made from
    assert t.phase == "ready" and t.apply() is False and w.commits == [("edit 1", Parameters())]


def test_a_failed_transfer_is_a_status_message_or_apply_s_error():
    w = Window()
    t = w.transfer
    t.speculate()
    w.finish(error="singular system\ntraceback...")
    assert t.phase == "idle" and w.messages[-1] == "transfer: singular system" and w.errors == []
    assert t.apply() is True and len(w.started) == 2  # Apply tries again
    w.finish(error="singular system\ntraceback...")
    assert w.errors == [("Apply failed", "singular system\ntraceback...")] and not t.apply_requested
    assert w.commits == []


def test_nothing_to_transfer_without_mapped_strokes():
    w = Window()
    t, s = w.transfer, w.session
    s.mapping = FakeMapping(False)  # every stroke rejected
    t.speculate()
    assert w.started == [] and t.phase == "idle"
    assert t.apply() is False and w.errors[-1][0] == "Apply" and "nothing to apply" in w.errors[-1][1]
    s.mapping = None
    assert t.apply() is False and "draw strokes" in w.errors[-1][1]
    t.apply_requested = True
    t.speculate()  # a pending Apply with nothing left to apply (strokes cleared) is dropped
    assert not t.apply_requested
    w.session = None
    assert t.apply() is False and t.phase == "idle"


def test_reset_forgets_every_transfer():
    w = Window()
    t = w.transfer
    t.speculate()
    t.apply()
    w.session.draw()
    t.speculate()
    assert t.key is not None and t.again and t.apply_requested
    t.reset()  # another video opened
    assert (t.key, t.result, t.again, t.apply_requested, t.phase) == (None, None, False, False, "idle")


# -- contour-request coalescing --------------------------------------------------------------------------


class ContourWindow:
    """The window's side of ContourRequests: one job slot, and the extractions it started."""

    def __init__(self):
        self.busy = False
        self.view = "camera 0"  # what a request would extract now (the key)
        self.computed: list[str] = []
        self.requests = ContourRequests(lambda: self.busy)

    def request(self) -> None:
        if self.requests.request(self.view):
            self.computed.append(self.view)
            self.busy = True

    def finish(self) -> None:
        self.busy = False
        if self.requests.finished():
            self.request()


def test_three_requests_while_busy_make_one_extraction_of_the_newest():
    w = ContourWindow()
    w.request()
    assert w.computed == ["camera 0"] and w.requests.key == "camera 0"
    for k in (1, 2, 3):  # the user orbits while the lines are extracted
        w.view = f"camera {k}"
        w.request()
    assert w.computed == ["camera 0"] and w.requests.pending
    w.finish()
    assert w.computed == ["camera 0", "camera 3"] and not w.requests.pending
    w.finish()
    assert w.computed == ["camera 0", "camera 3"]  # nothing else was asked for


def test_a_request_for_the_lines_already_there_is_dropped():
    w = ContourWindow()
    w.request()
    w.request()  # the same view, while it is being extracted
    assert not w.requests.pending
    w.finish()
    w.request()  # and once it is shown
    assert w.computed == ["camera 0"]
    w.view = "camera 1"
    w.request()
    assert w.computed == ["camera 0", "camera 1"]
    w.finish()
    w.requests.reset()  # a new session: the same view is extracted again
    w.request()
    assert w.computed == ["camera 0", "camera 1", "camera 1"]


def test_requests_that_come_back_to_the_extracted_view_still_wait_for_it():
    w = ContourWindow()
    w.request()
    w.view = "camera 1"
    w.request()
    w.view = "camera 0"  # back where it was: the running extraction is the newest
    w.request()
    w.finish()
    assert w.computed == ["camera 0"] and not w.requests.pending


# -- the playback clock ----------------------------------------------------------------------------------


class Clock:
    def __init__(self, t: float = 1000.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_playing_shows_the_frame_the_clock_says_at_the_video_s_fps():
    now = Clock()
    p = PlaybackClock(now)
    p.load(10, 24.0)
    assert p.tick_ms == 20 and not p.playing and p.frame_due() is None  # polled at twice the frame rate
    p.play(3)
    assert p.playing and p.frame_due() is None  # frame 3 is already shown
    now.t += 1 / 32  # 0.75 of a frame
    assert p.frame_due() is None
    now.t += 1 / 32  # 1.5 frames since the start
    assert p.frame_due() == 4
    assert p.frame_due() is None  # shown: not due again
    now.t = 1000.25  # 6 frames: a slow machine skips the frames it had no time for
    assert p.frame_due() == 9
    now.t = 1000.375  # 9 frames: past the end, wrapped around
    assert p.frame_due() == 2
    now.t = 1001.0  # 24 frames
    assert p.frame_due() == 7
    p.pause()
    now.t = 1002.0
    assert not p.playing and p.frame_due() is None
    p.play(7)  # playing again starts from the shown frame, now
    now.t += 0.125
    assert p.frame_due() == 0  # 7 + 3 = 10: wrapped
    p.load(5, 30.0)  # another video stops playing
    assert not p.playing and p.tick_ms == 16 and p.frame_due() is None


def test_stepping_and_jumping_stop_at_the_ends():
    p = PlaybackClock(Clock())
    p.load(216, 30.0)
    assert p.step(100, 1) == 101 and p.step(100, -1) == 99
    assert p.step(215, 1) == 215 and p.step(0, -1) == 0
    assert p.clip(-5) == 0 and p.clip(400) == 215 and p.clip(140) == 140


# -- the refresh schedule --------------------------------------------------------------------------------


def test_marks_are_taken_at_once_and_the_mesh_view_is_throttled():
    now = Clock(50.0)
    r = RefreshSchedule(0.125, now)  # times in binary fractions: exact, so the ms are exact too
    r.mark("frame")
    r.mark("frame", "mesh")
    assert r.take() == {"frame", "mesh"} and r.dirty == set()
    r.mark("all")
    assert r.take() == {"frame", "mesh", "strokes"}
    assert r.mesh_wait_ms() is None  # never shown: now
    r.mesh_shown()
    now.t += 1 / 32
    assert r.mesh_wait_ms() == 94 and r.dirty == {"mesh"}  # 93.75 ms to go, rounded up: never early
    r.take()
    assert r.mesh_wait_ms(force=True) is None and r.dirty == set()  # refresh_now: at once
    r.mesh_shown()
    now.t += 0.125
    assert r.mesh_wait_ms() is None


@pytest.mark.parametrize("interval", [0.0, 0.125])
def test_a_mesh_view_idle_for_the_interval_updates_at_once(interval):
    now = Clock()
    r = RefreshSchedule(interval, now)
    r.mesh_shown()
    now.t += interval
    assert r.mesh_wait_ms() is None and r.dirty == set()
