"""The fitting solver's kernels: the frame block's Jacobian against finite differences of its own residuals,
the compiled per-frame fit against the Python loop, the outline's hull against OpenCV's."""

from __future__ import annotations

import numpy as np

import cv2
import pytest

from workbench.core.camera import R_FRONTAL, project, rodrigues, transform
from workbench.fitting.correspondences import resolve_offsets
from workbench.fitting.fit import _pnp_state
from workbench.fitting.solver import (_NO_JACOBIAN, FitWeights, FrameState, LandmarkModel, _convex_hull, _frame_block,
                                      fit_frame, levenberg_marquardt)
from workbench.model.expressions import expression_basis
from workbench.model.landmarks import outline_jaw_landmarks


def _frame(model, rng, m=40, E=6, K=5):
    """A face 600 mm away, m of its vertices as the correspondences; half of them sliding (n n^T)."""
    idx = rng.choice(model.mean.shape[0], m, replace=False)
    I = model.mean[idx]
    exp_b = rng.normal(size=(E, m, 3)) * 2.0
    id_b = np.ascontiguousarray(model.identity_basis[:K, idx])
    e, u = rng.normal(size=E) * 0.5, rng.normal(size=K)
    R = rodrigues(rng.normal(size=3) * 0.2) @ R_FRONTAL
    t = np.array([10.0, -5.0, 600.0])
    f, c = 900.0, np.array([319.5, 239.5])
    Pm = np.tile(np.eye(2), (m, 1, 1))
    n = rng.normal(size=(m // 2, 2))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    Pm[: m // 2] = n[:, :, None] * n[:, None, :]
    sqrt_w = np.sqrt(rng.uniform(0.5, 1.0, m))
    landmarks = rng.uniform([100, 50], [540, 430], (m, 2))
    return dict(I=I, exp_b=exp_b, id_b=id_b, e=e, u=u, R=R, t=t, f=f, c=c, Pm=np.ascontiguousarray(Pm),
                sqrt_w=sqrt_w, l=landmarks), n


def _residuals(p, *, frozen=None):
    """The kernel's residuals at these parameters (identity as ``I + u id_b``); with ``frozen``, the px-per-mm
    scale ``f / median Z`` of the point where the Jacobian was taken, which the Jacobian holds constant."""
    I = p["I"] + np.einsum("k,kmj->mj", p["u"], p["id_b"])
    m = I.shape[0]
    r = np.empty(2 * m)
    _frame_block(I, p["exp_b"], p["id_b"], p["e"], p["R"], p["t"], p["f"], p["c"], p["Pm"], p["sqrt_w"], p["l"],
                 False, False, r, _NO_JACOBIAN)
    if frozen is not None:
        X = (I + np.einsum("e,emj->mj", p["e"], p["exp_b"])) @ p["R"].T + p["t"]
        r *= (p["f"] / np.median(X[:, 2])) / frozen  # undo the scale's own change
    return r


def test_frame_kernel_jacobian_matches_finite_differences(model):
    rng = np.random.default_rng(3)
    p, n = _frame(model, rng)
    m, E, K = p["I"].shape[0], p["e"].size, p["u"].size
    I = p["I"] + np.einsum("k,kmj->mj", p["u"], p["id_b"])
    r = np.empty(2 * m)
    J = np.empty((2 * m, 6 + E + K + 1))
    _frame_block(I, p["exp_b"], p["id_b"], p["e"], p["R"], p["t"], p["f"], p["c"], p["Pm"], p["sqrt_w"], p["l"],
                 True, True, r, J)
    np.testing.assert_allclose(r, _residuals(p), rtol=0, atol=1e-12)  # linearising does not change r
    X = (I + np.einsum("e,emj->mj", p["e"], p["exp_b"])) @ p["R"].T + p["t"]
    scale = p["f"] / np.median(X[:, 2])

    def moved(col, h):
        q = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in p.items()}
        if col < 3:  # rotation increment: R <- exp([w]_x) R
            w = np.zeros(3)
            w[col] = h
            q["R"] = rodrigues(w) @ p["R"]
        elif col < 6:
            q["t"][col - 3] += h
        elif col < 6 + E:
            q["e"][col - 6] += h
        elif col < 6 + E + K:
            q["u"][col - 6 - E] += h
        else:  # log focal
            q["f"] = p["f"] * np.exp(h)
        return q

    for col in range(J.shape[1]):
        h = 1e-6
        num = (_residuals(moved(col, h), frozen=scale) - _residuals(moved(col, -h), frozen=scale)) / (2 * h)
        np.testing.assert_allclose(J[:, col], num, rtol=1e-5, atol=1e-7, err_msg=f"column {col}")
    # The sliding points count only across their outline: their residual lies along their normal n.
    slide = r.reshape(m, 2)[: m // 2]
    np.testing.assert_allclose(slide[:, 0] * n[:, 1] - slide[:, 1] * n[:, 0], 0.0, atol=1e-12)
    assert np.abs(slide).max() > 1e-3  # and is not zero


@pytest.mark.parametrize("with_prev", [True, False])
def test_compiled_frame_fit_is_the_python_loop(model, with_prev):
    """:func:`fit_frame` (one numba kernel) takes the steps of :func:`levenberg_marquardt` on one frame: a
    head turned 25 degrees, a smile, detector-like noise, the shipped landmark offsets and weights."""
    basis = expression_basis(model, "extended")
    offsets = resolve_offsets("detector", "dlib")
    lmodel = LandmarkModel(model, basis, offsets)
    rng = np.random.default_rng(5)
    u = rng.normal(size=model.identity_basis.shape[0]) * 0.8
    e = np.clip(rng.uniform(0, 0.6, basis.size), basis.lower, basis.upper)
    R = rodrigues(np.radians([4.0, 25.0, -3.0])) @ R_FRONTAL
    t, f, c = np.array([12.0, -8.0, 650.0]), 1100.0, np.array([639.5, 359.5])
    V = model.identity_mesh(u) + np.tensordot(e, basis.shapes, 1)
    L = model.landmark_to_vertex
    has = L >= 0
    uv = project(transform(V, R, t), f, c)
    # where the detector would put them: each vertex plus its offset (60 and 64 have no vertex: never read)
    landmarks = project(transform(V[np.where(has, L, L[8])] + offsets, R, t), f, c)
    landmarks[:17] = outline_jaw_landmarks(uv, L)[0]  # the sliding jaw points, on the outline
    landmarks += rng.normal(size=(68, 2)) * 1.5
    prev = FrameState(rodrigues(np.radians([1.0, -2.0, 0.5])) @ R, t + [2.0, 1.0, -5.0], e * 0.7) if with_prev else None
    start = prev.copy() if with_prev else _pnp_state(model, landmarks, f, c, basis.size)  # FrameFitter's starts
    W = FitWeights()
    n_it = 8 if with_prev else 32
    (py,), _, cost_py, _ = levenberg_marquardt(lmodel, [landmarks], [start], u, f, c, W, fit_identity=False, prev=prev,
                                              iterations=n_it)
    nb, cost_nb = fit_frame(lmodel, landmarks, start, u, f, c, W, prev=prev, iterations=n_it)
    np.testing.assert_array_equal(nb.lm_index, py.lm_index)  # the same outline matches
    np.testing.assert_allclose(nb.lm_normal, py.lm_normal, rtol=0, atol=1e-12)
    np.testing.assert_allclose(nb.R, py.R, rtol=0, atol=1e-10)
    np.testing.assert_allclose(nb.t, py.t, rtol=0, atol=1e-8)  # mm
    np.testing.assert_allclose(nb.e, py.e, rtol=0, atol=1e-9)
    assert cost_nb == pytest.approx(cost_py, rel=1e-10)
    # and the fit found the face: rotation within 2 degrees of the truth
    cos = (np.trace(nb.R.T @ R) - 1) / 2
    assert np.degrees(np.arccos(min(cos, 1.0))) < 2.0


def test_outline_hull_is_opencvs():
    """The compiled hull (any starting order) has OpenCV's vertices, ties and collinear points included."""
    rng = np.random.default_rng(2)
    for n in (3, 10, 200, 1259):
        for trial in range(20):
            uv = rng.normal(size=(n, 2)) * 100 + 300
            if trial % 2:
                uv = np.round(uv / 4)  # many points on one line, repeated coordinates
            ours = _convex_hull(uv, rng.permutation(n))
            ref = cv2.convexHull(uv.astype(np.float32), clockwise=False, returnPoints=False).ravel()
            assert sorted(ours.tolist()) == sorted(ref.tolist())
