"""Batches on a real Dask LocalCluster with 2 worker processes (docs/batch.md)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from conftest import DATA  # noqa: E402
from workbench.batch import Job, fit_jobs, load_manifest, run  # noqa: E402
from workbench.fitting.performance import load_performance  # noqa: E402

D18, D13 = DATA / "videos" / "liveportrait_d18.mp4", DATA / "videos" / "liveportrait_d13.mp4"


@pytest.fixture(scope="module")
def client():
    from workbench.batch import local_cluster

    with local_cluster(2, memory_limit="3GiB") as cluster, distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """A manifest of three clips: d18 and d13 (30 frames each) and a corrupt file."""
    d = tmp_path_factory.mktemp("clips")
    (d / "broken.mp4").write_bytes(D18.read_bytes()[:50_000])  # the header and a little more: undecodable
    (d / "jobs.csv").write_text(f"video,name,frames\n{D18},d18,0:30\n{D13},d13,0:30\nbroken.mp4,,\n")
    return d


@pytest.fixture(scope="module")
def first_run(client, clips, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch_out")
    return out, run(load_manifest(clips / "jobs.csv", "fit"), out, client, progress=False)


def test_a_corrupt_clip_fails_its_own_job_and_the_others_complete(first_run):
    out, report = first_run
    status = {r["name"]: (r["status"], r["frames"]) for r in report.rows}
    assert status == {"d18": ("done", 30), "d13": ("done", 30), "broken": ("failed", 0)}
    broken = next(r for r in report.rows if r["name"] == "broken")
    assert "broken.mp4" in broken["reason"] and not (out / "broken.perf.npz").exists()
    assert not report.ok and report.workers == 2
    assert report.frames_reported == 60  # the progress bar's frame count, from the workers as they tracked
    for name in ("d18", "d13"):
        perf = load_performance(out / f"{name}.perf.npz")
        assert perf.n_frames == 30 and perf.valid.all()
    # The report, as JSON and CSV, names each job's status, reason, frames, seconds, worker and retries.
    doc = json.loads((out / "batch_report.json").read_text())
    assert [j["status"] for j in doc["jobs"]] == ["done", "done", "failed"]
    assert all(j["worker"].startswith("tcp://127.0.0.1:") for j in doc["jobs"])
    header = (out / "batch_report.csv").read_text().splitlines()[0]
    assert header == "name,kind,status,reason,frames,seconds,worker,retries,output"
    assert not list(out.glob(".*.part*"))  # nothing left half-written


def test_a_rerun_skips_finished_work_and_redoes_what_changed(client, clips, first_run, tmp_path):
    out, _ = first_run
    jobs = load_manifest(clips / "jobs.csv", "fit")
    again = run(jobs, out, client, progress=False)
    assert [r["status"] for r in again.rows] == ["skipped", "skipped", "failed"]
    before = (out / "d18.perf.npz").stat().st_mtime_ns
    # Another frame range for d18: its output is redone; d13's stays.
    changed = [Job(j.kind, j.name, j.inputs, {"frames": [0, 20]}) if j.name == "d18" else j for j in jobs[:2]]
    third = run(changed, out, client, progress=False)
    assert [r["status"] for r in third.rows] == ["done", "skipped"]
    assert load_performance(out / "d18.perf.npz").n_frames == 20
    assert (out / "d18.perf.npz").stat().st_mtime_ns != before


def test_the_command_line_exits_non_zero_when_a_job_failed(clips, tmp_path):
    import subprocess

    r = subprocess.run(["workbench", "batch", "fit", str(clips / "broken.mp4"), "-o", str(tmp_path), "--workers", "1"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    assert "broken: failed:" in r.stdout and "1 jobs: 0 done, 0 skipped, 1 failed" in r.stdout


def test_a_killed_worker_has_its_task_retried_and_the_output_is_unchanged(client, first_run, tmp_path):
    """One worker process of the cluster is killed (SIGKILL, by its pid) while it fits d13; the scheduler
    moves the task to the other worker, the batch completes, and the Performance equals the undisturbed one."""
    out0, _ = first_run
    job = fit_jobs([D13], frames=(0, 30))[0]
    result = {}
    t = threading.Thread(target=lambda: result.update(report=run([job], tmp_path, client, progress=False)))
    t.start()
    victim, deadline = None, time.time() + 60
    while victim is None and time.time() < deadline:
        busy = [w for w, tasks in client.processing().items() if tasks]
        if busy:
            victim = busy[0]
        time.sleep(0.05)
    assert victim is not None, "the task never started"
    time.sleep(0.2)  # inside the job: on a fast machine its 30 frames track and fit in about a second
    pid = client.run(os.getpid, workers=[victim])[victim]
    os.kill(pid, signal.SIGKILL)
    t.join(timeout=240)
    assert not t.is_alive()
    row = result["report"].rows[0]
    assert row["status"] == "done" and row["retries"] >= 1 and row["worker"] != victim, row
    a, b = load_performance(out0 / "d13.perf.npz"), load_performance(tmp_path / "liveportrait_d13.perf.npz")
    np.testing.assert_array_equal(a.landmarks, b.landmarks)
    np.testing.assert_allclose(a.fitted_landmarks, b.fitted_landmarks, atol=1e-9, equal_nan=True)
    np.testing.assert_allclose(a.identity, b.identity, atol=1e-12)


def test_two_terminal_dask_scheduler_and_worker_on_loopback(tmp_path):
    """docs/batch.md's cluster example as written: `dask scheduler`, `dask worker`, then `--scheduler`."""
    import socket
    import subprocess

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen(["dask", "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", ":0"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen(["dask", "worker", address, "--nworkers", "2", "--nthreads", "1"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with distributed.Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=120)
        r = subprocess.run(["workbench", "batch", "fit", str(D18), "-o", str(tmp_path), "--frames", "0:10",
                            "--scheduler", address], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        assert "1 jobs: 1 done, 0 skipped, 0 failed; 10 frames" in r.stdout and "on 2 workers" in r.stdout
        assert load_performance(tmp_path / "liveportrait_d18.perf.npz").n_frames == 10
    finally:
        for p in procs[::-1]:
            p.terminate()
            p.wait(timeout=30)


def test_an_edit_job_fits_sketches_transfers_and_renders_the_whole_video(client, tmp_path):
    """A manifest row with a stroke file: the job fits d18, maps the demo strokes on frame 40, transfers
    them and renders every frame (and the side-by-side video); a rerun skips it."""
    from workbench.core.paths import demo_strokes
    from workbench.video.io import open_frames

    manifest = tmp_path / "edits.json"
    manifest.write_text(json.dumps([{"video": str(D18), "name": "d18", "strokes": str(demo_strokes()),
                                     "frame": 40, "background": "none", "side_by_side": True}]))
    out = tmp_path / "out"
    report = run(load_manifest(manifest, "edit"), out, client, progress=False)
    row = report.rows[0]
    assert row["status"] == "done", row
    src, edited = open_frames(D18), open_frames(out / "d18.edited.mp4")
    assert (edited.frame_count, edited.width, edited.height) == (src.frame_count, src.width, src.height)
    assert row["frames"] == src.frame_count and open_frames(out / "d18.side_by_side.mp4").width == 2 * src.width
    assert (out / "d18.perf.npz").exists() and (out / "d18.identity.npz").exists()
    # The mouth region changed at frame 40, the far corner did not (the edit is the face's).
    a, b = src.read(40).astype(int), edited.read(40).astype(int)
    assert np.abs(a[300:360, 190:290] - b[300:360, 190:290]).mean() > 3.0
    assert np.abs(a[:40, :40] - b[:40, :40]).mean() < 2.0
    assert run(load_manifest(manifest, "edit"), out, client, progress=False).rows[0]["status"] == "skipped"


def test_a_chunked_fit_agrees_with_the_single_process_fit(client, tmp_path):
    """d13 (352 frames) in chunks of 100 on 2 workers, against fit_file in one process."""
    from workbench.batch.chunks import chunk_ranges, fit_chunk, fit_chunked
    from workbench.fitting.fit import fit_frames, fit_identity
    from workbench.fitting.fit_video import fit_file
    from workbench.model.expressions import expression_basis
    from workbench.model.sfm import load_model

    done = fit_chunked(client, D13, tmp_path / "d13.perf.npz", chunk_frames=100)
    chunked = load_performance(tmp_path / "d13.perf.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d13.perf.npz"]  # the chunks' files are gone
    whole = fit_file(D13)[0].performance
    assert chunked.n_frames == whole.n_frames == done["frames"] == 352
    assert chunked.meta["chunks"] == done["chunks"] == [[0, 100], [100, 200], [200, 300], [300, 352]]
    # The keyframes are chosen over the whole video, as one process chooses them.
    assert len(chunked.meta["keyframes"]) == len(whole.meta["keyframes"])
    assert chunked.meta["detections"] >= whole.meta["detections"]  # each chunk starts with a detection
    # Both detectors' trackers start afresh in each chunk, so the identity moves a little (measured: 0.11
    # standard deviations at most, 0.06 with dlib alone; 0.14 mm per vertex after alignment).
    from workbench.evaluate.fit3d import identity_error

    moved = identity_error(chunked.identity_vertices, whole.identity_vertices)["mean_mm"]
    print(f"chunked against whole identity: {np.abs(chunked.identity - whole.identity).max():.3f} sd, {moved:.3f} mm")
    assert chunked.valid.all() and np.abs(chunked.identity - whole.identity).max() < 0.2 and moved < 0.2
    # The fit of a chunk, started 10 frames early and ended 10 frames late (for the backward pass), is the
    # fit of the whole video with the same identity and landmarks (measured: 5e-6 px mean, 0.0006 px max;
    # without the 10 frames after, 0.004 px mean and 1.03 px max at a chunk's last frame).
    model = load_model()
    basis = expression_basis(model, "extended")
    ident = fit_identity(model, basis, whole.landmarks, whole.valid, whole.image_size, confidence=whole.confidence)
    ref = fit_frames(model, basis, ident, whole.landmarks, whole.valid)["fitted_landmarks"]
    rows = [(max(0, a - 10), min(b + 10, 352), a, b) for a, b in chunk_ranges(0, 352, 100)]
    parts = np.concatenate([fit_chunk(ident, whole.landmarks[a0:b0], whole.valid[a0:b0], (a - a0, b - a0))
                            ["fitted_landmarks"] for a0, b0, a, b in rows])
    d = np.linalg.norm(parts - ref, axis=2)
    assert np.nanmean(d) < 0.01 and np.nanmax(d) < 0.05
    # The tracker is recursive: started afresh on a chunk it follows a path of its own, at the tracker's own
    # noise level (measured 1.70 px mean against the one-process track; d13's outer-eye-corner distance is
    # about 240 px).
    dt = np.linalg.norm(chunked.fitted_landmarks - whole.fitted_landmarks, axis=2)
    assert np.nanmean(dt) < 2.5
    # No jump at a chunk border beyond the video's own frame-to-frame motion there.
    motion = lambda p: np.nanmean(np.linalg.norm(np.diff(p.fitted_landmarks, axis=0), axis=2), axis=1)
    mc, mw = motion(chunked), motion(whole)
    for border in (100, 200, 300):
        assert mc[border - 1] <= 1.25 * mw[border - 1] + 0.5, (border, mc[border - 1], mw[border - 1])


def test_a_chunked_fit_tracked_by_mediapipe_takes_dlib_as_the_identity_companion(client, tmp_path):
    """As in one process (companion_detector): tracked by MediaPipe, the chunks track dlib beside it and the
    identity is fitted to the mean of both, with each detector's own offsets."""
    from workbench.batch.chunks import fit_chunked
    from workbench.fitting.fit_video import fit_file

    fit_chunked(client, D18, tmp_path / "d18.perf.npz", frames=(0, 80), chunk_frames=40, detector="mediapipe")
    chunked = load_performance(tmp_path / "d18.perf.npz")
    whole = fit_file(D18, frames=(0, 80), detector="mediapipe")[0].performance
    assert chunked.meta["identity_detectors"] == whole.meta["identity_detectors"] == ["mediapipe", "dlib"]
    print(f"chunked against whole identity: {np.abs(chunked.identity - whole.identity).max():.3f} sd")
    assert chunked.valid.all() and np.abs(chunked.identity - whole.identity).max() < 0.2


def test_a_batch_fit_job_over_chunk_frames_is_fitted_in_chunks(client, tmp_path):
    job = Job("fit", "d13", {"video": str(D13)}, {"chunk_frames": 150})
    report = run([job], tmp_path, client, progress=False)
    assert report.rows[0]["status"] == "done", report.rows
    perf = load_performance(tmp_path / "d13.perf.npz")
    assert perf.n_frames == 352 and perf.meta["chunks"] == [[0, 150], [150, 300], [300, 352]]


def test_a_chunked_render_has_the_frames_fps_and_audio_of_its_input(client, tmp_path):
    """d18 (216 frames, with audio) fitted and rendered in chunks of 80 on 2 workers, the segments joined
    without re-encoding: the frame count, fps and audio are the input's, and the picture is the one-process
    render's but for the background anchors' fresh start at each chunk."""
    from workbench.core.paths import demo_strokes
    from workbench.fitting.performance import load_performance
    from workbench.model.sfm import load_model
    from workbench.render.video_render import render_video
    from workbench.transfer.identity_edit import load_identity_edit
    from workbench.video.encode import has_audio
    from workbench.video.io import open_frames

    job = Job("edit", "d18", {"video": str(D18), "strokes": str(demo_strokes())},
              {"frame": 40, "background": "warp", "mode": "direct", "side_by_side": False, "chunk_frames": 80})
    report = run([job], tmp_path, client, progress=False)
    assert report.rows[0]["status"] == "done", report.rows
    src, out = open_frames(D18), open_frames(tmp_path / "d18.edited.mp4")
    assert (out.frame_count, out.fps, out.width, out.height) == (216, src.fps, src.width, src.height)
    assert has_audio(D18) and has_audio(tmp_path / "d18.edited.mp4")
    assert not list(tmp_path.glob(".d18.edited.chunk*"))  # the segments are gone
    perf = load_performance(tmp_path / "d18.perf.npz")
    assert perf.meta["chunks"] == [[0, 80], [80, 160], [160, 216]]
    model = load_model()
    edit = load_identity_edit(tmp_path / "d18.identity.npz")
    render_video(open_frames(D18), perf, tmp_path / "one.mp4", texcoords=model.texcoords, edit=edit)
    one = open_frames(tmp_path / "one.mp4")
    for t in (40, 80, 81, 200):  # inside a chunk, at two chunk starts, late
        a, b = one.read(t).astype(float), out.read(t).astype(float)
        psnr = 10 * np.log10(255 ** 2 / max(np.mean((a - b) ** 2), 1e-9))
        print(f"frame {t}: chunked vs one-process render PSNR {psnr:.1f} dB")
        assert psnr > 30, (t, psnr)


def test_a_batch_refuses_to_write_over_an_input_or_into_an_unwritable_folder(clips, tmp_path):
    """Before any cluster starts: an output that is an input, or a folder that cannot be written, is refused
    naming it, with exit code 2 and nothing written (docs/safety.md)."""
    import shutil
    import subprocess

    from workbench.core.errors import InputFileError

    # A manifest whose edit job's identity edit is where the job would write its own identity edit.
    edit_in = tmp_path / "d18.identity.npz"
    edit_in.write_bytes(b"an identity edit the user keeps")
    job = Job("edit", "d18", {"video": str(D18), "strokes": str(edit_in)}, {})
    t0 = time.perf_counter()
    with pytest.raises(InputFileError, match="is the same file as the input"):
        run([job], tmp_path, progress=False)
    assert time.perf_counter() - t0 < 5 and edit_in.read_bytes() == b"an identity edit the user keeps"
    r = subprocess.run(["workbench", "batch", "fit", str(clips / "broken.mp4"), "-o", str(clips / "broken.mp4")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "is a file, not a folder" in r.stderr and "Traceback" not in r.stderr
    if shutil.which("chattr") is None:
        pytest.skip("chattr is not available")
    locked = tmp_path / "locked"
    locked.mkdir()
    if subprocess.run(["chattr", "+i", str(locked)]).returncode != 0:
        pytest.skip("chattr +i is not available on this file system")
    try:
        r = subprocess.run(["workbench", "batch", "fit", str(D18), "-o", str(locked / "out")],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "cannot be written" in r.stderr and "Traceback" not in r.stderr
        assert not any(locked.iterdir())
    finally:
        subprocess.run(["chattr", "-i", str(locked)])


_FRAGMENT = """
import numpy as np
from workbench.batch.tasks import keep_frame_memory, release_free_memory
from workbench.stream.process_stats import _proc_status_mb
keep_frame_memory()  # as on a worker: 1 MiB blocks come from the heap
big, pins = [], []
for _ in range(160):  # each block pinned below the heap's top by a block allocated after it
    big.append(np.ones(1 << 20, np.uint8))
    pins.append(np.ones(64 << 10, np.uint8))
del big
freed = _proc_status_mb("VmRSS")
called = release_free_memory()
print(freed, _proc_status_mb("VmRSS"), called)
"""


def _count_releases() -> None:
    """(On a worker) count the calls of ``release_free_memory`` from now on (the plugin looks it up at each call)."""
    from workbench.batch import tasks

    real = tasks.release_free_memory

    def counted():
        counted.n += 1
        return real()

    counted.n = 0
    tasks.release_free_memory = counted


def _releases() -> int:
    from workbench.batch import tasks

    return tasks.release_free_memory.n


def test_a_worker_gives_the_free_heap_back_after_each_task(client):
    """What a task frees in the middle of the heap, where no threshold trims it, leaves the process's
    resident memory with ``release_free_memory`` (glibc's malloc_trim), and every worker calls it after
    each task, instead of carrying the free pages into every later task's memory."""
    import subprocess
    import sys

    from workbench.batch.engine import prepare

    out = subprocess.run([sys.executable, "-c", _FRAGMENT], capture_output=True, text=True, check=True)
    freed, trimmed, called = out.stdout.split()
    assert called == "True" and float(freed) - float(trimmed) > 140, out.stdout  # of the 160 MiB freed
    prepare(client)
    worker = sorted(client.scheduler_info()["workers"])[0]
    client.run(_count_releases, workers=[worker])
    futures = [client.submit(np.ones, k + 1, workers=[worker], pure=False) for k in range(3)]
    distributed.wait(futures)
    del futures
    assert client.run(_releases, workers=[worker])[worker] >= 3


def test_is_done_hashes_an_input_again_only_when_its_size_or_time_changed(tmp_path, monkeypatch):
    """The quick check: an unchanged input (size and mtime) is not read; a touched one is hashed again and
    still done when its content is the same; a changed one is not done."""
    import workbench.core.io as wio
    from workbench.batch import tasks

    video = tmp_path / "clip.mp4"
    video.write_bytes(b"frames" * 1000)
    job = Job("fit", "clip", {"video": str(video)}, {"frames": [0, 10]})
    out = tmp_path / "out"
    out.mkdir()
    job.output(out).write_bytes(b"a performance")
    tasks._write_record(job, out, {"frames": 10})
    reads = []
    real = wio.file_checksum
    monkeypatch.setattr(wio, "file_checksum", lambda p: reads.append(p) or real(p))
    assert tasks.is_done(job, out) and reads == []
    os.utime(video, ns=(time.time_ns(), time.time_ns() + 10**9))  # touched, same content
    assert tasks.is_done(job, out) and reads == [str(video)]
    video.write_bytes(b"FRAMES" * 1000)  # same size, new content, new time
    assert not tasks.is_done(job, out)
    assert not tasks.is_done(Job("fit", "clip", job.inputs, {"frames": [0, 11]}), out)  # another setting


@pytest.fixture(scope="module")
def big_clip(tmp_path_factory):
    """Three 12K frames (11520x6480, d18 scaled up; MJPEG): 224 MB each decoded, a fit that needs far more
    memory than a 480p one."""
    import cv2

    from workbench.video.io import open_frames

    path = tmp_path_factory.mktemp("big") / "big12k.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (11520, 6480))
    for _, f in open_frames(D18).frames(0, 3):
        w.write(cv2.resize(cv2.copyMakeBorder(f, 0, 0, 187, 187, cv2.BORDER_REPLICATE), (11520, 6480)))
    w.release()
    return path


def test_a_job_over_the_worker_memory_limit_is_reported_as_such_and_the_others_complete(big_clip, tmp_path):
    """Workers of 700 MiB: a 12K fit goes over, Dask's nanny restarts its worker on each try, and the job fails
    naming the memory limit, within a bounded time; the 480p job beside it completes."""
    import dask

    from workbench.batch import local_cluster

    jobs = fit_jobs([big_clip]) + fit_jobs([D18], frames=(0, 20))
    t0 = time.perf_counter()
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), \
            local_cluster(2, memory_limit="700MiB") as cluster, distributed.Client(cluster) as c:
        report = run(jobs, tmp_path, c, progress=False)
    seconds = time.perf_counter() - t0
    big, small = report.rows
    assert small["status"] == "done", small
    assert big["status"] == "failed" and "over the worker memory limit" in big["reason"], big
    assert "of its 700 MiB" in big["reason"] and "on each of 2 tries" in big["reason"], big["reason"]
    assert big["retries"] >= 1 and seconds < 120, (big, seconds)
    assert not (tmp_path / "big12k.perf.npz").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # nothing partial left
    assert json.loads((tmp_path / "batch_report.json").read_text())["jobs"][0]["status"] == "failed"
