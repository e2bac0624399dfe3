"""Shape-preserving landmark deformation (paper sec. 5.2, eq. 7).

For a group G with landmarks g_i (in drawing order) and the stroke's key
points s_i, the deformed group minimises

    E(g^) = sum_i |g^_i - s_i|^2 + w sum_i (1 - cos(gamma^_i - gamma_i)),

gamma_i being the direction angle of the segment g_{i+1} - g_i. The first
term follows the stroke, the second keeps the group's segment directions (its
shape). Coordinates are face units (outer-eye-corner distance = 1), so ``w``
has the same meaning on every video. The gradient of the angle term of a
segment d^ = g^_{i+1} - g^_i is

    d/d(d^) [1 - cos] = -(e - cos * e^) / |d^|,   e = d/|d|, e^ = d^/|d^|,

The paper replaces |d^| in the denominator by the original |d|. That moves
the stationary point away from the minimum of E when a stroke rescales the
group, so we keep the exact |d^| and only floor it at a quarter of |d| (a
stroke that collapses a segment cannot blow the step up).
Gradient descent with backtracking, from g^ = s, stops when the energy
changes by less than ``tol`` relatively.
"""

from __future__ import annotations

import numba
import numpy as np

#: Default weight of the shape prior (face units). See docs/sketch.md.
WEIGHT = 0.05


@numba.njit(cache=True)
def _energy(gh, s, d0, w):
    e = 0.0
    for i in range(gh.shape[0]):
        e += (gh[i, 0] - s[i, 0]) ** 2 + (gh[i, 1] - s[i, 1]) ** 2
    for i in range(gh.shape[0] - 1):
        dx, dy = gh[i + 1, 0] - gh[i, 0], gh[i + 1, 1] - gh[i, 1]
        n = np.sqrt(dx * dx + dy * dy)
        m = np.sqrt(d0[i, 0] ** 2 + d0[i, 1] ** 2)
        if n > 0 and m > 0:
            e += w * (1.0 - (dx * d0[i, 0] + dy * d0[i, 1]) / (n * m))
        else:
            e += w
    return e


@numba.njit(cache=True)
def _gradient(gh, s, d0, w, grad):
    n_pts = gh.shape[0]
    for i in range(n_pts):
        grad[i, 0] = 2.0 * (gh[i, 0] - s[i, 0])
        grad[i, 1] = 2.0 * (gh[i, 1] - s[i, 1])
    for i in range(n_pts - 1):
        dx, dy = gh[i + 1, 0] - gh[i, 0], gh[i + 1, 1] - gh[i, 1]
        n = np.sqrt(dx * dx + dy * dy)
        m = np.sqrt(d0[i, 0] ** 2 + d0[i, 1] ** 2)
        if n == 0 or m == 0:
            continue
        ex, ey = d0[i, 0] / m, d0[i, 1] / m
        hx, hy = dx / n, dy / n
        c = ex * hx + ey * hy
        den = max(n, 0.25 * m)  # exact |d^|, floored (see the module docstring)
        gx = -w * (ex - c * hx) / den
        gy = -w * (ey - c * hy) / den
        grad[i + 1, 0] += gx
        grad[i + 1, 1] += gy
        grad[i, 0] -= gx
        grad[i, 1] -= gy


@numba.njit(cache=True)
def _descend(s, g, w, tol, max_iter):
    gh = s.copy()
    d0 = g[1:] - g[:-1]
    grad = np.empty_like(gh)
    e = _energy(gh, s, d0, w)
    step = 0.5
    it = 0
    for it in range(max_iter):
        _gradient(gh, s, d0, w, grad)
        while True:
            trial = gh - step * grad
            e_new = _energy(trial, s, d0, w)
            if e_new <= e or step < 1e-12:
                break
            step *= 0.5
        change = e - e_new
        if e_new <= e:
            gh = trial
        if change <= tol * max(abs(e), 1e-12):
            e = min(e, e_new)
            break
        e = e_new
        step = min(step * 1.5, 0.5)
    return gh, e, it + 1


def deform_group(keypoints: np.ndarray, group: np.ndarray, *, weight: float = WEIGHT, tol: float = 1e-9,
                 max_iter: int = 500) -> tuple[np.ndarray, float, int]:
    """Minimise eq. 7.

    Parameters
    ----------
    keypoints : (n, 2) float
        The stroke's key points s_i (face units), in the group's order.
    group : (n, 2) float
        The group's original landmarks g_i (face units).
    weight : float
        w, the shape prior's weight.

    Returns
    -------
    deformed : (n, 2) float
    energy : float
    iterations : int
    """
    s = np.ascontiguousarray(keypoints, dtype=np.float64)
    g = np.ascontiguousarray(group, dtype=np.float64)
    gh, e, it = _descend(s, g, float(weight), float(tol), int(max_iter))
    return gh, float(e), int(it)


def segment_angle_error(points: np.ndarray, group: np.ndarray) -> float:
    """Mean absolute difference (radians) of segment directions between (n, 2) ``points`` and ``group``."""
    a = np.diff(points, axis=0)
    b = np.diff(group, axis=0)
    d = np.arctan2(a[:, 1], a[:, 0]) - np.arctan2(b[:, 1], b[:, 0])
    return float(np.abs(np.angle(np.exp(1j * d))).mean())
