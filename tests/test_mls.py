"""MLS image deformation, background anchors and warp, and the 2D MLS baseline."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

from conftest import D18
from workbench.render.background import BackgroundAnchors, distance_to_mask, frame_border_points, warp_background
from workbench.render.mls import (backward_displacement, inverse_map, mls_affine, mls_deform, mls_displacement,
                                  remap, warp_region)
from workbench.render.propagate import propagate_edit, similarity_transform
from workbench_plugins.warp2d import MLSWarp2D, face_ring, factory

RNG = np.random.default_rng(7)


def reference_mls(v, p, q, alpha=1.0, kind="affine"):
    """Schaefer et al.'s formulas point by point (eqs. 5, 6 and 8), with numpy.linalg."""
    out = []
    perp = lambda u: np.array([-u[1], u[0]])  # noqa: E731  (x, y)^perp = (-y, x)
    for x in v:
        d2 = ((p - x) ** 2).sum(1)
        if (d2 == 0).any():
            out.append(q[np.argmin(d2)])
            continue
        w = d2 ** -alpha
        ps, qs = w @ p / w.sum(), w @ q / w.sum()
        ph, qh = p - ps, q - qs
        if kind == "affine":
            M = np.linalg.solve(np.einsum("i,ij,ik->jk", w, ph, ph), np.einsum("i,ij,ik->jk", w, ph, qh))
            out.append((x - ps) @ M + qs)
            continue
        f = np.zeros(2)
        for i in range(len(p)):
            A_i = w[i] * np.array([ph[i], -perp(ph[i])]) @ np.array([x - ps, -perp(x - ps)]).T
            f += qh[i] @ A_i
        if kind == "similarity":
            out.append(f / (w * (ph ** 2).sum(1)).sum() + qs)
        else:
            out.append(np.linalg.norm(x - ps) * f / np.linalg.norm(f) + qs)
    return np.array(out)


def random_field(k=30, scale=8.0):
    p = RNG.uniform(0, 300, (k, 2))
    return p, p + RNG.normal(0, scale, (k, 2))


def median_ms(fn, n=30):
    # Warm up for 0.2 s, not one call: in a fresh process on a shared VM the first tens of calls ran at
    # 2-3x the settled time (4.5 against 1.5-2 ms for the 300 px warp below).
    t_end = time.perf_counter() + 0.2
    fn()
    while time.perf_counter() < t_end:
        fn()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


# -- MLS ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["affine", "similarity", "rigid"])
@pytest.mark.parametrize("alpha", [1.0, 1.5, 2.0])
def test_matches_the_papers_formulas(kind, alpha):
    p, q = random_field()
    v = RNG.uniform(-50, 350, (200, 2))
    np.testing.assert_allclose(mls_deform(v, p, q, alpha, kind=kind), reference_mls(v, p, q, alpha, kind), atol=1e-9)


@pytest.mark.parametrize("kind", ["affine", "similarity", "rigid"])
def test_exact_at_control_points_and_continuous_next_to_them(kind):
    p, q = random_field()
    assert np.array_equal(mls_deform(p, p, q, kind=kind), q)  # f(p_i) = q_i, bit for bit, no 0/0
    for eps in (1e-12, 1e-9, 1e-6, 1e-3):
        near = mls_deform(p + eps, p, q, kind=kind)
        assert np.isfinite(near).all() and np.abs(near - q).max() < 1e-6 + 100 * eps
        if eps >= 1e-9:  # and as accurate there as the two-pass formulas
            np.testing.assert_allclose(near, reference_mls(p + eps, p, q, kind=kind), atol=1e-9)
    # the backward displacement is exact there too, swapped or refined
    for refine in (0, 3):
        np.testing.assert_allclose(backward_displacement(q, p, q, refine=refine), p - q, atol=1e-9)


def test_identity_when_targets_equal_sources():
    p, _ = random_field()
    v = RNG.uniform(-50, 350, (500, 2))
    assert np.array_equal(mls_displacement(v, p, p), np.zeros_like(v))
    region = (13, 7, 313, 307)
    mx, my = inverse_map(p, p, region)
    X, Y = np.meshgrid(np.arange(13, 313, dtype=np.float32), np.arange(7, 307, dtype=np.float32))
    assert np.array_equal(mx, X) and np.array_equal(my, Y)
    img = (RNG.random((320, 330, 3)) * 255).astype(np.uint8)
    assert np.array_equal(warp_region(img, p, p, region), img)
    keep = np.zeros(img.shape[:2], bool)
    out, reg = warp_background(img, p, p[:5], p[:5], keep)
    assert reg is None and np.array_equal(out, img)


def test_affine_motion_is_reproduced_everywhere():
    p, _ = random_field()
    A = np.array([[1.08, 0.12], [-0.07, 0.93]])
    t = np.array([6.5, -3.25])
    q = p @ A.T + t
    v = RNG.uniform(-200, 500, (1000, 2))
    np.testing.assert_allclose(mls_affine(v, p, q), v @ A.T + t, atol=1e-9)
    np.testing.assert_allclose(mls_affine(v, p, q, 2.0), v @ A.T + t, atol=1e-9)
    # the backward map is the inverse affine, and bilinear upsampling of an affine field is exact
    x0, y0, x1, y1 = 20, 30, 317, 301
    mx, my = inverse_map(p, q, (x0, y0, x1, y1), grid=8)
    X, Y = np.meshgrid(np.arange(x0, x1, dtype=float), np.arange(y0, y1, dtype=float))
    src = (np.stack([X, Y], -1) - t) @ np.linalg.inv(A).T
    assert max(np.abs(mx - src[..., 0]).max(), np.abs(my - src[..., 1]).max()) < 2e-3  # float32 maps


def test_degenerate_configurations_stay_finite():
    v = RNG.uniform(0, 100, (50, 2))
    one = mls_affine(v, [[10.0, 10.0]], [[13.0, 8.0]])  # a single point: a translation
    np.testing.assert_allclose(one, v + [3.0, -2.0])
    line = np.stack([np.linspace(0, 100, 5), np.full(5, 50.0)], 1)  # collinear: similarity fallback
    out = mls_affine(v, line, line + [2.0, 1.0])
    np.testing.assert_allclose(out, v + [2.0, 1.0], atol=1e-9)
    nan = np.array([[np.nan, 1.0], [0.0, 0.0], [50.0, 0.0], [0.0, 50.0]])
    assert np.isfinite(mls_affine(v, nan, nan + 1.0)).all()  # NaN control points are ignored
    assert np.array_equal(mls_affine(v, np.zeros((0, 2)), np.zeros((0, 2))), v)


def _ring(n, r, c=(150.0, 150.0)):
    a = np.arange(n) * 2 * np.pi / n
    return np.stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)], 1)


def _grid_error(p, q, region, grid=8):
    ex = inverse_map(p, q, region, grid=1)
    ap = inverse_map(p, q, region, grid=grid)
    return np.hypot(ex[0] - ap[0], ex[1] - ap[1]), np.hypot(ex[0] - np.arange(region[0], region[2]),
                                                            ex[1] - np.arange(region[1], region[3])[:, None])


def test_grid_approximation_error_on_smooth_fields():
    # (a) a 100 px lattice moved by a smooth field of up to 4 px, the region inside it;
    xs = np.linspace(-50, 350, 5)
    P = np.stack(np.meshgrid(xs, xs), -1).reshape(-1, 2)
    Q = P + np.stack([4 * np.sin(P[:, 1] / 90), 3.5 * np.cos(P[:, 0] / 110)], 1)
    # (b) a face-like boundary circle (24 points) grown by 3 px inside a fixed ring of 16 anchors.
    B = _ring(24, 90)
    A = _ring(16, 200)
    fields = {"lattice": (P, Q), "boundary": (np.concatenate([A, B]), np.concatenate([A, B + (B - 150) / 30]))}
    for name, (p, q) in fields.items():
        err, disp = _grid_error(p, q, (0, 0, 300, 300))
        print(f"grid 8 vs per pixel, {name} field (max displacement {disp.max():.2f} px): "
              f"max error {err.max():.4f} px, p99 {np.percentile(err, 99):.4f}, mean {err.mean():.5f}")
        assert err.max() < 0.1


def test_grid_error_and_inverse_round_trip_on_a_landmark_edit(d18_fit):
    # Not a smooth field: landmarks a few px apart, some moved, some fixed. Reported, loosely bounded.
    L0 = d18_fit[0].performance.landmarks[40]
    Le = L0.copy()
    c = Le[48:68].mean(0)
    Le[48:68] = c + (Le[48:68] - c) * 1.3  # mouth 30 % larger
    Le[:17] += (Le[:17] - Le[:17].mean(0)) * 0.08  # jaw 8 % wider
    p, q, box = MLSWarp2D().control_points(L0, Le)
    region = (int(box[0]), int(box[1]), int(box[2]), min(int(box[3]), 480))
    for grid in (8, 4):
        err, disp = _grid_error(p, q, region, grid)
        print(f"landmark edit (max displacement {disp.max():.1f} px), grid {grid}: max error {err.max():.3f} px, "
              f"p99 {np.percentile(err, 99):.3f}, mean {err.mean():.4f}")
        assert np.percentile(err, 99) < (0.5 if grid == 8 else 0.15)
    X, Y = np.meshgrid(np.arange(region[0], region[2], 3.0), np.arange(region[1], region[3], 3.0))
    y = np.stack([X.ravel(), Y.ravel()], 1)
    errs = []
    for refine in (0, 1, 3):
        x = y + backward_displacement(y, p, q, refine=refine)
        errs.append(np.linalg.norm(mls_deform(x, p, q) - y, axis=1))
        print(f"round trip f(inverse(y)) - y, refine {refine}: max {errs[-1].max():.3f} px, "
              f"p99 {np.percentile(errs[-1], 99):.3f}")
    assert errs[2].max() < errs[1].max() < errs[0].max()
    assert errs[2].max() < 0.5


def test_inverse_map_and_remap_time_300px():
    img = (RNG.random((480, 480, 3)) * 255).astype(np.uint8)
    times = {}
    for k in (84, 284):  # the 2D baseline's 68 + 16; with 200 background anchors
        p, q = random_field(k, 4.0)
        p, q = p + 90, q + 90

        def run():
            mx, my = inverse_map(p, q, (90, 90, 390, 390), grid=8)
            return remap(img, mx, my)

        times[k] = median_ms(run)
        print(f"inverse_map + remap, 300x300 region, grid 8, {k} control points: {times[k]:.2f} ms")
    assert times[84] < 3.0


# -- background -----------------------------------------------------------------------------------


def test_warp_background_is_bit_exact_outside_its_region_and_inside_keep():
    img = (RNG.random((360, 480, 3)) * 255).astype(np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 1.5)
    c = np.array([230.0, 170.0])
    src = _ring(32, 60, c)
    dst = c + (src - c) * 1.05  # the face grows by 3 px
    anchors = np.concatenate([_ring(24, 110, c), RNG.uniform([0, 0], [480, 360], (40, 2))])
    anchors = anchors[np.linalg.norm(anchors - c, axis=1) > 100]
    keep = np.zeros(img.shape[:2], np.uint8)
    cv2.circle(keep, (230, 170), 66, 1, -1)
    keep = keep.astype(bool)
    # falloff=None: the raw MLS field, whose value just outside the region is checked below
    out, reg = warp_background(img, anchors, src, dst, keep, min_shift=0.25, falloff=None)
    fixed = np.concatenate([anchors, frame_border_points(480, 360, 16)])  # what it pins
    assert reg is not None
    x0, y0, x1, y1 = reg
    assert 0 <= x0 < x1 <= 480 and 0 <= y0 < y1 <= 360 and (x1 - x0) * (y1 - y0) < img.shape[0] * img.shape[1]
    outside = np.ones(img.shape[:2], bool)
    outside[y0:y1, x0:x1] = False
    assert np.array_equal(out[outside], img[outside])
    assert np.array_equal(out[keep], img[keep])
    assert (out[~keep & ~outside] != img[~keep & ~outside]).any()
    # outside the region nothing would have moved by more than min_shift (checked per pixel, exactly,
    # on the region's border ring, where the field is largest outside it)
    ring = np.zeros_like(outside)
    ring[max(y0 - 2, 0):y1 + 2, max(x0 - 2, 0):x1 + 2] = True
    ring &= outside
    ys, xs = np.nonzero(ring)
    if len(xs):
        d = mls_displacement(np.stack([xs, ys], 1).astype(float), np.concatenate([fixed, dst]),
                             np.concatenate([fixed, src]))
        assert np.hypot(d[:, 0], d[:, 1]).max() < 0.3
    # a background pixel at the moved boundary comes from where the boundary was
    mx, my = inverse_map(np.concatenate([fixed, src]), np.concatenate([fixed, dst]), reg)
    j, i = np.rint(dst[0] - [x0, y0]).astype(int)
    assert abs(mx[i, j] - src[0, 0]) < 0.6 and abs(my[i, j] - src[0, 1]) < 0.6


def _textured(h, w, seed=0, sigma=2.0):
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur((rng.random((h, w)) * 255).astype(np.float32), (0, 0), sigma)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


@pytest.mark.parametrize("k", [1, 3, 5])  # 240x320; 720x960 and 1200x1600, where tracks run at half size
def test_anchors_split_static_and_dynamic_on_synthetic_motion(k):
    h, w = 240 * k, 320 * k
    base = _textured(h, w, sigma=2.0 * min(k, 3))  # texture 6 px at most: at half size LK needs detail
    face = np.zeros((h, w), bool)
    face[80 * k:160 * k, 130 * k:190 * k] = True
    frames = []
    for t in range(12):  # right third drifts right by 0.3 px per frame, the rest is still
        M = np.float32([[1, 0, 0.3 * t], [0, 1, 0]])
        moving = cv2.warpAffine(base, M, (w, h), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
        f = base.copy()
        f[:, 220 * k:] = moving[:, 220 * k:]
        frames.append(f)
    A = BackgroundAnchors(frames[0], face, max_points=150)
    assert (A.flow_scale, A.ref_scale) == {1: (1.0, 1.0), 3: (0.5, 0.5), 5: (0.5, 0.5)}[k]
    assert A.detect_scale == {1: 1.0, 3: 0.5, 5: 0.3}[k]  # SIFT on at most 360 lines
    ref = {i: r for i, r in zip(A.ids, A.reference)}
    assert len(A) >= 40
    for t in range(1, 12):
        a = A.update(frames[t], face)
        left = A.reference[:, 0] < 200 * k
        right = A.reference[:, 0] > 235 * k
        assert A.static[left].all()  # still background: static, at the first-frame position exactly
        assert np.array_equal(a[left], np.array([ref[i] for i in A.ids[left]], np.float64))
        if 0.3 * t >= 0.75:
            assert right.sum() >= 5 and not A.static[right].any()  # moving background: dynamic, tracked
            err = np.abs(a[right] - (A.reference[right] + [0.3 * t, 0])).max()
            assert err < 0.25, err
        assert (distance_to_mask(a, face, A.margin_px) >= 0.5 * A.margin_px).all()


def test_distance_to_mask_equals_the_distance_transform():
    """Against OpenCV's exact distance transform of the whole frame: masks with a hole, touching the frame's
    edges, a single pixel; points on, near, far from the mask and outside the frame."""
    rng = np.random.default_rng(5)
    h, w = 120, 160
    ring = np.zeros((h, w), np.uint8)
    cv2.circle(ring, (60, 50), 30, 1, -1)
    cv2.circle(ring, (60, 50), 12, 0, -1)  # a hole, like an open mouth
    edge = np.zeros((h, w), np.uint8)
    edge[:40, 100:] = 1  # touches the top and right edges
    dot = np.zeros((h, w), np.uint8)
    dot[90, 20] = 1
    pts = np.concatenate([rng.uniform([-10, -10], [w + 10, h + 10], (400, 2)), [[60, 50], [100, 0], [20, 90]]])
    for m in (ring, edge, dot):
        dist = cv2.distanceTransform(1 - m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        ij = np.rint(pts).astype(int)
        on = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        got = distance_to_mask(pts, m.astype(bool), 25.0)
        assert np.allclose(got[on], np.minimum(dist[ij[on, 1], ij[on, 0]], 25.0), atol=1e-3)
        assert (got[~on] <= 25.0).all() and (got >= 0).all()
    assert (distance_to_mask(pts, np.zeros((h, w), bool), 25.0) == 25.0).all()


def test_anchors_drop_points_in_the_face_and_redetect():
    f = _textured(240, 320, seed=3)
    face = np.zeros((240, 320), bool)
    face[90:150, 140:180] = True
    A = BackgroundAnchors(f, face, max_points=120, min_points=60)
    n0 = len(A)
    big = np.zeros_like(face)
    big[:, :200] = True  # the "face" now covers the left part of the frame
    a = A.update(f, big)
    assert A.redetections == 1 and len(A) >= 60 and len(A) <= 120
    assert (distance_to_mask(a, big, A.margin_px) >= 0.5 * A.margin_px).all()
    assert A.ids.max() >= n0  # new points have new ids


def _hull_mask(perf, t, shape):
    from workbench.render.background import face_hull_mask

    uv = perf.project(perf.camera_vertices(t))
    return face_hull_mask(uv, shape), cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2).astype(np.float64)


def _d18_frames(stop):
    from workbench.video.io import open_frames

    return [f for _, f in open_frames(D18).frames(0, stop)]


def test_background_anchors_on_d18(d18_fit):
    perf = d18_fit[0].performance
    frames = _d18_frames(61)
    gray = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames]
    t0 = time.perf_counter()
    A = BackgroundAnchors(gray[0], _hull_mask(perf, 0, gray[0].shape)[0])
    t_init = 1e3 * (time.perf_counter() - t0)
    prev, max_change, times, counts = None, 0.0, [], []
    for t in range(1, 61):
        face = _hull_mask(perf, t, gray[t].shape)[0]
        t0 = time.perf_counter()
        a = A.update(gray[t], face)
        times.append(time.perf_counter() - t0)
        assert len(a) >= 20
        assert (distance_to_mask(a, face, A.margin_px) >= 0.5 * A.margin_px).all()
        assert np.array_equal(a[A.static], A.reference[A.static].astype(np.float64))
        cur = {i: x for i, x, s in zip(A.ids, a, A.static) if s}
        if prev is not None:
            both = cur.keys() & prev.keys()
            if both:
                max_change = max(max_change, max(np.abs(cur[i] - prev[i]).max() for i in both))
        prev = cur
        counts.append((len(a), int(A.static.sum())))
    n, s = np.array(counts).T
    print(f"d18 frames 0-60: SIFT init {t_init:.1f} ms; update median {1e3 * np.median(times):.2f} ms, "
          f"max {1e3 * np.max(times):.2f} ms; anchors {n.min()}-{n.max()}, static {s.min()}-{s.max()} "
          f"(frame 60: {s[-1]} of {n[-1]}), re-detections {A.redetections}; static max change {max_change}")
    assert max_change == 0.0
    assert (s < n).any()  # the head, hair and shoulders move: dynamic points exist
    # a wider face (4 %) warps the background; the warp stays finite and outside the face changes
    face, hull = _hull_mask(perf, 60, frames[60].shape)
    c = hull.mean(0)
    dst = c + (hull - c) * 1.04
    keep = np.zeros(face.shape, np.uint8)
    cv2.fillPoly(keep, [np.rint(dst).astype(np.int32)], 1)
    keep = keep.astype(bool)
    ms = median_ms(lambda: warp_background(frames[60], a, hull, dst, keep), n=10)
    out, reg = warp_background(frames[60], a, hull, dst, keep)
    print(f"d18 frame 60 background warp (face 4 % wider, {len(a)} anchors, {len(hull)} boundary points): "
          f"{ms:.2f} ms, region {reg}")
    assert reg is not None and np.array_equal(out[keep], frames[60][keep])


def test_background_anchors_update_time_720p(d18_fit):
    perf = d18_fit[0].performance
    frames = _d18_frames(31)

    def hd(img, interp):
        img = cv2.resize(img, (720, 720), interpolation=interp)
        return cv2.copyMakeBorder(img, 0, 0, 280, 280, cv2.BORDER_REPLICATE if img.ndim == 3 else
                                  cv2.BORDER_CONSTANT, value=0)

    gray = [cv2.cvtColor(hd(f, cv2.INTER_LINEAR), cv2.COLOR_BGR2GRAY) for f in frames]
    masks = [hd(_hull_mask(perf, t, (480, 480))[0].astype(np.uint8), cv2.INTER_NEAREST).astype(bool)
             for t in range(31)]
    assert gray[0].shape == (720, 1280)
    t0 = time.perf_counter()
    A = BackgroundAnchors(gray[0], masks[0])
    t_init = 1e3 * (time.perf_counter() - t0)
    times = []
    for t in range(1, 31):
        t0 = time.perf_counter()
        a = A.update(gray[t], masks[t])
        times.append(time.perf_counter() - t0)
    print(f"720p (d18 scaled and padded): SIFT init {t_init:.1f} ms, {len(a)} anchors; update median "
          f"{1e3 * np.median(times):.2f} ms, max {1e3 * np.max(times):.2f} ms ({int(A.static.sum())} static)")
    assert len(a) >= 20 and np.median(times) < 0.1


# -- the 2D baseline ------------------------------------------------------------------------------


def _dot_centroid(img):
    w = img[..., 0].astype(float)
    ys, xs = np.mgrid[:img.shape[0], :img.shape[1]]
    return np.array([(w * xs).sum() / w.sum(), (w * ys).sum() / w.sum()])


def test_2d_baseline_moves_the_landmark_pixels(d18_fit):
    L0 = d18_fit[0].performance.landmarks[40]
    Le = L0.copy()
    Le[48:68] += [6.0, 4.0]  # the mouth moved down-right
    warper = factory()
    assert warper.name == "2d-mls" and isinstance(warper, MLSWarp2D)
    worst = 0.0
    for i in (48, 51, 54, 57, 62, 66):
        img = np.zeros((480, 480, 3), np.uint8)
        centre = tuple(int(round(v * 16)) for v in L0[i])
        cv2.circle(img, centre, 3 * 16, (255, 255, 255), -1, lineType=cv2.LINE_AA, shift=4)
        out = warper.warp(img, L0, Le)
        worst = max(worst, float(np.linalg.norm(_dot_centroid(out) - Le[i])))
    print(f"2D baseline: a dot on a mouth landmark lands {worst:.3f} px from the edited position (worst of 6)")
    assert worst < 1.0
    # outside the ring's box the frame is untouched; a real frame runs and is timed
    frame = _d18_frames(41)[40]
    out = warper.warp(frame, L0, Le)
    _, (x0, y0, x1, y1) = face_ring(np.concatenate([L0, Le]))
    inside = np.zeros(frame.shape[:2], bool)
    inside[max(int(np.floor(y0)), 0):int(np.ceil(y1)) + 1, max(int(np.floor(x0)), 0):int(np.ceil(x1)) + 1] = True
    assert np.array_equal(out[~inside], frame[~inside]) and not np.array_equal(out, frame)
    print(f"2D baseline warp of a d18 frame: {median_ms(lambda: warper.warp(frame, L0, Le), n=10):.2f} ms")
    assert np.array_equal(warper.warp(frame, L0, L0), frame)  # no edit, no change


def test_propagate_edit_is_exact_for_a_similarity(d18_fit):
    L0 = d18_fit[0].performance.landmarks[40]
    Le = L0.copy()
    Le[48:68] += RNG.normal(0, 3, (20, 2))
    th, s, t = 0.21, 1.13, np.array([14.0, -9.5])
    S = s * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    Lt = L0 @ S.T + t
    np.testing.assert_allclose(propagate_edit(L0, Le, Lt), Le @ S.T + t, atol=1e-9)
    S_fit, t_fit = similarity_transform(L0, Lt)
    np.testing.assert_allclose(S_fit, S, atol=1e-12)
    np.testing.assert_allclose(t_fit, t, atol=1e-9)
    np.testing.assert_array_equal(propagate_edit(L0, L0, Lt), Lt)  # no edit: t's own landmarks
    Lt_nan = Lt.copy()
    Lt_nan[3] = np.nan
    out = propagate_edit(L0, Le, Lt_nan)
    assert np.isnan(out[3]).all() and np.isfinite(np.delete(out, 3, 0)).all()


def test_warp_background_falloff_keeps_far_background_still():
    """With the default falloff nothing farther than 0.6 face sizes (+ one grid node) from the face moves."""
    img = (RNG.uniform(0, 255, (360, 480, 3))).astype(np.uint8)
    c = np.array([230.0, 170.0])
    src = _ring(32, 60, c)
    dst = c + (src - c) * 1.08
    out, reg = warp_background(img, np.zeros((0, 2)), src, dst, None)
    assert reg is not None
    face = 120.0  # the ring's diameter
    yy, xx = np.mgrid[0:360, 0:480]
    far = np.hypot(xx - c[0], yy - c[1]) > 60 + 0.6 * face + 2 * 8
    assert np.array_equal(out[far], img[far])
    near = (np.hypot(xx - c[0], yy - c[1]) > 62) & (np.hypot(xx - c[0], yy - c[1]) < 70)
    assert (out[near] != img[near]).any()  # next to the face the background does follow
