"""Contour extraction (paper sec. 7) against analytic ground truth: sphere, torus, cylinder, the SFM mean face."""

from __future__ import annotations

import json
import time
import xml.etree.ElementTree as ET

import cv2
import numpy as np
import pytest

from workbench.contours import (
    KINDS,
    STYLES,
    Camera,
    Polyline,
    Scene,
    extract_contours,
    feature_lines,
    from_json,
    landmark_feature_chains,
    load_json,
    mesh_boundaries,
    occluding_contours,
    remove_short,
    render_png,
    silhouettes,
    suggestive_contours,
    to_json,
    write_json,
    write_svg,
)
from workbench.core.camera import head_angles
from workbench.core.errors import FormatVersionError, InputFileError

# ----------------------------------------------------------------------------------------------------------------
# Meshes with known geometry (counter-clockwise seen from outside)


def icosphere(subdivisions: int = 4, radius: float = 50.0, center=(0.0, 0.0, 0.0)):
    """Icosahedron subdivided ``subdivisions`` times, projected to the sphere (4: 5120 faces)."""
    t = (1 + 5**0.5) / 2
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    for _ in range(subdivisions):
        E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        edges, inv = np.unique(E, axis=0, return_inverse=True)
        inv = inv.ravel()
        mid = V[edges[:, 0]] + V[edges[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        nv, nf = len(V), len(F)
        V = np.vstack([V, mid])
        ab, bc, ca = inv[:nf] + nv, inv[nf:2 * nf] + nv, inv[2 * nf:] + nv
        a, b, c = F.T
        F = np.concatenate([np.c_[a, ab, ca], np.c_[b, bc, ab], np.c_[c, ca, bc], np.c_[ab, bc, ca]])
    return V * radius + np.asarray(center, dtype=float), F


def param_grid(nu: int, nv: int, fn, wrap_v: bool = True):
    """Quad grid over (u, v), u periodic in [0, 2 pi); v periodic or [0, 1]; two triangles per quad."""
    u = np.arange(nu) / nu * 2 * np.pi
    v = np.arange(nv) / nv * 2 * np.pi if wrap_v else np.linspace(0.0, 1.0, nv)
    U, W = np.meshgrid(u, v, indexing="ij")
    V = fn(U.ravel(), W.ravel())
    idx = np.arange(nu * nv).reshape(nu, nv)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv if wrap_v else nv - 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    a, b = idx[i, j], idx[(i + 1) % nu, j]
    c, d = idx[(i + 1) % nu, (j + 1) % nv], idx[i, (j + 1) % nv]
    return V, np.concatenate([np.c_[a, b, c], np.c_[a, c, d]])


TORUS_R, TORUS_r = 60.0, 20.0


def torus(nu: int = 96, nv: int = 48):
    """Torus around the z axis, major radius 60, minor 20 (9216 faces)."""
    R, r = TORUS_R, TORUS_r
    return param_grid(nu, nv, lambda u, v: np.c_[(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u),
                                                  r * np.sin(v)])


def cylinder(r: float = 30.0, h: float = 120.0, nu: int = 64, nv: int = 24, capped: bool = False):
    """Cylinder around the y axis; open, or closed by flat caps of concentric rings."""
    V, F = param_grid(nu, nv, lambda u, v: np.c_[r * np.cos(u), h * (v - 0.5), r * np.sin(u)], wrap_v=False)
    F = F[:, ::-1].copy()  # the grid's (u, v) order faces inwards here
    if not capped:
        return V, F
    Vs, Fs, n = [V], [F], len(V)
    rim_idx = np.arange(nu * nv).reshape(nu, nv)
    ang = np.arange(nu) / nu * 2 * np.pi
    k = np.arange(nu)
    for end, y in ((0, -h / 2), (nv - 1, h / 2)):
        prev = rim_idx[:, end]
        for ring in range(1, 6):
            rr = r * (1 - ring / 6)
            cur = np.arange(n, n + nu)
            n += nu
            Vs.append(np.c_[rr * np.cos(ang), np.full(nu, y), rr * np.sin(ang)])
            Fs += [np.c_[prev[k], prev[(k + 1) % nu], cur[(k + 1) % nu]], np.c_[prev[k], cur[(k + 1) % nu], cur[k]]]
            prev = cur
        Vs.append([[0.0, y, 0.0]])
        Fs.append(np.c_[prev[k], prev[(k + 1) % nu], np.full(nu, n)])
        n += 1
    V, F = np.vstack(Vs), np.vstack(Fs)
    cen = V[F].mean(axis=1)
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    cap = np.abs(cen[:, 1]) > h / 2 - 1e-9
    outward = np.where(cap[:, None], np.c_[0 * cen[:, 0], np.sign(cen[:, 1]), 0 * cen[:, 0]],
                       np.c_[cen[:, 0], 0 * cen[:, 0], cen[:, 2]])
    flip = (nrm * outward).sum(axis=1) < 0
    F[flip] = F[flip][:, ::-1]
    return V, F


def all_points(polys, kind=None):
    sel = [p for p in polys if kind is None or p.kind == kind]
    if not sel:
        return np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    return (np.vstack([p.points3d for p in sel]), np.vstack([p.points2d for p in sel]),
            np.concatenate([p.faces for p in sel]))


def check_surface_coordinates(polys, V, F, cam):
    """Every point: bary in its face gives points3d; points2d is its projection."""
    for p in polys:
        P = np.einsum("nk,nkc->nc", p.bary, V[F[p.faces]])
        np.testing.assert_allclose(P, p.points3d, atol=1e-6)
        np.testing.assert_allclose(cam.project(p.points3d), p.points2d, atol=1e-6)
        assert np.all(p.bary >= 0) and np.allclose(p.bary.sum(1), 1)
        assert len(p) >= 2 and np.all(np.linalg.norm(np.diff(p.points3d, axis=0), axis=1) > 1e-9)  # no repeats


# ----------------------------------------------------------------------------------------------------------------
# Camera


def test_look_at_frames_the_mesh_and_reads_back_its_angles():
    V, _ = torus()
    for ortho in (False, True):
        for yaw, pitch in ((0, 0), (30, -15), (-60, 20)):
            cam = Camera.look_at(V, yaw, pitch, 640, 480, orthographic=ortho)
            np.testing.assert_allclose(head_angles(cam.R), [yaw, pitch, 0.0], atol=1e-9)
            uv = cam.project(V)
            assert uv.min() >= -0.5 and uv[:, 0].max() <= 639.5 and uv[:, 1].max() <= 479.5
            # fills the image up to the 5 % margin along one axis
            span = np.maximum((uv.max(0) - uv.min(0)) / [640, 480], 0)
            assert span.max() > 0.9
            d = cam.view_dirs(V)
            np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
            assert cam.orthographic == ortho
            if not ortho:
                assert np.all(cam.to_camera(V)[:, 2] > 0)
                np.testing.assert_allclose(cam.project(cam.eye + 100 * cam.view_axis), cam.c, atol=1e-9)
            assert Camera.from_dict(json.loads(json.dumps(cam.to_dict()))).to_dict() == cam.to_dict()
    # frontal: the model's x goes to the image's right, y up
    cam = Camera.look_at(V, 0, 0, 400, 400)
    np.testing.assert_allclose(cam.R, np.diag([1.0, -1.0, -1.0]))
    a, b = cam.project(np.array([[-10.0, 0, 0], [10.0, 5, 0]]))
    assert b[0] > a[0] and b[1] < a[1]


# ----------------------------------------------------------------------------------------------------------------
# Occluding contours on analytic shapes


def _sphere_contour_errors(P, C, E, r):
    d = np.linalg.norm(E - C)
    e = (E - C) / d
    radial = np.abs(np.linalg.norm(P - C, axis=1) - r)
    plane = np.abs((P - C) @ e - r * r / d)
    return radial, plane


def _total_turning(q):
    t = np.diff(q, axis=0)
    a = np.arctan2(t[:, 1], t[:, 0])
    da = np.angle(np.exp(1j * np.diff(np.concatenate([a, a[:1]]))))
    return np.abs(da).sum()


def test_sphere_occluding_contour_perspective():
    r, C = 50.0, np.array([5.0, -3.0, 2.0])
    V, F = icosphere(4, r, C)
    assert len(F) == 5120
    cam = Camera.look_at(V, 25, 15, 500, 500, distance=300.0)
    polys = occluding_contours(V, F, cam)
    P, q, _ = all_points(polys)
    radial, plane = _sphere_contour_errors(P, C, cam.eye, r)
    d = np.linalg.norm(cam.eye - C)
    rc = r * np.sqrt(1 - (r / d) ** 2)  # radius of the contour circle
    length3d = sum(np.linalg.norm(np.diff(p.points3d, axis=0), axis=1).sum() for p in polys)
    turning = _total_turning(polys[0].points2d[:-1])
    print(f"\nsphere perspective: {len(polys)} polyline(s), {len(P)} points; max radial error "
          f"{radial.max() / r:.3%} of r, max tangency-plane error {plane.max() / r:.3%} of r; "
          f"3D length {length3d:.2f} mm vs analytic {2 * np.pi * rc:.2f} mm; total turning "
          f"{np.degrees(turning):.1f} deg (smooth closed convex curve: 360)")
    assert len(polys) == 1 and np.allclose(polys[0].points3d[0], polys[0].points3d[-1])  # one closed loop
    assert radial.max() < 0.01 * r and plane.max() < 0.01 * r
    assert abs(length3d / (2 * np.pi * rc) - 1) < 0.01  # all of it visible
    assert turning < np.radians(360 * 1.05)  # no zig-zag of edge chains
    check_surface_coordinates(polys, V, F, cam)


def test_sphere_occluding_contour_orthographic():
    r = 50.0
    V, F = icosphere(4, r)
    cam = Camera.look_at(V, 40, -20, 500, 500, orthographic=True)
    polys = occluding_contours(V, F, cam)
    P, q, _ = all_points(polys)
    radial = np.abs(np.linalg.norm(P, axis=1) - r)
    plane = np.abs(P @ cam.view_axis)  # the great circle perpendicular to the view axis
    print(f"\nsphere orthographic: {len(P)} points; max radial error {radial.max() / r:.3%} of r, "
          f"max distance to the great circle's plane {plane.max() / r:.3%} of r; 2D length "
          f"{polys[0].length_px:.1f} px vs {2 * np.pi * r * cam.scale:.1f} px")
    assert len(polys) == 1
    assert radial.max() < 0.01 * r and plane.max() < 0.01 * r
    assert abs(polys[0].length_px / (2 * np.pi * r * cam.scale) - 1) < 0.01
    check_surface_coordinates(polys, V, F, cam)


def _torus_inside(X, shrink=0.3):
    return (np.hypot(X[..., 0], X[..., 1]) - TORUS_R) ** 2 + X[..., 2] ** 2 < (TORUS_r - shrink) ** 2


def test_torus_occluding_contour_and_hidden_parts():
    R, r = TORUS_R, TORUS_r
    V, F = torus()
    cam = Camera.look_at(V, 20, 70, 600, 600)
    sc = Scene(V, F, cam)
    whole = occluding_contours(V, F, cam, hidden=False, scene=sc)
    visible = occluding_contours(V, F, cam, scene=sc)
    for polys, what in ((whole, "whole zero set"), (visible, "visible")):
        P, _, _ = all_points(polys)
        u = np.arctan2(P[:, 1], P[:, 0])
        Q = np.c_[R * np.cos(u), R * np.sin(u), 0 * u]  # centre of the tube's cross-section
        D = P - Q
        dist = np.linalg.norm(D, axis=1)
        n = D / dist[:, None]  # analytic normal at the nearest torus point
        S = Q + r * n
        ndv = np.abs(np.einsum("nc,nc->n", n, cam.view_dirs(S)))
        print(f"\ntorus ({what}): {len(P)} points; max distance to the surface {np.abs(dist - r).max() / r:.3%} "
              f"of r; max |n.v| at the nearest analytic point {ndv.max():.4f}")
        assert np.abs(dist - r).max() < 0.01 * r
        assert ndv.max() < 0.01
    # Hidden parts against ray marching through the analytic solid (eye to point, the last 3 mm excluded).
    P, _, fc = all_points(whole)
    vis = sc.visible(P, fc)
    D = P - cam.eye
    t = np.linspace(0.0, 1.0, 3000)[None, :, None]
    X = cam.eye + D[:, None, :] * t
    before = (1 - t[..., 0]) * np.linalg.norm(D, axis=1)[:, None] > 3.0
    truth = ~np.any(_torus_inside(X) & before, axis=1)
    disagree = np.mean(vis != truth)
    print(f"torus hidden-line test: {truth.mean():.1%} of the zero set visible (ray marching), "
          f"{vis.mean():.1%} kept; disagreement {disagree:.2%} (false visible {np.sum(vis & ~truth)}, "
          f"false hidden {np.sum(~vis & truth)} of {len(P)})")
    assert 0.5 < truth.mean() < 0.95  # the view hides part of the contour
    assert disagree < 0.02
    assert np.sum(vis & ~truth) <= 0.005 * len(P)


def test_torus_silhouette_is_the_outline_and_the_hole():
    V, F = torus()
    for (yaw, pitch), n_loops in (((0, 30), 2), ((20, 70), 1)):
        cam = Camera.look_at(V, yaw, pitch, 600, 600)
        lines = extract_contours(V, F, cam, kinds=("silhouette", "occluding"))
        sil = [p for p in lines if p.kind == "silhouette"]
        occ = [p for p in lines if p.kind == "occluding"]
        print(f"\ntorus yaw {yaw} pitch {pitch}: silhouette loops {[round(p.length_px) for p in sil]} px, "
              f"other occluding lines {[round(p.length_px) for p in occ]} px")
        assert len(sil) == n_loops and all(np.allclose(p.points3d[0], p.points3d[-1]) for p in sil)
        assert (len(occ) > 0) == (n_loops == 1)  # seen at 70 degrees the hole closes: its rim is an inner line
        check_surface_coordinates(lines, V, F, cam)


def test_no_suggestive_contours_on_a_cylinder():
    Vo, Fo = cylinder()
    Vc, Fc = cylinder(capped=True)
    counts = []
    for yaw, pitch in ((0, 0), (30, 20), (0, 60), (70, 10), (45, 45)):
        cam = Camera.look_at(Vo, yaw, pitch, 600, 600)
        raw = suggestive_contours(Vo, Fo, cam, threshold=0.0)
        sug = suggestive_contours(Vo, Fo, cam)
        capped = extract_contours(Vc, Fc, cam, kinds=("suggestive",))
        counts.append((yaw, pitch, len(raw), len(sug), len(capped)))
        assert sug == [] and capped == []
    print("\ncylinder suggestive polylines (yaw, pitch, open without threshold, open, capped after clean-up):",
          counts)


# ----------------------------------------------------------------------------------------------------------------
# Hidden-line removal


@pytest.mark.parametrize("visibility", ["ray", "zbuffer"])
def test_sphere_behind_a_plane_loses_its_hidden_contour(visibility):
    r, C = 30.0, np.array([0.0, 0.0, -100.0])
    Vs, Fs = icosphere(3, r, C)
    # a square at z = 0 covering x >= 0 (counter-clockwise seen from +z, the viewer's side)
    Vp = np.array([[0.0, -150, 0], [150, -150, 0], [150, 150, 0], [0, 150, 0]])
    Fp = np.array([[0, 1, 2], [0, 2, 3]]) + len(Vs)
    V, F = np.vstack([Vs, Vp]), np.vstack([Fs, Fp])
    cam = Camera(R=np.diag([1.0, -1.0, -1.0]), t=[0.0, 0.0, 400.0], width=400, height=400, f=500.0)
    polys = occluding_contours(V, F, cam, scene=Scene(V, F, cam, visibility=visibility))
    P, q, faces = all_points(polys)
    on_sphere = faces < len(Fs)
    edge_x = cam.project(Vp[:1])[0, 0]  # image column of the plane's edge x = 0
    # the analytic contour: circle of tangent points, the part left of the plane's edge (in the image) visible
    d = np.linalg.norm(cam.eye - C)
    rc = r * np.sqrt(1 - (r / d) ** 2)
    ang = np.linspace(0, 2 * np.pi, 20001)
    ring = C + (r * r / d) * np.array([0, 0, 1.0]) + rc * np.c_[np.cos(ang), np.sin(ang), 0 * ang]
    qr = cam.project(ring)
    vis_len = np.linalg.norm(np.diff(qr, axis=0), axis=1)[qr[:-1, 0] < edge_x].sum()
    got = sum(p.length_px for p in polys if p.faces[0] < len(Fs))
    print(f"\nsphere behind a plane ({visibility}): {on_sphere.sum()} contour points kept, max column "
          f"{q[on_sphere, 0].max():.2f} vs the plane's edge {edge_x:.2f}; visible length {got:.1f} px vs "
          f"analytic {vis_len:.1f} px")
    assert q[on_sphere, 0].max() <= edge_x + 0.5
    assert abs(got / vis_len - 1) < 0.01
    whole = occluding_contours(V, F, cam, hidden=False)
    assert all_points(whole)[1][:, 0].max() > edge_x + 20  # the part behind the plane existed


def test_closed_line_cut_by_an_occluder_stays_one_piece():
    # The plane hides the top of the sphere only: the visible contour is one arc through the loop's start.
    r, C = 30.0, np.array([0.0, 0.0, -100.0])
    Vs, Fs = icosphere(3, r, C)
    Vp = np.array([[-150.0, 15, 0], [150, 15, 0], [150, 150, 0], [-150, 150, 0]])
    V, F = np.vstack([Vs, Vp]), np.vstack([Fs, np.array([[0, 1, 2], [0, 2, 3]]) + len(Vs)])
    cam = Camera(R=np.diag([1.0, -1.0, -1.0]), t=[0.0, 0.0, 400.0], width=400, height=400, f=500.0)
    polys = [p for p in occluding_contours(V, F, cam) if p.faces[0] < len(Fs)]
    assert len(polys) == 1


# ----------------------------------------------------------------------------------------------------------------
# The SFM mean face


@pytest.fixture(scope="module")
def frontal(model):
    V, F = model.mean, model.triangles
    cam = Camera.look_at(V, 0, 0, 800, 800)
    features = landmark_feature_chains(model)
    extract_contours(V, F, cam, features=features)  # compile
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        lines = extract_contours(V, F, cam, features=features)
        times.append(time.perf_counter() - t0)
    return V, F, cam, features, lines, times


def test_sfm_frontal_contour_map(model, frontal):
    V, F, cam, features, lines, times = frontal
    counts = {k: (sum(p.kind == k for p in lines), sum(len(p) for p in lines if p.kind == k)) for k in KINDS}
    print(f"\nSFM mean face, frontal 800x800: extract_contours {min(times) * 1e3:.0f} ms (best of 3; "
          f"{', '.join(f'{t * 1e3:.0f}' for t in times)} ms); (polylines, points) per kind: {counts}")
    check_surface_coordinates(lines, V, F, cam)

    # suggestive contours along the nose
    P, _, _ = all_points(lines, "suggestive")
    nose = (np.abs(P[:, 0]) <= 20) & (P[:, 1] >= -10) & (P[:, 1] <= 30)
    left, right = nose & (P[:, 0] < -3), nose & (P[:, 0] > 3)
    print(f"suggestive points: {len(P)}, in the nose region {nose.sum()} ({left.sum()} left, {right.sum()} right "
          f"of the ridge)")
    assert left.sum() >= 20 and right.sum() >= 20

    # the silhouette lies on the border of the rendered mask and covers it
    sc = Scene(V, F, cam)
    bg = sc.background
    inner = cv2.erode((~bg).astype(np.uint8), np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8),
                      borderType=cv2.BORDER_CONSTANT, borderValue=0)
    border = np.argwhere((~bg) & (inner == 0))[:, ::-1].astype(float)  # (x, y) of outline pixels
    _, q, _ = all_points(lines, "silhouette")
    from scipy.spatial import cKDTree

    d_pts, _ = cKDTree(border).query(q)
    d_border, _ = cKDTree(q).query(border)
    print(f"silhouette: {len(q)} points, distance to the mask's border max {d_pts.max():.2f} px, mean "
          f"{d_pts.mean():.2f} px; {np.mean(d_border <= 2):.1%} of the {len(border)} border pixels within 2 px "
          f"of it; {counts['silhouette'][0]} polyline(s)")
    assert d_pts.max() <= 2.0
    assert np.mean(d_border <= 2) > 0.97

    # the boundary loop of the model is a (closed) boundary polyline through its vertices
    whole = mesh_boundaries(V, F, cam, hidden=False)
    loop = max(whole, key=len)
    Pl = loop.points3d
    dl, _ = cKDTree(Pl).query(V[model.boundary_loop])
    assert np.allclose(Pl[0], Pl[-1]) and dl.max() < 1e-9
    visible_b = mesh_boundaries(V, F, cam)
    print(f"boundary: {len(whole)} loop(s), the longest through all {len(model.boundary_loop)} boundary-loop "
          f"vertices; visible length {sum(p.length_px for p in visible_b):.0f} px")
    assert sum(p.length_px for p in visible_b) > 0.5 * loop.length_px  # the sides hide behind the cheeks

    # feature lines pass through their landmark vertices (all visible from the front)
    _, qf, _ = all_points(lines, "feature")
    ids = np.unique(np.concatenate([np.asarray(v) for v in features.values()]))
    df, _ = cKDTree(qf).query(cam.project(V[ids]))
    assert len({p.name for p in lines if p.kind == "feature"}) == len(features) and df.max() < 0.5


def test_sfm_side_view_hides_the_far_side(model):
    V, F = model.mean, model.triangles
    cam = Camera.look_at(V, 60, 10, 800, 800)
    feats = landmark_feature_chains(model)
    sc = Scene(V, F, cam)
    frac = {}
    for side in ("left", "right"):
        chains = {k: feats[k] for k in (f"{side}_upper_eyelid", f"{side}_lower_eyelid")}
        shown = sum(p.length_px for p in feature_lines(V, F, cam, chains, scene=sc))
        whole = sum(p.length_px for p in feature_lines(V, F, cam, chains, hidden=False, scene=sc))
        frac[side] = shown / whole
    # turned to the image's right by 60 degrees, the subject's left eye (model +x) is mostly behind the nose
    print(f"\nSFM yaw 60: visible fraction of the eyelid lines {frac}")
    assert frac["right"] > 0.99 and frac["left"] < 0.4
    sil = silhouettes(V, F, cam, scene=sc)
    assert len(sil) >= 1 and max(p.length_px for p in sil) > 1500
    assert occluding_contours(V, F, cam, scene=sc)  # the nose's contour over the cheek


# ----------------------------------------------------------------------------------------------------------------
# Clean-up and files


def _line(kind, y, x0=10.0, x1=190.0, n=40, name=""):
    x = np.linspace(x0, x1, n)
    q = np.c_[x, np.full(n, float(y))]
    return Polyline(kind, np.c_[q, np.zeros(n)], q, np.zeros(n, dtype=np.int64), np.tile([1.0, 0, 0], (n, 1)), name)


def test_remove_short():
    lines = [_line("occluding", 10, 0, 5), _line("occluding", 20, 0, 11.9), _line("occluding", 30, 0, 12.1),
             _line("occluding", 40, 0, 50, n=2), _line("suggestive", 50, 0, 50, n=1)]
    kept = remove_short(lines, image_size=(800, 600))  # 1.5 % of the 1000 px diagonal = 15 px
    assert [p.points2d[0, 1] for p in kept] == [40]
    kept = remove_short(lines, min_length_px=12.0, min_points=3)
    assert [p.points2d[0, 1] for p in kept] == [30]
    with pytest.raises(ValueError):
        remove_short(lines)


def test_png_svg_and_json(tmp_path, model, frontal):
    # one horizontal line per kind, each in its own band: the band's ink is the kind's colour
    demo = [_line(k, 20 + 30 * i) for i, k in enumerate(KINDS)]
    png = render_png(demo, 200, 170, tmp_path / "demo.png")
    img = cv2.imread(str(png))[:, :, ::-1].astype(int)
    seen = {}
    for i, k in enumerate(KINDS):
        band = img[10 + 30 * i: 30 + 30 * i, 40:160].reshape(-1, 3)
        ink = band[band.sum(1) < 3 * 250]
        assert len(ink), k
        darkest = ink[np.argmin(ink.sum(1))]
        seen[k] = tuple(int(c) for c in darkest)
        # antialiased: the darkest pixel is the style colour blended over white with coverage >= 50 %
        colour = np.array(STYLES[k]["color"], dtype=float)
        a = np.clip(((255 - darkest) @ (255 - colour)) / max((255 - colour) @ (255 - colour), 1), 0, 1)
        assert a >= 0.5 and np.abs(255 + a * (colour - 255) - darkest).max() <= 8, (k, seen[k])
    cols = np.array(list(seen.values()))
    assert min(np.abs(a - b).max() for i, a in enumerate(cols) for b in cols[i + 1:]) > 25
    print(f"\nPNG: darkest ink per kind {seen}")

    V, F, cam, features, lines, _ = frontal
    render_png(lines, cam.width, cam.height, tmp_path / "face.png")
    face = cv2.imread(str(tmp_path / "face.png"))[:, :, ::-1].reshape(-1, 3).astype(int)
    for k in {p.kind for p in lines}:
        assert np.any(np.abs(face - STYLES[k]["color"]).max(1) <= 8), k

    svg = write_svg(lines, cam.width, cam.height, tmp_path / "face.svg")
    root = ET.parse(svg).getroot()
    pl = [e for e in root.iter() if e.tag.endswith("polyline")]
    assert len(pl) == len(lines)
    assert sorted(e.get("class") for e in pl) == sorted(p.kind for p in lines)
    first = [p for p in lines if p.kind == pl[0].get("class")][0]
    xy = np.array([list(map(float, s.split(","))) for s in pl[0].get("points").split()])
    np.testing.assert_allclose(xy, first.points2d, atol=0.006)

    view = {"yaw": 0.0, "pitch": 0.0, "camera": cam.to_dict()}
    path = write_json(lines, view, cam.width, cam.height, tmp_path / "face.json")
    doc = load_json(path)
    assert doc["image_size"] == [800, 800] and doc["view"]["camera"]["f"] == cam.f
    back = from_json(doc, V, F)
    assert [p.kind for p in back] == [p.kind for p in lines]
    err2 = max(np.abs(a.points2d - b.points2d).max() for a, b in zip(back, lines))
    err3 = max(np.abs(a.points3d - b.points3d).max() for a, b in zip(back, lines))
    print(f"JSON round trip of {len(lines)} polylines: max 2D error {err2:.1e} px, 3D from barycentrics "
          f"{err3:.1e} mm; {path.stat().st_size / 1024:.0f} KiB")
    assert err2 < 1e-4 and err3 < 1e-4
    assert all(np.array_equal(a.faces, b.faces) for a, b in zip(back, lines))
    assert to_json(back, view, 800, 800)["polylines"] == json.loads(path.read_text())["polylines"]


def test_json_validation_errors(tmp_path):
    good = to_json([_line("feature", 5, name="nose")], {"yaw": 1}, 200, 100)

    def write(name, doc):
        p = tmp_path / name
        p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
        return p

    assert load_json(write("ok.json", good))["polylines"][0]["name"] == "nose"
    with pytest.raises(FormatVersionError, match="v2.json.*version 2"):
        load_json(write("v2.json", {**good, "version": 2}))
    cases = {
        "novers.json": ({k: v for k, v in good.items() if k != "version"}, "no 'version'"),
        "noview.json": ({k: v for k, v in good.items() if k != "view"}, "lacks 'view'"),
        "nopoly.json": ({k: v for k, v in good.items() if k not in ("polylines", "image_size")},
                        "lacks 'image_size', 'polylines'"),
        "size.json": ({**good, "image_size": [200]}, "image_size"),
        "kind.json": ({**good, "polylines": [{**good["polylines"][0], "kind": "crease"}]}, "unknown kind 'crease'"),
        "nobary.json": ({**good, "polylines": [{k: v for k, v in good["polylines"][0].items()
                                                if k != "barycentric"}]}, "polyline 0 lacks 'barycentric'"),
        "count.json": ({**good, "polylines": [{**good["polylines"][0], "faces": [0]}]}, "'faces' must be 40"),
        "ragged.json": ({**good, "polylines": [{**good["polylines"][0], "points2d": [[1, 2], [3]]}]}, "ragged"),
        "text.json": ("not json", "not a contour-map JSON file"),
        "list.json": ([1, 2], "not a JSON object"),
    }
    for name, (doc, msg) in cases.items():
        with pytest.raises(InputFileError, match=msg) as info:
            load_json(write(name, doc))
        assert name in str(info.value)
    with pytest.raises(InputFileError, match="missing.json: file not found"):
        load_json(tmp_path / "missing.json")
    # a failed write leaves an existing file untouched (atomic)
    target = write("keep.json", good)
    with pytest.raises(TypeError):
        write_json([_line("feature", 5)], {"bad": object()}, 10, 10, target)
    assert json.loads(target.read_text()) == good


def test_contours_command_writes_the_three_maps(tmp_path, capsys):
    import json
    import xml.etree.ElementTree as ET

    import cv2

    from workbench.cli import main
    from workbench.core.meshio import write_mesh
    from workbench.model.sfm import load_model

    m = load_model()
    obj = tmp_path / "mean.obj"
    write_mesh(obj, m.mean, m.triangles)
    png, svg, js = tmp_path / "c.png", tmp_path / "c.svg", tmp_path / "c.json"
    assert main(["contours", str(obj), "--view", "yaw=30,pitch=-10", "--size", "400", "-o", str(png),
                 "--svg", str(svg), "--json", str(js)]) == 0
    assert "polylines" in capsys.readouterr().out
    img = cv2.imread(str(png))
    assert img.shape == (400, 400, 3) and (img < 128).any()
    doc = json.loads(js.read_text())
    assert doc["version"] == 1 and doc["view"]["yaw"] == 30.0 and doc["image_size"] == [400, 400]
    kinds = {p["kind"] for p in doc["polylines"]}
    assert {"silhouette", "suggestive", "feature"} <= kinds
    assert ET.parse(svg).getroot().tag.endswith("svg")
