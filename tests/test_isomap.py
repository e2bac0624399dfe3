"""Tests of isomap extraction, textured rendering and hole filling."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from workbench.core.camera import project
from workbench.fitting.fit_video import fit_file
from workbench.model.sfm import load_model
from workbench.render.isomap import extract_isomap, fill_holes, render_textured

PHOTO = Path(__file__).resolve().parents[2] / "shared" / "data" / "faces" / "eos_300w" / "image_0010.png"
F_PX, C_PX = 400.0, np.array([63.5, 63.5])


def psnr(a, b):
    mse = np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2)
    return 10 * np.log10(255.0**2 / mse)


def smooth_texture(size, seed=0):
    rng = np.random.default_rng(seed)
    small = rng.uniform(0, 255, size=(8, 8, 3)).astype(np.float32)
    return cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC).clip(0, 255)


def quad(x0, x1, y0, y1, z0, z1, s0, s1):
    """A camera-space quad (z from z0 at the left to z1 at the right) over texture columns s0..s1."""
    X = np.array([[x0, y0, z0], [x1, y0, z1], [x1, y1, z1], [x0, y1, z0]], float)
    tc = np.array([[s0, 0.0], [s1, 0.0], [s1, 1.0], [s0, 1.0]])
    F = np.array([[0, 3, 2], [0, 2, 1]])  # counter-clockwise seen from the camera (normal towards -z)
    return X, tc, F


def test_render_then_extract_slanted_quad_recovers_texture():
    X, tc, F = quad(-50, 50, -50, 50, 300, 500, 0.0, 1.0)
    tex = smooth_texture(64)
    uv = project(X, F_PX, C_PX)
    img, mask = render_textured(tex, X, uv, F, tc, 128, 128)
    assert mask.sum() > 5000
    iso, vis = extract_isomap(img, X, uv, F, tc, 64)
    inner = cv2.erode(vis.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert inner.mean() > 0.8
    err = np.abs(iso[inner] - tex[inner])
    print(f"\nslanted quad round trip: mean |error| {err.mean():.2f}, PSNR {psnr(iso[inner], tex[inner]):.1f} dB")
    assert psnr(iso[inner], tex[inner]) > 35


def test_occluded_and_backfacing_texels_are_masked():
    # A big quad (texture left half) behind a small one (right half) that hides its middle.
    Xb, tcb, Fb = quad(-60, 60, -60, 60, 600, 600, 0.0, 0.5)
    Xs, tcs, Fs = quad(-10, 10, -10, 10, 300, 300, 0.5, 1.0)
    X, tc, F = np.vstack([Xb, Xs]), np.vstack([tcb, tcs]), np.vstack([Fb, Fs + 4])
    uv = project(X, F_PX, C_PX)
    img = np.full((128, 128, 3), 128, np.uint8)
    iso, vis = extract_isomap(img, X, uv, F, tc, 64)
    assert vis[:, 32:].mean() > 0.95  # the near quad: all visible
    # The far quad's texels behind the near quad: the middle third of its area, shrunk by the 1/Z ratio.
    hidden = ~vis[:, :32]
    rows, cols = np.nonzero(hidden)
    assert 0.05 < hidden.mean() < 0.15
    assert abs(rows.mean() - 31.5) < 2 and abs(cols.mean() - 15.5) < 2
    # Seen from behind (mirror the quad's winding) nothing is visible.
    _, vis_back = extract_isomap(img, X, uv, F[:, ::-1], tc, 64)
    assert not vis_back.any()
    # A grazing threshold removes the slanted quad.
    Xg, tcg, Fg = quad(-50, 50, -50, 50, 300, 700, 0.0, 1.0)
    uvg = project(Xg, F_PX, C_PX)
    assert extract_isomap(img, Xg, uvg, Fg, tcg, 32)[1].mean() > 0.8
    assert not extract_isomap(img, Xg, uvg, Fg, tcg, 32, facing_threshold=0.95)[1].any()


def test_fill_holes():
    rng = np.random.default_rng(1)
    iso = rng.uniform(0, 255, size=(32, 32, 3)).astype(np.float32)
    mask = np.zeros((32, 32), bool)
    mask[8:20, 4:12] = True
    out = fill_holes(iso, mask)
    np.testing.assert_array_equal(out[mask], iso[mask])
    np.testing.assert_array_equal(out[0, 0], iso[8, 4])  # nearest valid texel
    np.testing.assert_array_equal(out[30, 11], iso[19, 11])
    smoothed = fill_holes(iso, mask, smooth=2.0)
    np.testing.assert_array_equal(smoothed[mask], iso[mask])
    # Smoothing evens out the row-to-row streaks of the nearest-colour fill.
    assert np.abs(np.diff(smoothed[:, 20:], axis=0)).mean() < 0.5 * np.abs(np.diff(out[:, 20:], axis=0)).mean()
    eroded = fill_holes(iso, mask, erode=1)
    np.testing.assert_array_equal(eroded[8, 4], iso[9, 5])


@pytest.fixture(scope="module")
def fitted():
    model = load_model()
    result, _ = fit_file(PHOTO, model=model)
    return model, result.performance, cv2.imread(str(PHOTO))


def test_round_trip_real_photo(fitted):
    model, perf, photo = fitted
    X = perf.camera_vertices(0)
    uv = perf.project(X)
    h, w = photo.shape[:2]
    results = {}
    for size in (256, 512):
        iso, vis = extract_isomap(photo, X, uv, model.triangles, model.texcoords, size)
        assert iso.dtype == np.float32 and iso.shape == (size, size, 3) and 0 <= iso.min() and iso.max() <= 255
        raw, m_raw = render_textured(iso, X, uv, model.triangles, model.texcoords, w, h)
        filled, m = render_textured(fill_holes(iso, vis), X, uv, model.triangles, model.texcoords, w, h)
        np.testing.assert_array_equal(m, m_raw)
        results[size] = (vis.mean(), psnr(raw[m], photo[m]), psnr(filled[m], photo[m]), m.sum())
    print("\nimage_0010 round trip (PSNR inside the rendered mask):")
    for size, (frac, p_raw, p_filled, n) in results.items():
        print(f"  isomap {size}: {100 * frac:.1f}% texels visible, {n} px, PSNR {p_raw:.2f} dB "
              f"(holes filled: {p_filled:.2f} dB)")
    assert results[256][1] >= 28.0
    assert results[512][1] >= results[256][1]
    # The background stays where the mesh is not.
    bg = np.full((h, w, 3), 7, np.uint8)
    img, m = render_textured(iso, X, uv, model.triangles, model.texcoords, w, h, background=bg)
    assert np.all(img[~m] == 7)


def test_frames_tolerant_only_yields_the_wanted_frames_as_a_full_read_decodes_them():
    from workbench.video.io import open_frames

    src = open_frames(Path(__file__).resolve().parents[2] / "shared" / "data" / "videos" / "liveportrait_d18.mp4")
    full = dict(src.frames(10, 60))
    wanted = {10, 11, 37, 59, 200}  # 200 lies past the range: not yielded
    got = list(src.frames_tolerant(10, 60, only=wanted))
    assert [i for i, _ in got] == [10, 11, 37, 59]
    assert all(np.array_equal(f, full[i]) for i, f in got)


def test_a_mean_isomap_made_in_parts_equals_the_one_pass_mean_isomap(model, d18_fit):
    """The chunked render's mean isomap: chunks add up their frames' isomaps, and the sum is the same."""
    from workbench.render.video_render import accumulate_isomap, finish_isomap, isomap_rows, mean_isomap
    from workbench.video.io import open_frames

    perf = d18_fit[0].performance
    src = open_frames(perf.meta["video"])
    whole, seen = mean_isomap(src, perf, model.texcoords, 128)
    rows = isomap_rows(perf)
    assert len(rows) == 60
    parts = [accumulate_isomap(src, perf, model.texcoords, 128, rows, frames=r) for r in ((0, 70), (70, 150),
                                                                                          (150, perf.n_frames))]
    acc = parts[0].merge(parts[1]).merge(parts[2])
    merged, seen2 = finish_isomap(acc)
    assert np.array_equal(seen, seen2)
    assert np.abs(merged - whole).max() < 1e-3  # float64 sums in another order
