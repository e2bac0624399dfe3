"""The fitting solver's frame kernel: its Jacobian against finite differences of its own residuals."""

from __future__ import annotations

import numpy as np

from workbench.core.camera import R_FRONTAL, rodrigues
from workbench.fitting.solver import _NO_JACOBIAN, _frame_block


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
