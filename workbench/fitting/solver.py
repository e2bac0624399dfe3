"""Gauss-Newton fitting of the model to 2D landmarks (paper sec. 4).

One solver serves both uses:

* the *identity fit*: several keyframes at once, unknowns ``u`` (shared) and
  each keyframe's ``R, t, e``;
* the *per-frame fit*: one frame, identity fixed, unknowns ``R, t, e`` with a
  temporal prior that pulls them towards the previous frame's values.

Energy (residuals in mm at the face, i.e. pixels divided by ``f / Z``):

    sum_k w_k |pi(R (I + E e)_k + t) - l_k|^2 / s^2
      + lambda_u |u|^2 + lambda_e |e|^2
      + lambda_te |e - e_prev|^2 + lambda_tt |t - t_prev|^2 + lambda_tr |rot(R R_prev^T)|^2

``u`` is in standard deviations of the PCA prior; ``e`` is box-bounded
(active-set: coefficients that leave the box are clamped and held there).
The sliding jaw points 0-7 and 9-16 are matched, at every outer iteration,
to the nearest projected model-contour candidate (see
:class:`LandmarkModel.jaw_vertices`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from workbench.core.camera import project, project_jacobian, rodrigues, skew
from workbench.model.expressions import ExpressionBasis
from workbench.model.landmarks import CHIN, JAW_LEFT, JAW_RIGHT
from workbench.model.sfm import FaceModel


@dataclass(frozen=True)
class FitWeights:
    """Weights of the fitting energy (see module docstring). Units: mm^-2 per coefficient^2."""

    identity: float = 2.0
    expression: float = 1.0
    jaw: float = 0.5
    temporal_expression: float = 6.0
    temporal_translation: float = 0.05
    temporal_rotation: float = 10000.0
    n_identity: int = 63


def _vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N = np.zeros_like(V)
    for k in range(3):
        np.add.at(N, F[:, k], n)
    return N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)


class LandmarkModel:
    """The model restricted to the vertices that landmarks can use.

    Parameters
    ----------
    model : FaceModel
    basis : ExpressionBasis
    """

    def __init__(self, model: FaceModel, basis: ExpressionBasis):
        self.model, self.basis = model, basis
        V = model.mean
        L = model.landmark_to_vertex
        fixed = L[L >= 0]
        chain = np.concatenate([model.contour_right, model.contour_left])
        # Vertices where the jaw-side silhouette can fall: outer cheeks and jaw.
        band = np.flatnonzero((np.abs(V[:, 0]) > 30.0) & (V[:, 1] < 50.0) & (V[:, 1] > -90.0))
        band = np.union1d(np.union1d(band, chain), model.boundary_loop[V[model.boundary_loop, 1] < 50.0])
        self.vertices = np.union1d(fixed, band)  # (C,) candidate vertex ids
        pos = {int(v): i for i, v in enumerate(self.vertices)}
        self.fixed_index = np.array([pos[int(v)] if v >= 0 else -1 for v in L])  # (68,)
        self.band_right = np.array([pos[int(v)] for v in band if V[v, 0] < 0])
        self.band_left = np.array([pos[int(v)] for v in band if V[v, 0] > 0])
        self.in_chain = np.isin(self.vertices, chain)
        self.mean = V[self.vertices]
        self.id_basis = np.ascontiguousarray(model.identity_basis[:, self.vertices])
        self.exp_basis = np.ascontiguousarray(basis.shapes[:, self.vertices])
        self.normals = _vertex_normals(V, model.triangles)[self.vertices]
        self._identity_key, self._identity = None, None

    def identity_positions(self, u: np.ndarray) -> np.ndarray:
        """(C, 3) neutral identity positions of the candidate vertices (cached for the last ``u``)."""
        key = u.tobytes()
        if key != self._identity_key:
            k = len(u)
            C = self.mean.shape[0]
            self._identity = self.mean + (u @ self.id_basis[:k].reshape(k, 3 * C)).reshape(C, 3)
            self._identity_key = key
        return self._identity

    def positions(self, u: np.ndarray, e: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
        """Model-space positions ``I + E e`` of the candidate vertices ``index`` (default all), (n, 3)."""
        I = self.identity_positions(u)
        if index is None:
            E, C = self.exp_basis.shape[:2]
            return I + (e @ self.exp_basis.reshape(E, 3 * C)).reshape(C, 3)
        return I[index] + np.einsum("e,eij->ij", e, self.exp_basis[:, index])

    def jaw_vertices(self, P, R, t, f, c, landmarks) -> np.ndarray:
        """Candidate index (into :attr:`vertices`) of every landmark for this pose.

        Fixed landmarks use the SFM mapping. Each sliding jaw point takes the
        nearest projected candidate of its side among the visible model-contour
        vertices and the vertices on the occluding contour (``|n . d| < 0.15``).

        Returns
        -------
        (68,) int
            -1 where the landmark has no vertex (60, 64 in the SFM).
        """
        idx = self.fixed_index.copy()
        X = P @ R.T + t
        d = X / np.linalg.norm(X, axis=1, keepdims=True)
        nd = np.einsum("ij,ij->i", self.normals @ R.T, d)
        uv = project(X, f, c)
        for side, lms in ((self.band_right, JAW_RIGHT), (self.band_left, JAW_LEFT)):
            ok = (np.abs(nd[side]) < 0.15) | (self.in_chain[side] & (nd[side] < 0.0))
            cand = side[ok] if ok.any() else side
            dist = np.linalg.norm(uv[cand][None, :, :] - landmarks[lms][:, None, :], axis=2)
            idx[lms] = cand[np.argmin(dist, axis=1)]
        return idx


@dataclass
class FrameState:
    """Pose and expression of one frame. ``R`` (3, 3), ``t`` (3,), ``e`` (E,)."""

    R: np.ndarray
    t: np.ndarray
    e: np.ndarray
    lm_index: np.ndarray = field(default_factory=lambda: np.full(68, -1))

    def copy(self) -> "FrameState":
        return FrameState(self.R.copy(), self.t.copy(), self.e.copy(), self.lm_index.copy())


def gauss_newton(
    lmodel: LandmarkModel,
    landmarks: list,
    states: list,
    u: np.ndarray,
    f: float,
    c: np.ndarray,
    weights: FitWeights,
    *,
    fit_identity: bool,
    prev: FrameState | None = None,
    iterations: int = 8,
    correspondence_every: int = 2,
) -> tuple[list, np.ndarray, float]:
    """Minimise the fitting energy over ``states`` (and ``u`` if ``fit_identity``).

    Parameters
    ----------
    lmodel : LandmarkModel
    landmarks : list of (68, 2) float
        Detected landmarks of each frame (no NaN).
    states : list of FrameState
        Starting values, one per frame; updated copies are returned.
    u : (K,) float
        Identity coefficients (start value when ``fit_identity``).
    f : float
        Focal length (px). ``c`` (2,) principal point (px).
    weights : FitWeights
    prev : FrameState, optional
        Previous frame's solution for the temporal prior (single-frame use).

    Returns
    -------
    states : list of FrameState
    u : (K,) float
    cost : float
        Final energy.
    """
    E = lmodel.basis.size
    lo, hi = lmodel.basis.lower, lmodel.basis.upper
    K = len(u) if fit_identity else 0
    n = len(states)
    npf = 6 + E
    states = [s.copy() for s in states]
    u = np.array(u, dtype=np.float64)
    lm_w = np.ones(68)
    lm_w[np.r_[JAW_RIGHT, JAW_LEFT]] = weights.jaw
    mu = 1e-3
    cost = np.inf

    def residuals(sts, uu, linearise):
        """Stacked residual vector; and Jacobian blocks if ``linearise``."""
        rs, blocks = [], []
        total = 0.0
        for i, (s, l) in enumerate(zip(sts, landmarks)):
            sel = np.flatnonzero(s.lm_index >= 0)
            ci = s.lm_index[sel]
            X = lmodel.positions(uu, s.e, ci) @ s.R.T + s.t
            scale = f / np.median(X[:, 2])  # px per mm at the face
            w = np.sqrt(lm_w[sel])[:, None] / scale
            r = ((project(X, f, c) - l[sel]) * w).ravel()
            total += r @ r + weights.expression * (s.e @ s.e)
            if prev is not None:
                dr = _rotvec(s.R @ prev.R.T)
                total += (weights.temporal_expression * np.sum((s.e - prev.e) ** 2)
                          + weights.temporal_translation * np.sum((s.t - prev.t) ** 2)
                          + weights.temporal_rotation * (dr @ dr))
            rs.append(r)
            if linearise:
                Jp = project_jacobian(X, f) * w[:, :, None]  # (m, 2, 3)
                m = sel.size
                J = np.empty((m, 2, npf + K))
                J[:, :, 0:3] = -np.einsum("mij,mjk->mik", Jp, skew(X - s.t))
                J[:, :, 3:6] = Jp
                JR = Jp @ s.R  # (m, 2, 3)
                J[:, :, 6:npf] = np.einsum("mij,emj->mie", JR, lmodel.exp_basis[:, ci])
                if K:
                    J[:, :, npf:] = np.einsum("mij,kmj->mik", JR, lmodel.id_basis[:K, ci])
                blocks.append(J.reshape(2 * m, npf + K))
        if fit_identity:
            total += weights.identity * (uu @ uu)
        return total, rs, blocks

    for it in range(iterations):
        if it % correspondence_every == 0:
            for s, l in zip(states, landmarks):
                s.lm_index = lmodel.jaw_vertices(lmodel.positions(u, s.e), s.R, s.t, f, c, l)
        cost, rs, blocks = residuals(states, u, True)
        N = n * npf + K
        H = np.zeros((N, N))
        g = np.zeros(N)
        for i, (r, J) in enumerate(zip(rs, blocks)):
            a = slice(i * npf, (i + 1) * npf)
            Jf, Ju = J[:, :npf], J[:, npf:]
            H[a, a] += Jf.T @ Jf
            g[a] += Jf.T @ r
            s = states[i]
            ee = slice(i * npf + 6, (i + 1) * npf)
            H[ee, ee] += weights.expression * np.eye(E)
            g[ee] += weights.expression * s.e
            if prev is not None:
                H[ee, ee] += weights.temporal_expression * np.eye(E)
                g[ee] += weights.temporal_expression * (s.e - prev.e)
                tt = slice(i * npf + 3, i * npf + 6)
                H[tt, tt] += weights.temporal_translation * np.eye(3)
                g[tt] += weights.temporal_translation * (s.t - prev.t)
                rr = slice(i * npf, i * npf + 3)
                H[rr, rr] += weights.temporal_rotation * np.eye(3)
                g[rr] += weights.temporal_rotation * _rotvec(s.R @ prev.R.T)
            if K:
                H[a, n * npf:] += Jf.T @ Ju
                H[n * npf:, a] += Ju.T @ Jf
                H[n * npf:, n * npf:] += Ju.T @ Ju
                g[n * npf:] += Ju.T @ r
        if K:
            H[n * npf:, n * npf:] += weights.identity * np.eye(K)
            g[n * npf:] += weights.identity * u
        # Expressions at a bound whose gradient pushes them outwards are held there.
        keep = np.ones(N, bool)
        for i, s in enumerate(states):
            ge = g[i * npf + 6:(i + 1) * npf]
            at_lo, at_hi = s.e <= lo + 1e-9, s.e >= hi - 1e-9
            keep[i * npf + 6:(i + 1) * npf] = ~((at_lo & (ge > 0)) | (at_hi & (ge < 0)))
        Hk = H[np.ix_(keep, keep)]
        step = np.zeros(N)
        step[keep] = -np.linalg.solve(Hk + mu * np.diag(np.diag(Hk) + 1e-9), g[keep])
        trial = []
        for i, s in enumerate(states):
            d = step[i * npf:(i + 1) * npf]
            e_new = np.clip(s.e + d[6:], lo, hi)
            trial.append(FrameState(rodrigues(d[:3]) @ s.R, s.t + d[3:6], e_new, s.lm_index))
        u_new = u + step[n * npf:] if K else u
        new_cost = residuals(trial, u_new, False)[0]
        if new_cost <= cost:
            states, u, cost = trial, u_new, new_cost
            mu = max(mu * 0.3, 1e-6)
        else:
            mu *= 10.0
        if np.abs(step).max() < 1e-5:
            break
    return states, u, cost


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix (small-angle accurate, robust at 0)."""
    cos = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    theta = np.arccos(cos)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    if theta < 1e-8:
        return w
    return w * theta / np.sin(theta)
