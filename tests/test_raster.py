"""Tests of the z-buffer rasterizer against a brute-force reference and analytic areas."""

import time

import numpy as np
import pytest

from workbench.core.camera import R_FRONTAL, project, transform
from workbench.model.sfm import load_model
from workbench.render.raster import rasterize


@pytest.fixture(scope="module")
def model():
    return load_model()


def brute_force(uv, depth, F, width, height):
    """Reference: test every pixel centre against every triangle, keep the nearest (perspective depth)."""
    ys, xs = np.mgrid[0:height, 0:width]
    p = np.stack([xs, ys], -1).reshape(-1, 1, 2).astype(np.float64)  # (P, 1, 2)
    a, b, c = uv[F[:, 0]], uv[F[:, 1]], uv[F[:, 2]]  # (F, 2)

    def edge(p0, p1, q):
        d, e = p1 - p0, q - p0
        return d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]

    area = edge(a, b, c)
    l = np.stack([edge(b, c, p), edge(c, a, p), edge(a, b, p)], -1) / area[:, None]  # (P, F, 3)
    inside = np.all(l > 0, axis=-1)
    q = l / depth[F][None]
    z = 1.0 / q.sum(-1)
    z[~inside] = np.inf
    tri = np.argmin(z, axis=1)
    zmin = z[np.arange(z.shape[0]), tri]
    bary = q[np.arange(z.shape[0]), tri] * zmin[:, None]
    tri[~np.isfinite(zmin)] = -1
    return tri.reshape(height, width), bary.reshape(height, width, 3), zmin.reshape(height, width)


def test_random_mesh_matches_brute_force():
    rng = np.random.default_rng(3)
    w, h, n = 48, 40, 30
    uv = rng.uniform([-5, -5], [w + 5, h + 5], size=(3 * n, 2))
    depth = rng.uniform(1.0, 5.0, size=3 * n)
    F = np.arange(3 * n).reshape(n, 3)
    r = rasterize(uv, depth, F, w, h)
    tri, bary, z = brute_force(uv, depth, F, w, h)
    assert (r.triangle >= 0).sum() > 0.5 * w * h
    # Random float vertices: no pixel centre lies exactly on an edge, so coverage must agree exactly.
    np.testing.assert_array_equal(r.triangle >= 0, tri >= 0)
    assert np.mean(r.triangle == tri) > 0.999  # ties only where two triangles intersect
    np.testing.assert_allclose(r.depth, z, rtol=1e-5)
    same = (r.triangle == tri) & (tri >= 0)
    np.testing.assert_allclose(r.bary[same], bary[same], atol=1e-5)
    np.testing.assert_allclose(r.bary[same].sum(-1), 1.0, atol=1e-5)


def test_bbox_region_equals_crop_of_full_image():
    rng = np.random.default_rng(4)
    uv = rng.uniform([20, 10], [60, 40], size=(60, 2))
    depth = rng.uniform(1.0, 3.0, size=60)
    F = np.arange(60).reshape(20, 3)
    full = rasterize(uv, depth, F, 80, 50)
    box = rasterize(uv, depth, F, 80, 50, bbox="mesh")
    assert (box.x0, box.y0) == (int(np.ceil(uv[:, 0].min())), int(np.ceil(uv[:, 1].min())))
    np.testing.assert_array_equal(box.triangle, full.triangle[box.slices])
    np.testing.assert_array_equal(box.full(box.triangle, -1), full.triangle)
    part = rasterize(uv, depth, F, 80, 50, bbox=(30, 20, 200, 35))
    assert part.triangle.shape == (15, 50) and (part.x0, part.y0) == (30, 20)
    np.testing.assert_array_equal(part.triangle, full.triangle[20:35, 30:80])
    # depth_at takes image coordinates; outside the box it reports nothing (inf).
    pts = np.array([[41.2, 22.7], [79.0, 49.0], [5.0, 5.0], [30.4, 34.6]])
    ref = full.depth[np.rint(pts[:, 1]).astype(int), np.rint(pts[:, 0]).astype(int)]
    np.testing.assert_array_equal(box.depth_at(pts), ref)
    np.testing.assert_array_equal(part.depth_at(pts)[[0, 3]], ref[[0, 3]])
    assert part.depth_at(pts)[2] == np.inf


def test_square_coverage_is_exact():
    # Two triangles sharing a diagonal; corners on pixel centres and off them.
    for x0, y0, s in ((10.0, 12.0, 50.0), (10.3, 12.7, 40.0), (9.5, 9.5, 31.0)):
        uv = np.array([[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]])
        for F in (np.array([[0, 1, 2], [0, 2, 3]]), np.array([[0, 2, 1], [0, 3, 2]])):
            r = rasterize(uv, np.ones(4), F, 80, 80)
            assert r.mask.sum() == pytest.approx(s * s, rel=0.01)
            # Top-left rule: drawn alone, the two triangles cover disjoint pixel sets (the diagonal once).
            alone = [rasterize(uv, np.ones(4), F[k : k + 1], 80, 80).mask for k in range(2)]
            assert not np.any(alone[0] & alone[1])
            np.testing.assert_array_equal(alone[0] | alone[1], r.mask)
    # Integer corners: the top-left rule covers exactly s*s pixel centres.
    uv = np.array([[10.0, 12.0], [60.0, 12.0], [60.0, 62.0], [10.0, 62.0]])
    assert rasterize(uv, np.ones(4), np.array([[0, 1, 2], [0, 2, 3]]), 80, 80).mask.sum() == 2500


def test_perspective_correct_barycentrics():
    # A slanted quad in camera space: the interpolated camera point must project back to the pixel.
    f, c = 300.0, np.array([50.0, 50.0])
    X = np.array([[-40.0, -40.0, 200.0], [40.0, -40.0, 400.0], [40.0, 40.0, 400.0], [-40.0, 40.0, 200.0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    r = rasterize(project(X, f, c), X[:, 2], F, 100, 100)
    P = r.interpolate(X, F)[r.mask]
    ys, xs = np.nonzero(r.mask)
    np.testing.assert_allclose(project(P, f, c), np.stack([xs, ys], -1), atol=1e-3)
    np.testing.assert_allclose(P[:, 2], r.depth[r.mask], rtol=1e-5)


def test_backface_culling():
    uv = np.array([[10.0, 10.0], [40.0, 10.0], [10.0, 40.0]])
    ccw_on_screen = np.array([[0, 2, 1]])  # negative signed area: front-facing
    cw_on_screen = np.array([[0, 1, 2]])
    assert rasterize(uv, np.ones(3), ccw_on_screen, 50, 50, cull_backfaces=True).mask.sum() > 400
    assert rasterize(uv, np.ones(3), cw_on_screen, 50, 50, cull_backfaces=True).mask.sum() == 0
    assert rasterize(uv, np.ones(3), cw_on_screen, 50, 50).mask.sum() > 400


def _frontal(model, f, size):
    X = transform(model.mean, R_FRONTAL, np.array([0.0, 0.0, 700.0]))
    return X, project(X, f, np.array([(size[0] - 1) / 2, (size[1] - 1) / 2]))


def shoelace(p):
    return 0.5 * abs(np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(p[:, 1], np.roll(p[:, 0], -1)))


def test_sfm_frontal_coverage_equals_polygon_area(model):
    X, uv = _frontal(model, 800.0, (400, 400))
    F = model.triangles
    r = rasterize(uv, X[:, 2], F, 400, 400, bbox="mesh")
    # The frontal face is a disc whose outline is the projected boundary loop (plus the mouth slit).
    outline = shoelace(uv[model.boundary_loop])
    a, b, c = uv[F[:, 0]], uv[F[:, 1]], uv[F[:, 2]]
    signed = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))
    covered = r.mask.sum()
    print(f"\nSFM frontal: {covered} px covered, boundary polygon {outline:.1f} px^2, "
          f"net signed triangle area {-signed.sum():.1f} px^2")
    assert covered == pytest.approx(outline, rel=0.01)
    culled = rasterize(uv, X[:, 2], F, 400, 400, bbox="mesh", cull_backfaces=True)
    assert culled.mask.sum() == pytest.approx(covered, rel=0.01)
    # The visible surface is the front-most: depth never exceeds any covering triangle's.
    assert np.all(r.depth[r.mask] <= X[:, 2].max() + 1e-3)


def test_sfm_720p_timing(model):
    # A face ~ 450 px tall in a 1280x720 frame.
    X, uv = _frontal(model, 1700.0, (1280, 720))
    assert 400 < np.ptp(uv[:, 1]) < 500
    rasterize(uv, X[:, 2], model.triangles, 1280, 720, bbox="mesh")  # warm-up (JIT / cache load)
    times = {}
    for name, bbox in (("mesh bbox", "mesh"), ("full frame", None)):
        t = []
        for _ in range(5):
            t0 = time.perf_counter()
            r = rasterize(uv, X[:, 2], model.triangles, 1280, 720, bbox=bbox)
            t.append(time.perf_counter() - t0)
        times[name] = 1000 * min(t)
    print(f"\nSFM mesh, {r.mask.sum()} px face at 1280x720: " + ", ".join(f"{k} {v:.2f} ms" for k, v in times.items()))
    assert times["mesh bbox"] < 50
