"""Long computations off the GUI thread: one QThread per job, results and progress back by signals.

A job runs a plain Python function (fit, transfer, render, contours, mean
isomap: numpy, numba, OpenCV, no VTK and no Qt widgets). It reports through
a :class:`Progress` object the function calls; cancelling makes that call
raise :class:`Cancelled`, which unwinds the library function (its outputs
are written atomically, so nothing half-made is left). The ``finished`` and
``failed`` signals are delivered on the GUI thread (queued connections), and
only there are widgets touched.
"""

from __future__ import annotations

import threading
import traceback

from qtpy.QtCore import QObject, Qt, QThread, Signal, Slot

from workbench.core.errors import WorkbenchError


class Cancelled(Exception):
    """Raised inside a job's function when the user cancelled it."""


class Progress:
    """What a job's function calls to report progress; raises :class:`Cancelled` once cancelled."""

    def __init__(self, job: "Job"):
        self._job = job
        self.done = 0
        self.total = 0

    def __call__(self, done: int | None = None, total: int | None = None, text: str | None = None) -> None:
        """Report ``done`` of ``total`` steps (default: one more step)."""
        if self._job.cancel_event.is_set():
            raise Cancelled()
        self.done = self.done + 1 if done is None else int(done)
        if total is not None:
            self.total = int(total)
        self._job.progress.emit(self.done, self.total, text or "")

    def deliver(self, item) -> None:
        """Hand a partial result (any object) to the GUI thread now (the job's ``partial`` signal)."""
        if self._job.cancel_event.is_set():
            raise Cancelled()
        self._job.partial.emit(item)

    @property
    def cancelled(self) -> bool:
        return self._job.cancel_event.is_set()


class Job(QObject):
    """One function run in its own thread.

    Parameters
    ----------
    name : str
        Shown in the status bar.
    fn : callable
        ``fn(*args, progress=Progress, **kwargs)`` if ``wants_progress``, else ``fn(*args, **kwargs)``.
    """

    progress = Signal(int, int, str)
    partial = Signal(object)
    finished = Signal(object)
    failed = Signal(str)
    cancelled = Signal()
    ended = Signal()

    def __init__(self, name: str, fn, *args, wants_progress: bool = False, **kwargs):
        super().__init__()
        self.name = name
        self._fn, self._args, self._kwargs = fn, args, kwargs
        self._wants_progress = wants_progress
        self.cancel_event = threading.Event()
        self.thread: QThread | None = None

    def cancel(self) -> None:
        self.cancel_event.set()

    @Slot()
    def run(self) -> None:
        try:
            kw = dict(self._kwargs)
            if self._wants_progress:
                kw["progress"] = Progress(self)
            result = self._fn(*self._args, **kw)
        except Cancelled:
            self.cancelled.emit()
        except WorkbenchError as exc:  # the library's messages name the file and the problem
            self.failed.emit(str(exc))
        except Exception as exc:  # noqa: BLE001 - a bug must reach the user's dialog, not kill the thread
            self.failed.emit(f"{type(exc).__name__}: {exc}\n\n{traceback.format_exc(limit=6)}")
        else:
            if self.cancel_event.is_set():
                self.cancelled.emit()
            else:
                self.finished.emit(result)
        finally:
            self.ended.emit()


class _Relay(QObject):
    """Lives on the GUI thread: the job's signals reach its slots queued, and it calls the callbacks there.

    (A plain Python callable connected to a signal from another thread may run in that thread; a
    bound slot of a GUI-thread QObject never does.)
    """

    def __init__(self, runner: "JobRunner", job: Job, callbacks: dict):
        super().__init__(runner)
        self.runner, self.job, self.callbacks = runner, job, callbacks

    @Slot(object)
    def on_finished(self, result) -> None:
        self._call("done", result)

    @Slot(str)
    def on_failed(self, message: str) -> None:
        self._call("error", message)

    @Slot(int, int, str)
    def on_progress(self, done: int, total: int, text: str) -> None:
        self._call("progress", done, total, text)

    @Slot(object)
    def on_partial(self, item) -> None:
        self._call("partial", item)

    @Slot()
    def on_cancelled(self) -> None:
        self._call("cancel")

    @Slot()
    def on_thread_finished(self) -> None:
        self.runner._forget(self)

    def _call(self, key: str, *args) -> None:
        fn = self.callbacks.get(key)
        if fn is not None:
            fn(*args)


class JobRunner(QObject):
    """Starts jobs in threads and keeps them alive until they end (create it on the GUI thread).

    ``busy`` tells whether any job runs; ``changed`` is emitted when one starts or ends.
    """

    changed = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        self._relays: list[_Relay] = []
        self.closed = False

    @property
    def jobs(self) -> list[Job]:
        return [r.job for r in self._relays]

    @property
    def busy(self) -> bool:
        return bool(self._relays)

    def running(self, name: str) -> Job | None:
        return next((j for j in self.jobs if j.name == name), None)

    def start(self, job: Job, *, on_done=None, on_error=None, on_progress=None, on_cancel=None,
              on_partial=None) -> Job:
        """Run ``job``; the callbacks run on the GUI thread. After :meth:`shutdown` nothing starts."""
        if self.closed:
            return job
        relay = _Relay(self, job, {"done": on_done, "error": on_error, "progress": on_progress,
                                   "cancel": on_cancel, "partial": on_partial})
        thread = QThread(self)
        job.thread = thread
        job.moveToThread(thread)
        job.finished.connect(relay.on_finished)
        job.failed.connect(relay.on_failed)
        job.progress.connect(relay.on_progress)
        job.cancelled.connect(relay.on_cancelled)
        job.partial.connect(relay.on_partial)
        # quit from the worker itself: a queued quit would wait for the GUI thread, which may be
        # blocked in shutdown()'s wait
        job.ended.connect(thread.quit, Qt.ConnectionType.DirectConnection)
        thread.finished.connect(relay.on_thread_finished)
        thread.started.connect(job.run)
        self._relays.append(relay)
        thread.start()
        self.changed.emit()
        return job

    def _forget(self, relay: _Relay) -> None:
        if relay in self._relays:
            self._relays.remove(relay)
        job = relay.job
        if job.thread is not None:
            job.thread.deleteLater()
            job.thread = None
        job.deleteLater()
        relay.deleteLater()
        self.changed.emit()

    def shutdown(self, wait_ms: int = 10000) -> None:
        """Start no more jobs, cancel the running ones and wait for their threads (closing the window).

        A thread must not outlive the window that owns it (Qt aborts), and queued results could
        otherwise start new jobs after the wait.
        """
        self.closed = True
        for j in self.jobs:
            j.cancel()
        for j in self.jobs:
            if j.thread is not None:
                j.thread.wait(wait_ms)
