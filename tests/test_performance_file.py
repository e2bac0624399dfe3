"""A Performance file read by rows and joined on disk (workbench.fitting.performance.PerformanceFile,
join_performances): what lets a batch worker hold its chunk of a long video and not the whole video."""

from __future__ import annotations

import dataclasses
import tracemalloc

import numpy as np
import pytest

from workbench.fitting.performance import Performance, PerformanceFile, join_performances, load_performance


def _same(a: Performance, b: Performance) -> None:
    for name in Performance.PER_FRAME + ("identity", "identity_vertices", "expression_basis", "triangles",
                                         "principal_point", "image_size", "landmark_offsets"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name
    assert (a.focal, a.first_frame, a.confidence_threshold) == (b.focal, b.first_frame, b.confidence_threshold)
    assert a.meta["reasons"] == b.meta["reasons"]


@pytest.fixture(scope="module")
def d18_file(d18_fit, tmp_path_factory):
    """d18's fit (216 frames) saved, with two frames made invalid so that the reasons are renumbered."""
    perf = d18_fit[0].performance
    valid = perf.valid.copy()
    valid[[5, 120]] = False
    perf = dataclasses.replace(perf, valid=valid, meta=dict(perf.meta, reasons={"5": "test", "120": "test too"}))
    path = tmp_path_factory.mktemp("perf") / "d18.perf.npz"
    perf.save(path)
    return path


@pytest.mark.parametrize("a, b", [(0, 216), (17, 90), (120, 121), (200, 400), (0, 0)])
def test_the_rows_of_a_file_are_the_rows_of_the_loaded_performance(d18_file, a, b):
    whole = load_performance(d18_file)
    pf = PerformanceFile(d18_file)
    assert pf.n_frames == 216 and pf.first_frame == 0 and tuple(pf.image_size) == (480, 480)
    _same(pf.rows(a, b), whole.rows(a, b))
    assert np.array_equal(pf.trusted, whole.trusted) and np.array_equal(pf.column("rotation"), whole.rotation)


def test_rows_joined_on_disk_are_the_whole_performance(d18_file, tmp_path):
    whole = load_performance(d18_file)
    parts = []
    for k, (a, b) in enumerate([(0, 80), (80, 160), (160, 216)]):
        parts.append(tmp_path / f"part{k}.npz")
        whole.rows(a, b).save(parts[-1])
    join_performances(parts, tmp_path / "joined.npz", whole.meta)
    joined = load_performance(tmp_path / "joined.npz")
    _same(joined, whole)
    assert joined.meta["keyframes"] == whole.meta["keyframes"]
    # A plain .npz: numpy reads it as it reads what savez_compressed writes.
    with np.load(tmp_path / "joined.npz") as z:
        assert np.array_equal(z["expression"], whole.expression)


def test_joining_and_reading_rows_hold_a_chunk_not_the_video(d18_file, tmp_path):
    """Three parts of 7,128 frames (29 MB each in memory) join, and a chunk of 200 rows is read, in a few
    megabytes: the memory does not grow with the video (measured with tracemalloc, which sees numpy)."""
    whole = load_performance(d18_file)
    reps = 33
    big = dataclasses.replace(whole, meta=dict(whole.meta, reasons={}),
                              **{f: np.concatenate([getattr(whole, f)] * reps) for f in Performance.PER_FRAME})
    per_part = sum(getattr(big, f).nbytes for f in Performance.PER_FRAME)
    parts = [tmp_path / f"part{k}.npz" for k in range(3)]
    for p in parts:
        big.save(p)
    del big
    tracemalloc.start()
    join_performances(parts, tmp_path / "joined.npz", whole.meta)
    joined_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.reset_peak()
    pf = PerformanceFile(tmp_path / "joined.npz")
    rows = pf.rows(15000, 15200)
    rows_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    print(f"one part {per_part / 2**20:.1f} MiB; peak while joining {joined_peak / 2**20:.2f} MiB, "
          f"while reading 200 rows of {pf.n_frames} {rows_peak / 2**20:.2f} MiB")
    assert pf.n_frames == 3 * 216 * reps
    assert joined_peak < 8 * 2**20 and joined_peak < per_part / 4
    assert rows_peak < 8 * 2**20
    # Row t of the joined file is row t % 216 of d18.
    t = np.arange(15000, 15200) % 216
    for f in Performance.PER_FRAME:
        assert np.array_equal(getattr(rows, f), getattr(whole, f)[t], equal_nan=getattr(whole, f).dtype.kind == "f"), f
    assert rows.first_frame == 15000


def test_a_sketch_and_its_identity_edit_need_the_rows_up_to_its_frame_only(d18_file, model, d18_bench_edit):
    """The batch edit maps strokes on rows 0..t0 of a long fit: the same edit as on the whole fit."""
    from workbench.transfer.identity_edit import edit_identity

    sketch = d18_bench_edit[0]
    pf = PerformanceFile(d18_file)
    whole, head = pf.read(), pf.rows(0, sketch.frame + 1)
    a = edit_identity(whole, sketch, model.boundary_loop)
    b = edit_identity(head, sketch, model.boundary_loop)
    assert np.array_equal(a.edited_identity_vertices, b.edited_identity_vertices)
    assert a.meta["residual_px_edited"] == b.meta["residual_px_edited"]


def test_a_file_whose_rows_do_not_fit_together_is_refused_naming_it(d18_file, tmp_path):
    from workbench.core.errors import InputFileError

    with np.load(d18_file) as z:
        data = {k: z[k] for k in z.files}
    data["landmarks"] = data["landmarks"][:-1]
    bad = tmp_path / "bad.perf.npz"
    np.savez_compressed(bad, **data)
    with pytest.raises(InputFileError, match=r"bad.perf.npz.*landmarks is \(215, 68, 2\)"):
        PerformanceFile(bad)
