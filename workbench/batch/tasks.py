"""The work of one job, as a worker runs it, and the record that makes a rerun skip it.

Each task is a plain function of a :class:`~workbench.batch.manifest.Job` and the output folder, so
that Dask can send it to any worker. It writes its outputs atomically (the stage functions' own
temporary-name-then-rename) and then, also atomically, a record beside the main output:
``{name}.<kind>.record.json`` with the checksums of its inputs, its settings and the software version.
A rerun whose record matches skips the job; a changed input or setting redoes it.

A bad input (corrupt, unreadable, faceless video; a broken edit file) is the job's own failure: the
task returns ``status="failed"`` with the reason instead of raising, so Dask does not retry what
cannot succeed. An unexpected exception does raise, and Dask's ``retries=`` tries it again.
"""

from __future__ import annotations

import functools
import json
import os
import time
from pathlib import Path

from workbench import __version__
from workbench.batch.manifest import Job
from workbench.core.errors import WorkbenchError

__all__ = ["RECORD_FORMAT", "FRAMES_TOPIC", "FrameCounter", "record_path", "is_done", "run_job", "limit_threads",
           "keep_frame_memory", "prepare_worker", "worker_detector"]

RECORD_FORMAT = "workbench.batch_record"
RECORD_VERSION = 1
#: The Dask event topic on which tasks report frames done (the client's progress bar subscribes to it).
FRAMES_TOPIC = "workbench-frames"


class FrameCounter:
    """A per-frame callback that tells the client every ``every`` frames (a Dask worker event on
    :data:`FRAMES_TOPIC`; nothing outside a worker)."""

    def __init__(self, job: str, every: int = 25):
        try:
            from distributed import get_worker

            self._worker = get_worker()
        except (ImportError, ValueError):
            self._worker = None
        self.job, self.every, self._pending = job, every, 0

    def __call__(self, *_) -> None:
        self._pending += 1
        if self._pending >= self.every:
            self.flush()

    def flush(self) -> None:
        if self._worker is not None and self._pending:
            self._worker.log_event(FRAMES_TOPIC, {"job": self.job, "frames": self._pending})
        self._pending = 0


def record_path(job: Job, outdir: str | os.PathLike) -> Path:
    """Where the record of ``job`` lives in ``outdir`` (the last of :meth:`Job.outputs`)."""
    return job.outputs(outdir)[-1]


def _stamp(path: str) -> dict:
    """A file's size and modification time: when both are unchanged its checksum is taken as unchanged."""
    st = os.stat(path)
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _fingerprint(job: Job, known: dict | None = None) -> tuple:
    """What the outputs of ``job`` depend on (its inputs' checksums, its settings, the software), and
    its inputs' stamps.

    An input whose path, size and modification time are those of ``known`` (a record's) keeps that
    record's checksum without being read again, as rsync's quick check does: a batch over an hour of
    footage does not hash gigabytes to find that nothing changed. Any other input is hashed.
    """
    from workbench.core.io import file_checksum

    known = known or {}
    inputs, stamps = {}, {}
    for role, p in sorted(job.inputs.items()):
        stamps[role] = _stamp(p)
        old = known.get("inputs", {}).get(role, {})
        same = old.get("path") == p and known.get("stamps", {}).get(role) == stamps[role]
        inputs[role] = {"path": p, "checksum": old["checksum"] if same and "checksum" in old else file_checksum(p)}
    return ({"format": RECORD_FORMAT, "version": RECORD_VERSION, "software": __version__, "kind": job.kind,
             "inputs": inputs, "settings": job.settings}, stamps)


def is_done(job: Job, outdir: str | os.PathLike) -> bool:
    """Whether ``job``'s output exists with a record of the same inputs and settings (a rerun skips it).

    Inputs are compared by checksum; one whose size and modification time are unchanged since the
    record is not read again (:func:`_fingerprint`). An input that cannot be read is not done: the job
    then runs, and fails with the reason.
    """
    rec, out = record_path(job, outdir), job.output(outdir)
    if not (rec.exists() and out.exists()):
        return False
    try:
        old = json.loads(rec.read_text())
        now, _ = _fingerprint(job, old if isinstance(old, dict) else None)
    except (OSError, ValueError, TypeError, AttributeError):
        return False
    return {k: old.get(k) for k in now} == now


def _write_record(job: Job, outdir, info: dict) -> None:
    from workbench.core.io import atomic_path

    now, stamps = _fingerprint(job)
    with atomic_path(record_path(job, outdir)) as tmp:
        tmp.write_text(json.dumps(dict(now, stamps=stamps, result=info), indent=1))


def limit_threads(n: int = 1) -> None:
    """One thread per worker process for the kernels inside (numba, OpenCV; BLAS and OpenMP through
    the environment Dask's nanny sets, ``distributed.nanny.pre-spawn-environ``): a worker per core
    then uses each core once."""
    import cv2
    import numba

    cv2.setNumThreads(n)
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))


#: Allocations below this many bytes come from (and go back to) the heap: a 1080p frame is 6 MB.
FRAME_HEAP_BYTES = 32 << 20


def keep_frame_memory(limit: int = FRAME_HEAP_BYTES) -> bool:
    """Let the C heap keep freed video frames for the next one (glibc only; ``False`` elsewhere).

    Dask's nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536``, so that they give memory back
    to the system. Setting that fixes glibc's mmap threshold at 128 KiB, and then every decoded frame
    (2.7 MB at 720p) is a fresh ``mmap`` whose pages the kernel zeroes: decoding d13 took 1.9x as long
    on a worker as in a plain process. Raising both thresholds to ``limit`` keeps frames on the heap,
    while memory above ``limit`` at its top is still returned.
    """
    mallopt = _glibc("mallopt")
    if mallopt is None:
        return False
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h
    return bool(mallopt(M_MMAP_THRESHOLD, int(limit))) and bool(mallopt(M_TRIM_THRESHOLD, int(limit)))


def release_free_memory() -> bool:
    """Give the C heap's free pages back to the system (glibc's ``malloc_trim``); ``False`` on another C library.

    A worker calls it after each task. Within a task the heap keeps freed frames for the next one
    (:func:`keep_frame_memory`); between tasks what the last task left free, in the middle of the heap
    where no threshold trims it, would otherwise stay resident and add to every later task's peak, so
    that a worker's peak crept up with the number of chunks it had run.
    """
    trim = _glibc("malloc_trim")
    if trim is None:
        return False
    trim(0)  # its result says whether any page went back, not whether the call worked
    return True


@functools.lru_cache(maxsize=None)
def _glibc(name: str):
    """glibc's function ``name`` through ctypes, or None (another C library)."""
    import ctypes
    import ctypes.util

    try:
        return getattr(ctypes.CDLL(ctypes.util.find_library("c")), name)
    except (OSError, AttributeError, TypeError):
        return None


def prepare_worker() -> None:
    """What every worker process does once, on any cluster: one kernel thread, frames kept on the heap."""
    limit_threads(1)
    keep_frame_memory()


@functools.lru_cache(maxsize=None)
def worker_detector(name: str | None):
    """This process's landmark detector ``name`` (None: the default), made once.

    Loading dlib's predictor takes 0.8 s, as long as tracking 150 frames, and a worker runs many tasks.
    Sharing one is safe: detectors keep no state between calls (the tracker passes ``previous``), and
    a worker runs one task at a time.
    """
    from workbench.fitting.fit_video import as_detector

    return as_detector(name)


def _fit_video(video: str, frames: tuple | None, chunk: int | None, detector: str | None, output: Path, model=None,
               progress=None) -> dict:
    """Fit ``video`` into the Performance file ``output``: in chunks across the workers when it is longer
    than ``chunk`` frames. Its ``frames`` and ``fitted`` counts."""
    from workbench.core.io import check_frame_range
    from workbench.fitting.fit_video import fit_file
    from workbench.video.io import open_frames

    start, stop = check_frame_range(video, frames, open_frames(video).frame_count)
    if chunk and stop - start > chunk:
        # A long video: its chunks are sub-tasks on the other workers; this task waits outside the pool.
        from distributed import worker_client

        from workbench.batch.chunks import fit_chunked

        with worker_client() as client:
            done = fit_chunked(client, video, output, frames=frames, chunk_frames=chunk, detector=detector)
        return {"frames": done["frames"], "fitted": done["fitted"]}
    perf = fit_file(video, frames=frames, detector=worker_detector(detector), model=model,
                    on_frame=progress)[0].performance
    perf.save(output)
    return {"frames": int(perf.n_frames), "fitted": int(perf.valid.sum())}


def _fit(job: Job, outdir: Path, progress) -> dict:
    frames = tuple(job.settings["frames"]) if job.settings.get("frames") else None
    return _fit_video(job.inputs["video"], frames, job.settings.get("chunk_frames"), job.settings.get("detector"),
                      job.output(outdir), progress=progress)


def _edit(job: Job, outdir: Path, progress) -> dict:
    from workbench.core.io import file_checksum
    from workbench.fitting.performance import PerformanceFile
    from workbench.model.sfm import load_model
    from workbench.render.compose import RenderSettings
    from workbench.render.video_render import render_video
    from workbench.sketch.sketch_edit import map_strokes
    from workbench.sketch.strokes import load_sketch
    from workbench.transfer.identity_edit import edit_identity, load_identity_edit
    from workbench.video.io import open_frames

    model = load_model()
    video = job.inputs["video"]
    chunk = job.settings.get("chunk_frames")
    if "performance" in job.inputs:
        perf_path = Path(job.inputs["performance"])
    else:  # fit first, and keep the fit: a rerun of another edit of this video can use it
        perf_path = job.path(outdir, ".perf.npz")
        _fit_video(video, None, chunk, job.settings.get("detector"), perf_path, model, progress=progress)
    # The Performance stays on disk: the sketch needs the rows up to its frame, a chunk its own rows.
    pf = PerformanceFile(perf_path, model_checksum=model.checksum)
    if "strokes" in job.inputs:
        t0 = load_sketch(job.inputs["strokes"]).frame
        head = pf.rows(0, t0 + 1) if 0 <= t0 < pf.n_frames else pf  # out of range: map_strokes refuses it
        sketch = map_strokes(head, job.inputs["strokes"], job.settings.get("frame"), performance_path=perf_path)
        edit = edit_identity(head, sketch, model.boundary_loop,
                             meta={"sketch": job.inputs["strokes"]})  # the sketch carries the Performance's checksum
        edit.save(job.path(outdir, ".identity.npz"))
    else:
        edit = load_identity_edit(job.inputs["edit"], performance_checksum=file_checksum(perf_path), model=model)
    out = job.output(outdir)
    if chunk and pf.n_frames > chunk:
        # A long video: its chunks render on the other workers; this task waits outside the pool.
        from distributed import worker_client

        from workbench.batch.chunks import render_chunked

        with worker_client() as client:
            done = render_chunked(client, video, perf_path, edit, out, chunk_frames=chunk, mode=job.settings["mode"],
                                  background=job.settings["background"])
    else:
        summary = render_video(open_frames(video), pf.read(), out, texcoords=model.texcoords, edit=edit,
                               settings=RenderSettings(mode=job.settings["mode"]),
                               background=job.settings["background"], progress=progress)
        done = {"frames": summary.frames, "edited": summary.edited}
    if job.settings.get("side_by_side"):
        from workbench.video.side_by_side import side_by_side

        side_by_side(video, out, job.path(outdir, ".side_by_side.mp4"), None)
    return {"frames": int(done["frames"]), "edited": int(done["edited"])}


def run_job(job: Job, outdir: str | os.PathLike) -> dict:
    """Do ``job`` (on a worker): its outputs and record in ``outdir``; what happened.

    Returns
    -------
    dict
        ``status`` ("done" or "failed"), ``reason`` ("" when done), ``frames``, ``seconds``,
        ``worker`` (the worker's address, or the process id outside Dask) and the kind's own counts.
    """
    outdir = Path(outdir)
    t0 = time.perf_counter()
    try:
        from distributed import get_worker

        worker = get_worker().address
    except (ImportError, ValueError):
        worker = f"pid {os.getpid()}"
    counter = FrameCounter(job.name)
    try:
        info = {"fit": _fit, "edit": _edit}[job.kind](job, outdir, counter)
    except WorkbenchError as exc:  # the input's own fault: no retry can help
        return {"status": "failed", "reason": str(exc), "frames": 0, "seconds": time.perf_counter() - t0,
                "worker": worker}
    counter.flush()
    info.update(status="done", reason="", seconds=time.perf_counter() - t0, worker=worker)
    _write_record(job, outdir, info)
    return info
