"""Running a batch on Dask distributed: the cluster, the futures, the report.

Nothing here schedules, queues or retries by itself: Dask does. Each job is one future
(:func:`~workbench.batch.tasks.run_job`) with ``retries=``; a worker that dies mid-task has its task
moved to another worker by the scheduler (up to ``distributed.scheduler.allowed-failures`` deaths,
then :class:`distributed.KilledWorker`); results come back as they complete (``as_completed``).

Without a client or an address the batch starts a ``LocalCluster`` sized to the machine: one
single-threaded worker process per core, because the kernels inside a job use threads of their own,
limited to one per worker, and decoded frames kept on the C heap (:func:`~workbench.batch.tasks.prepare_worker`,
a worker plugin registered by :func:`prepare`, so it holds on any cluster). ``scheduler="tcp://host:port"`` (or ``$DASK_SCHEDULER_ADDRESS``) runs on an existing
cluster whose workers see the same files.
"""

from __future__ import annotations

import csv
import io
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

try:
    from distributed import Client, KilledWorker, LocalCluster, WorkerPlugin, as_completed
except ImportError as exc:  # pragma: no cover - the extra is missing
    raise ImportError("workbench batch needs Dask distributed: pip install 'workbench-faceedit[batch]'") from exc

from workbench.batch.tasks import FRAMES_TOPIC, is_done, run_job

__all__ = ["BatchReport", "run", "local_cluster", "prepare", "SCHEDULER_ENV"]

#: The environment variable naming a running scheduler (Dask's own).
SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
REPORT_FIELDS = ("name", "kind", "status", "reason", "frames", "seconds", "worker", "retries", "output")


@dataclass
class BatchReport:
    """What a batch did, one row per job.

    Attributes
    ----------
    rows : list of dict
        Per job: ``name``, ``kind``, ``status`` ("done", "skipped", "failed" or "cancelled"), ``reason``,
        ``frames``, ``seconds`` (on its worker), ``worker``, ``retries`` (worker deaths and retried
        errors) and ``output``.
    seconds : float
        Wall time of the whole batch.
    workers : int
        Workers the cluster had when the batch started.
    frames_reported : int
        Frames the workers reported while their jobs ran (the progress bar's count).
    """

    rows: list = field(default_factory=list)
    seconds: float = 0.0
    workers: int = 0
    frames_reported: int = 0

    def count(self, status: str) -> int:
        return sum(r["status"] == status for r in self.rows)

    @property
    def ok(self) -> bool:
        """No job failed or was cancelled."""
        return all(r["status"] in ("done", "skipped") for r in self.rows)

    def summary(self) -> str:
        frames = sum(int(r["frames"] or 0) for r in self.rows if r["status"] == "done")
        return (f"{len(self.rows)} jobs: {self.count('done')} done, {self.count('skipped')} skipped, "
                f"{self.count('failed')} failed" + (f", {self.count('cancelled')} cancelled"
                                                    if self.count("cancelled") else "")
                + f"; {frames} frames in {self.seconds:.1f} s on {self.workers} workers")

    def write(self, outdir: str | os.PathLike) -> tuple:
        """``batch_report.json`` and ``batch_report.csv`` in ``outdir`` (atomically); their paths."""
        from workbench.core.io import atomic_path

        outdir = Path(outdir)
        js, cs = outdir / "batch_report.json", outdir / "batch_report.csv"
        with atomic_path(js) as tmp:
            tmp.write_text(json.dumps({"seconds": self.seconds, "workers": self.workers, "jobs": self.rows},
                                      indent=1))
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=REPORT_FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(self.rows)
        with atomic_path(cs) as tmp:
            tmp.write_text(buf.getvalue())
        return js, cs


def local_cluster(n_workers: int | None = None, memory_limit: str | float | int = "auto"):
    """A ``LocalCluster`` of ``n_workers`` (default one per core) single-threaded worker processes."""
    n = n_workers or os.cpu_count() or 1
    # Any free port for the dashboard: a second batch (or a notebook's cluster) may hold Dask's default.
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, memory_limit=memory_limit,
                        dashboard_address=":0")


def _has_bokeh() -> bool:
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


#: The worker states a task is in while it runs: a plugin's ``transition`` from one of them is its end.
RUNNING_STATES = ("executing", "long-running")


class _WorkerSetup(WorkerPlugin):
    """Worker plugin: :func:`~workbench.batch.tasks.prepare_worker` on every worker, also those that join later,
    and :func:`~workbench.batch.tasks.release_free_memory` after each task."""

    name = "workbench-worker-setup"

    def setup(self, worker):
        from workbench.batch.tasks import prepare_worker

        prepare_worker()

    def transition(self, key, start, finish, **kwargs):
        if start in RUNNING_STATES:  # a task has ended: its free memory goes back
            from workbench.batch.tasks import release_free_memory

            release_free_memory()


def prepare(client) -> None:
    """Set up ``client``'s workers for workbench tasks (idempotent): one kernel thread each, frames kept on
    the heap (:func:`~workbench.batch.tasks.prepare_worker`)."""
    client.register_plugin(_WorkerSetup(), name=_WorkerSetup.name)


def _task_retries(dask_scheduler, keys, allowed):
    """(Scheduler side) per key: worker deaths while it ran, plus errors retried."""
    out = {}
    for k in keys:
        ts = dask_scheduler.tasks.get(k)
        out[k] = 0 if ts is None else int(ts.suspicious) + max(0, allowed - int(ts.retries or 0))
    return out


#: The event a nanny logs when it restarts its worker for going over the memory limit (Dask's own).
MEMORY_TOPIC = "worker-restart-memory"


def _failure(exc: BaseException, memory_deaths: list, limits: dict) -> str:
    """The reason a job failed, for the report; ``memory_deaths`` are the batch's :data:`MEMORY_TOPIC`
    events so far, ``limits`` the workers' memory limits (bytes) by address."""
    if not isinstance(exc, KilledWorker):
        return f"{type(exc).__name__}: {exc}"
    tries = exc.allowed_failures + 1
    last = getattr(exc.last_worker, "address", str(exc.last_worker))
    over = [e for e in memory_deaths if e.get("worker") == last]
    if over:
        rss = over[-1].get("rss", 0) / 2**20
        limit = limits.get(last) or max([v for v in limits.values() if v] or [0])  # a restarted worker's is new
        of = f" of its {limit / 2**20:.0f} MiB" if limit else ""
        return (f"over the worker memory limit: the worker running it reached {rss:.0f} MiB{of} and was "
                f"restarted by Dask, on each of {tries} tries "
                f"(give the workers more memory, --memory-limit, or cut the video with --chunk-frames)")
    return f"its worker died on each of {tries} tries (killed, or out of memory outside Dask's watch): {exc}"


def run(jobs: list, outdir: str | os.PathLike, client=None, *, scheduler: str | None = None,
        n_workers: int | None = None, memory_limit: str | float | int = "auto", retries: int = 1,
        progress: bool = True, report=print) -> BatchReport:
    """Run ``jobs`` on Dask and write their outputs and the report into ``outdir``.

    Parameters
    ----------
    jobs : list of Job
    outdir : path-like
        Outputs, their records and ``batch_report.json`` / ``.csv``. Created if missing.
    client : distributed.Client, optional
        Run on this client's cluster.
    scheduler : str, optional
        Else the address of a running scheduler (default ``$DASK_SCHEDULER_ADDRESS``); else a
        :func:`local_cluster` of ``n_workers`` with ``memory_limit`` each, closed at the end.
    retries : int
        How often Dask retries a task that raised (a bad input does not raise: it fails its job).
    progress : bool
        A progress bar over jobs (and frames done) on stderr.
    report : callable
        Where the lines about the cluster go (default ``print``).

    Returns
    -------
    BatchReport
        Also written to ``outdir``. Jobs whose outputs are up to date are ``skipped``.

    Raises
    ------
    InputFileError
        Before any work: an output would be one of the inputs, two jobs would write one file, or
        ``outdir`` cannot be written.
    KeyboardInterrupt
        After cancelling the futures (outputs are atomic: nothing partial has a final name) and
        writing the report, with the unfinished jobs ``cancelled``.
    """
    from workbench.core.io import check_outputs

    t_start = time.perf_counter()
    outdir = Path(outdir)
    # Before any cluster or work: no output is an input, and the folder can be written (docs/safety.md).
    check_outputs([outdir / "batch_report.json", outdir / "batch_report.csv"]
                  + [o for job in jobs for o in job.outputs(outdir)],
                  [p for job in jobs for p in job.inputs.values()])
    outdir.mkdir(parents=True, exist_ok=True)
    cluster = None
    address = scheduler or os.environ.get(SCHEDULER_ENV)
    if client is None:
        if address:
            client = Client(address)
        else:
            cluster = local_cluster(n_workers, memory_limit)
            client = Client(cluster)
    own_client = cluster is not None or address
    try:
        prepare(client)
        workers = client.scheduler_info().get("workers", {})
        n_workers = len(workers)
        limits = {a: w.get("memory_limit") for a, w in workers.items()}
        if _has_bokeh() and client.dashboard_link:
            report(f"dask dashboard: {client.dashboard_link}")
        rows, todo = {}, []
        for job in jobs:
            base = {"name": job.name, "kind": job.kind, "output": str(job.output(outdir)), "retries": 0,
                    "worker": "", "frames": 0, "seconds": 0.0, "reason": ""}
            if is_done(job, outdir):
                rows[job.name] = dict(base, status="skipped", reason="up to date")
            else:
                rows[job.name] = dict(base, status="cancelled", reason="not finished")
                todo.append(job)
        futures = {client.submit(run_job, job, str(outdir), key=f"workbench-{job.kind}-{job.name}-{time.time_ns()}",
                                 retries=retries, pure=False): job for job in todo}
        bar = _bar(len(jobs), progress, "jobs", "job")
        bar.update(len(jobs) - len(todo))
        frame_bar = _bar(None, progress, "frames", "frame")
        seen = {"frames": 0}

        def on_frames(event):  # a worker's FrameCounter: frames done so far, while its job runs
            seen["frames"] += int(event[1]["frames"])
            frame_bar.update(int(event[1]["frames"]))

        client.subscribe_topic(FRAMES_TOPIC, on_frames)
        memory_deaths = []  # the nannies' restarts of workers over the memory limit, during this batch
        client.subscribe_topic(MEMORY_TOPIC, lambda event: memory_deaths.append(event[1]))
        frames = 0
        try:
            for fut in as_completed(list(futures)):
                job = futures[fut]
                row = rows[job.name]
                if fut.status == "finished":
                    row.update({k: v for k, v in fut.result().items() if k in REPORT_FIELDS})
                else:
                    exc = fut.exception()
                    if isinstance(exc, KilledWorker):
                        time.sleep(0.2)  # the nanny's event may come just after the scheduler gave up
                    row.update(status="failed", reason=_failure(exc, memory_deaths, limits))
                row["retries"] = client.run_on_scheduler(_task_retries, keys=[fut.key], allowed=retries)[fut.key]
                frames += int(row["frames"] or 0)
                bar.set_postfix_str(f"{frames} frames", refresh=False)
                bar.update(1)
                fut.release()
            # The workers' last frame events travel apart from their results: let them arrive (at most 1 s).
            settle = time.perf_counter() + 1.0
            while seen["frames"] < frames and time.perf_counter() < settle:
                time.sleep(0.02)
        except KeyboardInterrupt:
            client.cancel(list(futures))
            raise
        finally:
            client.unsubscribe_topic(FRAMES_TOPIC)
            client.unsubscribe_topic(MEMORY_TOPIC)
            frame_bar.close()
            bar.close()
            result = BatchReport([rows[j.name] for j in jobs], time.perf_counter() - t_start, n_workers,
                                 frames_reported=seen["frames"])
            result.write(outdir)
    finally:
        if own_client:
            client.close()
        if cluster is not None:
            cluster.close()
    return result


def _bar(total: int | None, enabled: bool, desc: str, unit: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True, disable=not enabled)
