"""The window's decisions, without Qt: what to compute, when, and which frame to show.

:class:`~workbench.gui.app.MainWindow` owns the widgets, the timers and the
worker jobs; it tells these objects what happened and they tell it what to
do, by return values or by the callbacks it gives them. They are plain
Python (no Qt import) and take the clock as an argument, so
``tests/test_gui_controller.py`` runs every transition without a
QApplication and without waiting.

* :class:`SpeculativeTransfer`: the transfer started while the user is still
  drawing, kept for Apply or discarded (its phases are in docs/gui.md).
* :class:`ContourRequests`: at most one contour extraction at a time; the
  requests made meanwhile merge into one, for the newest view.
* :class:`PlaybackClock`: which frame to show at which time while playing,
  and the step and clip rules of the timeline.
* :class:`RefreshSchedule`: which views are due for an update; the mesh view
  at most every so often.
"""

from __future__ import annotations

import time
from typing import Any, Callable

from workbench.core.errors import WorkbenchError

#: The views :meth:`RefreshSchedule.mark` knows; ``"all"`` marks every one.
VIEWS = ("frame", "mesh", "strokes")


class SpeculativeTransfer:
    """The transfer of the mapped sketch, started before Apply, then committed or discarded.

    The transfer (:func:`~workbench.gui.project.compute_apply`) takes most of
    a second, so it starts in a worker as soon as the mapped strokes or the
    parameters change, and Apply usually finds its result ready. Each job is
    made for a *key*, ``(EditState, Parameters)`` of the session when it
    started; its result is used only while that key is still the session's
    (the same state object, equal parameters). One transfer job runs at a
    time: a change while one runs is remembered (:attr:`again`) and the next
    one starts once the running job is gone.

    :attr:`phase` names where it stands: ``"idle"`` (no transfer for the
    current strokes and parameters: none yet, or the last one failed),
    ``"computing"`` (one runs for them), ``"ready"`` (its result is held:
    Apply commits it at once) or ``"stale"`` (the last one was made from
    strokes or parameters that changed since: its result is never
    committed). :attr:`apply_requested` says that Apply was pressed and waits
    for the transfer of the current key.

    Parameters
    ----------
    session : callable
        ``session() -> Session | None``: the window's open session (read at
        each call, so there is one place that says which it is).
    start : callable
        ``start(key, inputs)``: run ``compute_apply(**inputs)`` in a worker,
        then call :meth:`done` or :meth:`failed` with that key.
    running : callable
        ``running() -> bool``: whether a transfer job is still in the worker
        runner (it stays there a moment after :meth:`done`).
    commit : callable
        ``commit(edit, params)``: commit an Apply's result, made with
        ``params``.
    error : callable
        ``error(title, message)``: show an error dialog.
    status : callable
        ``status(text)``: show a status-bar message.
    """

    def __init__(self, *, session: Callable[[], Any], start: Callable[[tuple, dict], Any],
                 running: Callable[[], bool], commit: Callable[[Any, Any], Any],
                 error: Callable[[str, str], Any], status: Callable[[str], Any]):
        self._session, self._start, self._running, self._commit = session, start, running, commit
        self._error, self._status = error, status
        self.reset()

    def reset(self) -> None:
        """Forget every transfer: a new session is shown."""
        self.key: tuple | None = None  # (EditState, Parameters) the last transfer job was made from
        self.result = None  # that job's edit, once done
        self.again = False  # start another once the running job is gone
        self.apply_requested = False

    @property
    def for_now(self) -> bool:
        """Whether the last transfer was made from the session's current strokes and parameters."""
        s, key = self._session(), self.key
        return s is not None and key is not None and key[0] is s.state and key[1] == s.params

    @property
    def phase(self) -> str:
        """``"idle"``, ``"computing"``, ``"ready"`` or ``"stale"`` (see the class docstring)."""
        if self.key is None:
            return "idle"
        if not self.for_now:
            return "stale"
        return "computing" if self.result is None else "ready"

    def speculate(self) -> None:
        """The strokes or parameters may have changed: start their transfer unless it exists or waits."""
        s = self._session()
        if s is None or s.mapping is None or not s.mapping.edited.any() or s.is_applied:
            self.apply_requested = False  # nothing to apply (any more)
            return
        if self.for_now:
            return
        if self._running():
            self.again = True  # after the running one
            return
        inputs = s.apply_inputs()
        key = (s.state, s.params)
        self.key, self.result = key, None
        self._start(key, inputs)

    def jobs_changed(self) -> None:
        """A worker job started or ended: start the transfer that waited for the running one to be gone."""
        if self.again and not self._running():
            self.again = False
            self.speculate()

    def done(self, key: tuple, edit) -> None:
        """The transfer made for ``key`` finished with ``edit``."""
        if key is self.key:
            self.result = edit
        if self.apply_requested and self.for_now:
            self.apply_requested = False
            self._commit(edit, key[1])
        elif self.apply_requested:
            self.again = True  # for the current state, once this job is gone (jobs_changed)

    def failed(self, key: tuple, message: str) -> None:
        """The transfer made for ``key`` failed with ``message``."""
        if key is self.key:
            self.key = None  # Apply tries again, and shows the error then
        if self.apply_requested:
            self.apply_requested = False
            self._error("Apply failed", message)
        else:
            self._status(f"transfer: {message.splitlines()[0]}")

    def apply(self) -> bool:
        """Apply pressed: commit the ready result, or wait for the transfer (True when it now waits)."""
        s = self._session()
        if s is None:
            return False
        try:
            s.apply_inputs()
        except WorkbenchError as exc:
            self._error("Apply", str(exc))
            return False
        if s.is_applied:
            self._status("already applied: draw, load or clear strokes, or change a parameter first")
            return False
        if self.for_now and self.result is not None:
            self._commit(self.result, self.key[1])
            return False
        self.apply_requested = True
        self._status("transferring the sketch to the identity...")
        if not self.for_now:
            self.speculate()
        return True


class ContourRequests:
    """Coalesces contour requests: one extraction at a time, and the requests made meanwhile merge.

    A request names what it would extract by a *key* (which mesh, frame,
    edit, view size and camera). A request for the key already shown or
    being extracted is dropped. One made while an extraction runs only
    marks that a newer one is wanted (:attr:`pending`); when the extraction
    ends, :meth:`finished` says whether to request again, and the caller then
    requests for the view as it is at that moment: so however many requests
    came meanwhile, one more extraction is made, of the newest view.

    Parameters
    ----------
    running : callable
        ``running() -> bool``: whether a contour extraction job runs.
    """

    def __init__(self, running: Callable[[], bool]):
        self._running = running
        self.key = None
        self.pending = False

    def reset(self) -> None:
        """Forget the shown lines' key (a new session: its first request is always extracted)."""
        self.key = None  # of the lines shown or being extracted

    def request(self, key) -> bool:
        """Whether to start the extraction for ``key`` now (the caller starts it)."""
        if key == self.key:
            return False
        if self._running():
            self.pending = True
            return False
        self.pending = False
        self.key = key
        return True

    def finished(self) -> bool:
        """An extraction ended (with lines or an error): whether a request came meanwhile."""
        again, self.pending = self.pending, False
        return again


class PlaybackClock:
    """Which frame to show at which time: play and pause at the video's fps, step, clip.

    While playing, the frame follows the clock (``start frame + elapsed
    seconds * fps``), so playback keeps the video's speed, skipping frames
    on a machine too slow to show them all, instead of slowing down; at the
    end it wraps around to frame 0 and goes on. The caller polls
    :meth:`frame_due` every :attr:`tick_ms` (half a frame, so clock jitter
    does not skip frames). Stepping and jumping clip to the video instead.

    Parameters
    ----------
    clock : callable, optional
        Seconds, monotonic (default :func:`time.monotonic`; tests pass their
        own).
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self.clock = clock
        self.n_frames = 1
        self.fps = 30.0
        self.playing = False
        self._origin = (0, 0.0)  # (frame, clock) when playing started
        self._pos = 0  # the last frame due, counted from the start without wrapping

    def load(self, n_frames: int, fps: float) -> None:
        """A new video: ``n_frames`` frames at ``fps``; stops playing."""
        self.n_frames, self.fps = int(n_frames), float(fps)
        self.pause()

    @property
    def tick_ms(self) -> int:
        """How often to poll :meth:`frame_due` while playing, ms (twice the frame rate)."""
        return max(1, int(500.0 / self.fps))

    def play(self, frame: int) -> None:
        """Start playing from ``frame`` now."""
        self._origin = (int(frame), self.clock())
        self._pos = int(frame)
        self.playing = True

    def pause(self) -> None:
        """Stop playing (the shown frame stays)."""
        self.playing = False

    def frame_due(self) -> int | None:
        """The frame to show now while playing (wrapped at the end), or None when no new one is due."""
        if not self.playing:
            return None
        t0, start = self._origin
        t = t0 + int((self.clock() - start) * self.fps)  # frames since the start, not wrapped
        if t <= self._pos:
            return None
        self._pos = t
        return t % self.n_frames

    def clip(self, t: int) -> int:
        """Frame ``t`` moved into the video (a jump, a slider value)."""
        return min(max(int(t), 0), self.n_frames - 1)

    def step(self, frame: int, k: int) -> int:
        """The frame ``k`` frames from ``frame``; stops at the first and the last frame."""
        return self.clip(frame + k)


class RefreshSchedule:
    """Which views are due for an update: changes are marked, then taken at once by one refresh.

    A frame change only marks views dirty; the window's zero-delay timer then
    updates each dirty view once, so a fast slider drag shows the newest
    frame instead of queueing every one it passed. The mesh view renders at
    most every ``mesh_interval_s`` unless forced: its software-OpenGL render
    would otherwise halve the frame view's rate on a small machine.

    Parameters
    ----------
    mesh_interval_s : float
        Least time between two mesh-view updates, s.
    clock : callable, optional
        Seconds, monotonic (default :func:`time.monotonic`).
    """

    def __init__(self, mesh_interval_s: float, clock: Callable[[], float] = time.monotonic):
        self.mesh_interval_s = float(mesh_interval_s)
        self.clock = clock
        self.dirty: set[str] = set()
        self._last_mesh = float("-inf")

    def mark(self, *what: str) -> None:
        """Mark views (of :data:`VIEWS`, or ``"all"``) as needing an update."""
        self.dirty.update(VIEWS if "all" in what else what)

    def take(self) -> set[str]:
        """The views to update now; nothing is dirty afterwards."""
        dirty, self.dirty = self.dirty, set()
        return dirty

    def mesh_wait_ms(self, force: bool = False) -> int | None:
        """None when the mesh view may update now; else ms to wait (the mesh is marked dirty again)."""
        wait = self._last_mesh + self.mesh_interval_s - self.clock()
        if wait > 0 and not force:
            self.dirty.add("mesh")
            return int(1000 * wait) + 1
        return None

    def mesh_shown(self) -> None:
        """The mesh view was just updated."""
        self._last_mesh = self.clock()
