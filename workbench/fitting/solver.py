"""Levenberg-Marquardt fitting of the model to 2D landmarks (paper sec. 4).

One energy and one step serve both uses:

* the *identity fit*: several keyframes at once, unknowns ``u`` (shared) and
  each keyframe's ``R, t, e`` (:func:`levenberg_marquardt`, Python around
  compiled frame blocks);
* the *per-frame fit*: one frame, identity fixed, unknowns ``R, t, e`` with a
  temporal prior that pulls them towards a given previous state (``FrameFitter``
  passes the previous frame's, its pose moved on by ``temporal_velocity`` of its
  last motion) (:func:`fit_frame`: the same loop in one compiled kernel, for
  streams).
  The two share the frame block, the frame's normal equations and the
  priors.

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

import numba
import numpy as np
from numba.extending import register_jitable

from workbench.core.camera import project, rodrigues, rotation_vector, transform
from workbench.model.expressions import ExpressionBasis
from workbench.model.landmarks import JAW_LEFT, JAW_RIGHT
from workbench.model.sfm import FaceModel


@dataclass(frozen=True)
class FitWeights:
    """Weights of the fitting energy (see module docstring). Units: mm^-2 per coefficient^2."""

    identity: float = 8.0
    expression: float = 1.0
    jaw: float = 0.5
    temporal_expression: float = 6.0
    temporal_translation: float = 0.05
    temporal_rotation: float = 10000.0
    #: The per-frame fit's temporal prior (and its start) is the previous pose moved on by this share of
    #: the last frame's motion (rotation and translation; 0: the previous pose itself). A prior that pulls
    #: towards the previous pose lags a turning head (docs/fitting.md, "The temporal prior").
    temporal_velocity: float = 0.5
    n_identity: int = 63
    #: Prior on log focal length (mm^2 per log-unit^2) towards ``focal_prior_factor`` x the image's longer side.
    focal: float = 1.0
    focal_prior_factor: float = 1.0
    #: The identity and focal priors are per frame of a joint fit (multiplied by the keyframe count): the
    #: keyframes share one detector's bias, which does not average out over frames (docs/fitting.md).
    per_frame_priors: bool = True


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
    offsets : (68, 3) float, optional
        Where a detector's fixed landmarks sit relative to their SFM vertices,
        in the model frame (mm; learnt by
        :func:`workbench.evaluate.fit3d.learn_landmark_offsets`). A landmark
        with an offset gets a candidate row of its own: the vertex's position,
        identity and expression rows, shifted by the offset, so it moves with
        the face. Default: none (the landmarks are the vertices).
    """

    def __init__(self, model: FaceModel, basis: ExpressionBasis, offsets: np.ndarray | None = None):
        self.model, self.basis = model, basis
        V = model.mean
        L = model.landmark_to_vertex
        fixed = L[L >= 0]
        chain = np.concatenate([model.contour_right, model.contour_left])
        # Vertices where the jaw-side silhouette can fall: outer cheeks and jaw.
        band = np.flatnonzero((np.abs(V[:, 0]) > 30.0) & (V[:, 1] < 50.0) & (V[:, 1] > -90.0))
        band = np.union1d(np.union1d(band, chain), model.boundary_loop[V[model.boundary_loop, 1] < 50.0])
        real = np.union1d(fixed, band)
        pos = {int(v): i for i, v in enumerate(real)}
        self.fixed_index = np.array([pos[int(v)] if v >= 0 else -1 for v in L])  # (68,)
        shifted = [] if offsets is None else [k for k in range(68) if L[k] >= 0 and np.any(offsets[k] != 0)]
        #: (C,) the model vertex of each candidate row (a vertex repeats for a landmark with an offset).
        self.vertices = np.r_[real, L[shifted]].astype(np.int64)
        #: (C, 3) what each row adds to its vertex (mm, model frame).
        self.row_offsets = np.zeros((len(self.vertices), 3))
        for j, k in enumerate(shifted):
            self.fixed_index[k] = len(real) + j
            self.row_offsets[len(real) + j] = offsets[k]
        in_band = np.r_[np.isin(real, band), np.zeros(len(shifted), bool)]
        self.is_right = in_band & (V[self.vertices, 0] < 0)  # (C,) jaw candidates of the subject's right
        self.is_left = in_band & (V[self.vertices, 0] > 0)
        self.mean = V[self.vertices] + self.row_offsets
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

    def pin_identity(self, u: np.ndarray, mesh: np.ndarray) -> None:
        """Use the neutral identity ``mesh`` (N, 3) for coefficients ``u``.

        For an identity given as a mesh (an edited or refined identity need not lie in the PCA span):
        :meth:`identity_positions` returns its candidate rows (offsets included) while it is called
        with these ``u``.
        """
        positions = np.asarray(mesh, dtype=np.float64)[self.vertices] + self.row_offsets
        if positions.shape != self.mean.shape:
            raise ValueError(f"positions {positions.shape} do not match the candidate vertices {self.mean.shape}")
        self._identity_key, self._identity = np.asarray(u, dtype=np.float64).tobytes(), positions

    def positions(self, u: np.ndarray, e: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
        """Model-space positions ``I + E e`` of the candidate vertices ``index`` (default all), (n, 3)."""
        I = self.identity_positions(u)
        if index is None:
            E, C = self.exp_basis.shape[:2]
            return I + (e @ self.exp_basis.reshape(E, 3 * C)).reshape(C, 3)
        return I[index] + np.einsum("e,eij->ij", e, self.exp_basis[:, index])

    def jaw_vertices(self, P, R, t, f, c, landmarks) -> tuple[np.ndarray, np.ndarray]:
        """Candidate vertex of every landmark for this pose, and the outline normal of the jaw points.

        Fixed landmarks use the SFM mapping. The sliding jaw points are matched
        to the face's projected *outline*, which is what a detector marks: the
        convex hull of the projected candidate vertices (the jaw side of a face
        is convex in the image). Each jaw point takes the nearest hull vertex of
        its side; frontal, these are the mask edge (the SFM's jaw line); turned
        away, the cheek's occluding contour. Only the distance across the
        outline is penalised (residual projected on the outline normal), since
        where along the jaw a detector puts its points is not well defined.

        Returns
        -------
        index : (68,) int
            Index into :attr:`vertices`; -1 where the landmark has no vertex
            (60, 64 in the SFM).
        normal : (68, 2) float
            Unit outline normal in the image for jaw points 0-7, 9-16; zero
            for the others (their full 2D residual counts).
        """
        idx = self.fixed_index.copy()
        normal = np.zeros((68, 2))
        uv = project(transform(P, R, t), f, c)
        # The per-frame kernel's hull (the same vertices as cv2.convexHull, tested), so both fits match alike.
        hull = _convex_hull(uv, np.argsort(uv[:, 0], kind="stable"))
        _match_outline(uv, hull, self.is_right, self.is_left, np.asarray(landmarks, np.float64), JAW_RIGHT, JAW_LEFT,
                       idx, normal)
        return idx, normal


@dataclass
class FrameState:
    """Pose and expression of one frame. ``R`` (3, 3), ``t`` (3,), ``e`` (E,)."""

    R: np.ndarray
    t: np.ndarray
    e: np.ndarray
    lm_index: np.ndarray = field(default_factory=lambda: np.full(68, -1))
    lm_normal: np.ndarray = field(default_factory=lambda: np.zeros((68, 2)))

    def copy(self) -> "FrameState":
        return FrameState(self.R.copy(), self.t.copy(), self.e.copy(), self.lm_index.copy(), self.lm_normal.copy())


# Stays whole (about 180 lines): one Levenberg-Marquardt loop over residual and Jacobian blocks that share
# the same per-iteration arrays (correspondences, priors); each frame's block is one numba kernel
# (:func:`_frame_block`), the rest is small dense algebra.
def levenberg_marquardt(
    lmodel: LandmarkModel,
    landmarks: list,
    states: list,
    u: np.ndarray,
    f: float,
    c: np.ndarray,
    weights: FitWeights,
    *,
    fit_identity: bool,
    fit_focal: bool = False,
    focal_prior: float | None = None,
    prev: FrameState | None = None,
    iterations: int = 8,
    correspondence_every: int = 2,
) -> tuple[list, np.ndarray, float, float]:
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
    f : float
        Focal length (estimated when ``fit_focal``, with the prior
        ``weights.focal * log(f / focal_prior)^2``).
    """
    E = lmodel.basis.size
    c = np.asarray(c, dtype=np.float64)  # the frame kernel's principal point
    lo, hi = lmodel.basis.lower, lmodel.basis.upper
    K = len(u) if fit_identity else 0
    # The shared unknowns' priors count once per frame fitted jointly: the frames share one
    # detector's bias, which does not average out, so more keyframes must not drown the prior.
    n_shared = len(states) if weights.per_frame_priors else 1
    lam_u, lam_f = weights.identity * n_shared, weights.focal * n_shared
    Ks = K + int(fit_focal)  # shared unknowns: identity, then log focal
    log_f0 = np.log(focal_prior) if focal_prior else np.log(f)
    npf = 6 + E
    prior_args = _prior_args(weights, prev)
    states = [s.copy() for s in states]
    u = np.array(u, dtype=np.float64)
    lm_w = _landmark_weights(weights)
    mu = 1e-3
    cost = np.inf

    # What depends only on a frame's landmark correspondence (which changes every
    # ``correspondence_every`` iterations, not with each trial step): selected landmarks, their
    # candidate vertices, weights, outline projectors and the basis rows; kept per frame while the
    # state's ``lm_index``/``lm_normal`` arrays are the same objects.
    corr = {}

    def correspondence(i, s):
        hit = corr.get(i)
        if hit is not None and hit[0] is s.lm_index and hit[1] is s.lm_normal:
            return hit[2]
        sel = np.flatnonzero(s.lm_index >= 0)
        ci = s.lm_index[sel]
        n_ = s.lm_normal[sel]
        across = np.any(n_ != 0, axis=1)
        Pm = np.where(across[:, None, None], n_[:, :, None] * n_[:, None, :], np.eye(2))
        # C-contiguous blocks: one compiled variant of the frame kernel, and its loops read them in order.
        data = (sel, ci, np.sqrt(lm_w[sel]), np.ascontiguousarray(Pm), l_sel(i, sel),
                np.ascontiguousarray(lmodel.exp_basis[:, ci]),
                np.ascontiguousarray(lmodel.id_basis[:K, ci]) if K else np.zeros((0, sel.size, 3)))
        corr[i] = (s.lm_index, s.lm_normal, data)
        return data

    def l_sel(i, sel):
        return np.ascontiguousarray(landmarks[i][sel], dtype=np.float64)

    def residuals(sts, uu, f, linearise):
        """Stacked residual vector; and Jacobian blocks if ``linearise``."""
        rs, blocks = [], []
        total = 0.0
        for i, s in enumerate(sts):
            sel, ci, sqrt_w, Pm, l_s, exp_b, id_b = correspondence(i, s)
            m = sel.size
            r = np.empty(2 * m)
            J = np.empty((2 * m, npf + Ks)) if linearise else _NO_JACOBIAN
            _frame_block(lmodel.identity_positions(uu)[ci], exp_b, id_b, s.e, s.R, s.t, float(f), c, Pm, sqrt_w,
                         l_s, fit_focal, linearise, r, J)
            total += r @ r + _frame_priors(s.e, s.t, s.R, *prior_args)
            rs.append(r)
            if linearise:
                blocks.append(J)
        if fit_identity:
            total += lam_u * (uu @ uu)
        if fit_focal:
            total += lam_f * (np.log(f) - log_f0) ** 2
        return total, rs, blocks

    for it in range(iterations):
        if it % correspondence_every == 0:
            for s, l in zip(states, landmarks):
                s.lm_index, s.lm_normal = lmodel.jaw_vertices(lmodel.positions(u, s.e), s.R, s.t, f, c, l)
        cost, rs, blocks = residuals(states, u, f, True)
        # Normal equations in blocks: A_i (per frame), B_i (frame-identity), C (identity).
        A, B, g_f = [], [], []
        C = np.diag(np.r_[np.full(K, lam_u), [lam_f] * fit_focal]).astype(float) if Ks else None
        g_u = np.r_[lam_u * u, [lam_f * (np.log(f) - log_f0)] * fit_focal].astype(float) if Ks else None
        for i, (r, J) in enumerate(zip(rs, blocks)):
            s = states[i]
            Jf, Ju = J[:, :npf], J[:, npf:]
            Ai, gi, held = _frame_system(Jf, r, s.e, s.t, s.R, lo, hi, mu, *prior_args)
            A.append(Ai)
            g_f.append(gi)
            if Ks:
                Bi = Jf.T @ Ju
                Bi[held] = 0.0
                B.append(Bi)
                C += Ju.T @ Ju
                g_u += Ju.T @ r
        steps_f = []
        du = None
        if Ks:
            # Schur complement: eliminate the per-frame blocks, solve for the identity, back-substitute.
            C[np.diag_indices(Ks)] += mu * np.diag(C)
            S, rhs = C.copy(), g_u.copy()
            AiB, Aig = [], []
            for Ai, Bi, gi in zip(A, B, g_f):
                X = np.linalg.solve(Ai, np.column_stack([Bi, gi]))
                AiB.append(X[:, :Ks])
                Aig.append(X[:, Ks])
                S -= Bi.T @ X[:, :Ks]
                rhs -= Bi.T @ X[:, Ks]
            du = -np.linalg.solve(S, rhs)
            steps_f = [-(x + y @ du) for x, y in zip(Aig, AiB)]
        else:
            steps_f = [-np.linalg.solve(Ai, gi) for Ai, gi in zip(A, g_f)]
        step_max = max(np.abs(np.concatenate(steps_f)).max(), np.abs(du).max() if Ks else 0.0)
        trial = []
        for s, d in zip(states, steps_f):
            e_new = np.minimum(np.maximum(s.e + d[6:], lo), hi)  # np.clip's overhead is 10x this
            trial.append(FrameState(rodrigues(d[:3]) @ s.R, s.t + d[3:6], e_new, s.lm_index, s.lm_normal))
        u_new = u + du[:K] if K else u
        f_new = f * np.exp(du[K]) if fit_focal else f
        new_cost = residuals(trial, u_new, f_new, False)[0]
        accepted = new_cost <= cost
        if accepted:
            states, u, f, cost = trial, u_new, f_new, new_cost
        mu = _damping(accepted, mu)
        if step_max < 1e-5:
            break
    return states, u, cost, f


_NO_JACOBIAN = np.empty((0, 0))


def _landmark_weights(weights: FitWeights) -> np.ndarray:
    """(68,) weight of each landmark's residual: 1, the sliding jaw points ``weights.jaw``."""
    w = np.ones(68)
    w[np.r_[JAW_RIGHT, JAW_LEFT]] = weights.jaw
    return w


def _prior_args(weights: FitWeights, prev: FrameState | None) -> tuple:
    """The trailing arguments of :func:`_frame_priors` and :func:`_frame_system`: whether there is a
    previous frame, its ``e, t, R`` (placeholders without one) and the four prior weights."""
    if prev is None:
        has_prev, pe, pt, pR = False, np.zeros(0), np.zeros(3), np.eye(3)
    else:
        has_prev, pe, pt, pR = True, prev.e, prev.t, prev.R
    return (has_prev, np.asarray(pe, np.float64), np.asarray(pt, np.float64), np.asarray(pR, np.float64),
            float(weights.expression), float(weights.temporal_expression), float(weights.temporal_translation),
            float(weights.temporal_rotation))


# register_jitable: plain Python in the identity fit's loop, compiled into the per-frame kernel.
@register_jitable
def _damping(accepted, mu):
    """The Levenberg-Marquardt damping after a trial step: lowered when the step was taken, raised
    tenfold when it was not."""
    return max(mu * 0.3, 1e-6) if accepted else mu * 10.0


@register_jitable
def _frame_priors(e, t, R, has_prev, pe, pt, pR, w_e, w_te, w_tt, w_tr):
    """A frame's prior energy (mm^2): ``w_e |e|^2``, and with a previous frame the temporal terms."""
    total = w_e * (e @ e)
    if has_prev:
        dr = rotation_vector(R @ pR.T)
        # ndarray.sum: np.sum's own sums, without its dispatch (a sixth of a frame's residual call)
        total += w_te * ((e - pe) ** 2).sum() + w_tt * ((t - pt) ** 2).sum() + w_tr * (dr @ dr)
    return total


@register_jitable
def _frame_system(Jf, r, e, t, R, lo, hi, mu, has_prev, pe, pt, pR, w_e, w_te, w_tt, w_tr):
    """One frame's damped normal equations ``A d = -g`` in (rotation increment, translation, e).

    ``Jf`` (2m, 6 + E) and ``r`` (2m,) are the frame's Jacobian and residuals
    (:func:`_frame_block`); the priors add their diagonal and gradient terms.
    Expressions at a bound whose gradient pushes them outwards are held there
    (their row and column become the identity, their gradient 0), then the
    diagonal is damped by ``1 + mu``. Returns ``A`` (6 + E, 6 + E), ``g``
    (6 + E,) and ``held`` (6 + E,) bool.
    """
    npf = Jf.shape[1]
    A = Jf.T @ Jf
    g = Jf.T @ r
    # Scalar loops rather than masked array expressions: they compile in a fraction of the time (the
    # kernel took 24 s to compile with those), and as Python they are a few dozen cheap steps.
    rot = rotation_vector(R @ pR.T) if has_prev else np.zeros(3)
    for i in range(npf):
        if i >= 6:
            A[i, i] += (w_e + w_te) if has_prev else w_e
            g[i] += w_e * e[i - 6]
            if has_prev:
                g[i] += w_te * (e[i - 6] - pe[i - 6])
        elif has_prev and i >= 3:
            A[i, i] += w_tt
            g[i] += w_tt * (t[i - 3] - pt[i - 3])
        elif has_prev:
            A[i, i] += w_tr
            g[i] += w_tr * rot[i]
    held = np.zeros(npf, np.bool_)  # the pose is never held
    for i in range(6, npf):
        q = i - 6
        held[i] = (e[q] <= lo[q] + 1e-9 and g[i] > 0) or (e[q] >= hi[q] - 1e-9 and g[i] < 0)
    for i in range(npf):
        if held[i]:
            A[i, :] = 0.0
            A[:, i] = 0.0
            A[i, i] = 1.0
            g[i] = 0.0
    for i in range(npf):
        A[i, i] += mu * (A[i, i] + 1e-9)
    return A, g, held


def fit_frame(lmodel: LandmarkModel, landmarks: np.ndarray, start: FrameState, u: np.ndarray, f: float,
              c: np.ndarray, weights: FitWeights, *, prev: FrameState | None = None, iterations: int = 8,
              correspondence_every: int = 2, order: np.ndarray | None = None) -> tuple[FrameState, float]:
    """The per-frame fit: :func:`levenberg_marquardt` for one frame with the identity fixed, compiled.

    The same energy, steps and acceptance as the Python loop, in one numba
    kernel (:func:`_fit_frame`) that holds no GIL: stage 1 of a stream runs
    it while the other threads run Python.

    Parameters
    ----------
    landmarks : (68, 2) float
        The frame's landmarks (px, no NaN).
    start : FrameState
        Starting pose and expression.
    u : (K,) float
        Identity coefficients (or those :meth:`LandmarkModel.pin_identity` was given).
    f : float
        Focal length (px). ``c`` (2,) principal point (px).
    prev : FrameState, optional
        The state the temporal prior pulls towards: the previous frame's solution, or
        (``FrameFitter``) its pose moved on by ``temporal_velocity`` of its last motion.
    order : (C,) int, optional
        A permutation of the candidates, which the outline's hull sorts in
        place by image position. Pass the same array frame after frame
        (:class:`~workbench.fitting.fit.FrameFitter` does): from the last
        frame's order the sort costs microseconds. Default: a fresh one.

    Returns
    -------
    state : FrameState
    cost : float
        Final energy (mm^2).
    """
    b = lmodel.basis
    R, t, e, idx, normal, cost = _fit_frame(
        lmodel.identity_positions(np.asarray(u, np.float64)), lmodel.exp_basis, lmodel.is_right, lmodel.is_left,
        lmodel.fixed_index.astype(np.int64), _landmark_weights(weights), np.ascontiguousarray(landmarks, np.float64),
        np.array(start.R, np.float64), np.array(start.t, np.float64), np.array(start.e, np.float64),
        np.asarray(b.lower, np.float64), np.asarray(b.upper, np.float64), float(f), np.asarray(c, np.float64),
        int(iterations), int(correspondence_every), np.asarray(JAW_RIGHT, np.int64), np.asarray(JAW_LEFT, np.int64),
        np.arange(len(lmodel.vertices)) if order is None else order, *_prior_args(weights, prev))
    return FrameState(R, t, e, idx, normal), float(cost)


@numba.njit(cache=True, nogil=True)
def _convex_hull(uv, order):
    """Indices (H,) of the convex hull of the points ``uv`` (C, 2), in order around it.

    Andrew's monotone chain on the coordinates rounded to float32, with the
    vertices that :func:`cv2.convexHull` finds on float32 points (points on a
    hull edge are left out, as OpenCV leaves them out); both fits' outline
    (:meth:`LandmarkModel.jaw_vertices` and the per-frame kernel) use it.
    ``order`` (C,) int is a permutation of the points, sorted here in place
    by (x, y) with an insertion sort: from the order of the fit's previous
    iteration, whose pose is nearly the same, that takes a few microseconds
    (a full sort of the 1259 candidates took most of the kernel's time).
    """
    n = uv.shape[0]
    x = uv[:, 0].astype(np.float32).astype(np.float64)
    y = uv[:, 1].astype(np.float32).astype(np.float64)
    for j in range(1, n):
        i = order[j]
        q = j - 1
        while q >= 0 and (x[order[q]] > x[i] or (x[order[q]] == x[i] and y[order[q]] > y[i])):
            order[q + 1] = order[q]
            q -= 1
        order[q + 1] = i
    hull = np.empty(2 * n + 1, np.int64)
    k, n_lower = 0, 0
    for j in range(2 * n - 1):  # the lower chain left to right, then the upper one back
        i = order[j] if j < n else order[2 * n - 2 - j]
        floor = 2 if j < n else n_lower + 1  # the upper chain may not pop the lower one's points
        while k >= floor and ((x[hull[k - 1]] - x[hull[k - 2]]) * (y[i] - y[hull[k - 2]])
                              - (y[hull[k - 1]] - y[hull[k - 2]]) * (x[i] - x[hull[k - 2]])) <= 0.0:
            k -= 1
        hull[k] = i
        k += 1
        if j == n - 1:
            n_lower = k
    return hull[:k - 1]


@numba.njit(cache=True, nogil=True)
def _solve_spd(A, g):
    """``A^-1 g`` for a symmetric positive definite ``A`` (n, n) (a frame's damped normal equations), by
    Cholesky. Written out because numba's ``np.linalg.solve`` alone took a quarter of the kernel's
    20 s first compile; at 24 unknowns the loops cost nothing."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    x = np.empty(n)
    for i in range(n):  # L y = g
        s = g[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@numba.njit(cache=True, nogil=True)
def _fit_frame(I, exp_basis, is_right, is_left, fixed_index, lm_w, landmarks, R, t, e, lo, hi, f, c,
               iterations, correspondence_every, jaw_right, jaw_left, order, has_prev, pe, pt, pR, w_e, w_te,
               w_tt, w_tr):  # pragma: no cover - compiled
    """:func:`fit_frame`'s loop: ``I`` (C, 3) the candidates' identity positions, ``exp_basis`` (E, C, 3),
    ``order`` (C,) the hull's sort order (:func:`_convex_hull`, updated in place)."""
    C, E = I.shape[0], exp_basis.shape[0]
    mu, cost = 1e-3, np.inf
    idx, normal = fixed_index.copy(), np.zeros((68, 2))
    m = 0
    I_s, exp_b, id_b = np.empty((0, 3)), np.empty((E, 0, 3)), np.empty((0, 0, 3))
    Pm, sqrt_w, l_s = np.empty((0, 2, 2)), np.empty(0), np.empty((0, 2))
    no_jacobian = np.empty((0, 0))
    for it in range(iterations):
        if it % correspondence_every == 0:
            # The jaw points' outline for the current pose (LandmarkModel.jaw_vertices).
            X = _camera_points(I, exp_basis, e, R, t)
            uv = np.empty((C, 2))
            for k in range(C):
                uv[k, 0], uv[k, 1] = f * X[k, 0] / X[k, 2] + c[0], f * X[k, 1] / X[k, 2] + c[1]
            idx, normal = fixed_index.copy(), np.zeros((68, 2))
            _match_outline(uv, _convex_hull(uv, order), is_right, is_left, landmarks, jaw_right, jaw_left, idx,
                           normal)
            # The correspondence: each landmark with a candidate, its weight, projector and basis rows.
            m = 0
            for k in range(68):
                if idx[k] >= 0:
                    m += 1
            # Element by element: array copies with shape checks took seconds of the first compile.
            sqrt_w, Pm, l_s = np.empty(m), np.zeros((m, 2, 2)), np.empty((m, 2))
            I_s, exp_b, id_b = np.empty((m, 3)), np.empty((E, m, 3)), np.empty((0, m, 3))
            j = 0
            for k in range(68):
                ck = idx[k]
                if ck < 0:
                    continue
                sqrt_w[j], l_s[j, 0], l_s[j, 1] = np.sqrt(lm_w[k]), landmarks[k, 0], landmarks[k, 1]
                n0, n1 = normal[k, 0], normal[k, 1]
                if n0 != 0.0 or n1 != 0.0:  # across the outline only
                    Pm[j, 0, 0], Pm[j, 0, 1], Pm[j, 1, 0], Pm[j, 1, 1] = n0 * n0, n0 * n1, n1 * n0, n1 * n1
                else:
                    Pm[j, 0, 0], Pm[j, 1, 1] = 1.0, 1.0
                for a in range(3):
                    I_s[j, a] = I[ck, a]
                    for q in range(E):
                        exp_b[q, j, a] = exp_basis[q, ck, a]
                j += 1
        r, J = np.empty(2 * m), np.empty((2 * m, 6 + E))
        _frame_block(I_s, exp_b, id_b, e, R, t, f, c, Pm, sqrt_w, l_s, False, True, r, J)
        cost = r @ r + _frame_priors(e, t, R, has_prev, pe, pt, pR, w_e, w_te, w_tt, w_tr)
        A, g, _ = _frame_system(J, r, e, t, R, lo, hi, mu, has_prev, pe, pt, pR, w_e, w_te, w_tt, w_tr)
        d = _solve_spd(A, g)
        step_max = 0.0
        t_new, e_new = np.empty(3), np.empty(E)
        for i in range(6 + E):
            d[i] = -d[i]
            step_max = max(step_max, abs(d[i]))
            if 3 <= i < 6:
                t_new[i - 3] = t[i - 3] + d[i]
            elif i >= 6:
                e_new[i - 6] = min(max(e[i - 6] + d[i], lo[i - 6]), hi[i - 6])
        R_new = rodrigues(d[:3]) @ R
        r_new = np.empty(2 * m)
        _frame_block(I_s, exp_b, id_b, e_new, R_new, t_new, f, c, Pm, sqrt_w, l_s, False, False, r_new,
                     no_jacobian)
        new_cost = r_new @ r_new + _frame_priors(e_new, t_new, R_new, has_prev, pe, pt, pR, w_e, w_te, w_tt, w_tr)
        accepted = new_cost <= cost
        if accepted:
            R, t, e, cost = R_new, t_new, e_new, new_cost
        mu = _damping(accepted, mu)
        if step_max < 1e-5:
            break
    return R, t, e, idx, normal, cost


@numba.njit(cache=True, nogil=True)
def _match_outline(uv, hull, is_right, is_left, landmarks, jaw_right, jaw_left, idx, normal):
    """Each sliding jaw landmark's nearest outline vertex of its side, and the outline's normal there, in place.

    ``uv`` (C, 2) projected candidates; ``hull`` (H,) their convex hull, counter-clockwise; ``is_right`` /
    ``is_left`` (C,) the jaw candidates of each side; ``landmarks`` (68, 2); ``jaw_right`` / ``jaw_left``
    the landmark numbers of each side. Writes ``idx[k]`` (the candidate) and ``normal[k]`` (the unit
    normal of the hull at it, from its two neighbours, pointing away from the hull's centroid) for
    the jaw landmarks of a side that has hull vertices; the others keep their values.
    """
    H = hull.shape[0]
    cx, cy = 0.0, 0.0
    for i in range(H):
        cx += uv[hull[i], 0]
        cy += uv[hull[i], 1]
    cx, cy = cx / H, cy / H
    nrm = np.empty((H, 2))
    for i in range(H):
        a, b = hull[(i + 1) % H], hull[(i - 1) % H]
        nx, ny = uv[a, 1] - uv[b, 1], -(uv[a, 0] - uv[b, 0])
        n = max(np.sqrt(nx * nx + ny * ny), 1e-12)
        nx, ny = nx / n, ny / n
        d = nx * (uv[hull[i], 0] - cx) + ny * (uv[hull[i], 1] - cy)
        sign = 1.0 if d > 0 else (-1.0 if d < 0 else 0.0)  # outwards
        nrm[i, 0], nrm[i, 1] = nx * sign, ny * sign
    for side in range(2):
        mask = is_right if side == 0 else is_left
        lms = jaw_right if side == 0 else jaw_left
        for k in lms:
            best, best_d = -1, np.inf
            for i in range(H):
                if not mask[hull[i]]:
                    continue
                dx, dy = uv[hull[i], 0] - landmarks[k, 0], uv[hull[i], 1] - landmarks[k, 1]
                dist = np.sqrt(dx * dx + dy * dy)
                if dist < best_d:
                    best, best_d = i, dist
            if best >= 0:
                idx[k] = hull[best]
                normal[k, 0], normal[k, 1] = nrm[best, 0], nrm[best, 1]


@numba.njit(cache=True, nogil=True)
def _camera_points(I, exp_b, e, R, t):
    """Camera-space positions (m, 3) mm of candidate rows: ``R (I_k + sum_q e_q exp_b[q, k]) + t``."""
    m, E = I.shape[0], exp_b.shape[0]
    X = np.empty((m, 3))
    for k in range(m):
        P0, P1, P2 = I[k, 0], I[k, 1], I[k, 2]
        for q in range(E):
            P0 += e[q] * exp_b[q, k, 0]
            P1 += e[q] * exp_b[q, k, 1]
            P2 += e[q] * exp_b[q, k, 2]
        for a in range(3):
            X[k, a] = R[a, 0] * P0 + R[a, 1] * P1 + R[a, 2] * P2 + t[a]
    return X


@numba.njit(cache=True, nogil=True)
def _frame_block(I, exp_b, id_b, e, R, t, f, c, Pm, sqrt_w, l, fit_focal, linearise, r, J):
    """One frame's residuals and (``linearise``) Jacobian rows, in place (the hot block of the solver).

    Parameters
    ----------
    I : (m, 3) float
        Neutral identity positions of the frame's m corresponding candidates (mm, model frame).
    exp_b : (E, m, 3) float
        Their expression basis rows. ``id_b`` (K, m, 3): identity basis rows (K = 0: no identity).
    e, R, t : (E,), (3, 3), (3,) float
        The frame's expression, rotation and translation (mm).
    f : float
        Focal length (px). ``c`` (2,) principal point (px).
    Pm : (m, 2, 2) float
        Residual projector of each landmark: ``n n^T`` across the outline for the sliding jaw points,
        the identity for the others.
    sqrt_w : (m,) float
        Square roots of the landmark weights. ``l`` (m, 2): the detected landmarks (px).
    fit_focal, linearise : bool
        Add the log-focal column; fill ``J``.
    r : (2 m,) float
        Out: the residuals in mm at the face (px divided by ``f / median Z``), x then y per landmark.
    J : (2 m, 6 + E + K + fit_focal) float
        Out: d r / d (rotation increment, translation, e, u, log f); the scale ``f / median Z`` is
        held constant.
    """
    m, E, K = I.shape[0], exp_b.shape[0], id_b.shape[0]
    X = _camera_points(I, exp_b, e, R, t)
    z = np.sort(X[:, 2])
    scale = f / (0.5 * (z[(m - 1) // 2] + z[m // 2]))  # px per mm at the face
    npf = 6 + E
    Jp = np.empty((2, 3))
    JR = np.empty((2, 3))
    for k in range(m):
        iz = 1.0 / X[k, 2]
        u0, u1 = f * X[k, 0] * iz + c[0], f * X[k, 1] * iz + c[1]
        w = sqrt_w[k] / scale
        d0, d1 = (u0 - l[k, 0]) * w, (u1 - l[k, 1]) * w
        for a in range(2):
            r[2 * k + a] = Pm[k, a, 0] * d0 + Pm[k, a, 1] * d1
        if not linearise:
            continue
        # d pi / dX (2, 3), weighted and projected
        g = f * iz * w
        for a in range(2):
            Jp[a, 0] = Pm[k, a, 0] * g
            Jp[a, 1] = Pm[k, a, 1] * g
            Jp[a, 2] = -(Pm[k, a, 0] * X[k, 0] + Pm[k, a, 1] * X[k, 1]) * iz * g
        v0, v1, v2 = X[k, 0] - t[0], X[k, 1] - t[1], X[k, 2] - t[2]
        for a in range(2):
            row = 2 * k + a
            j0, j1, j2 = Jp[a, 0], Jp[a, 1], Jp[a, 2]
            # rotation increment: -Jp [X - t]_x
            J[row, 0] = -(j1 * v2 - j2 * v1)
            J[row, 1] = -(-j0 * v2 + j2 * v0)
            J[row, 2] = -(j0 * v1 - j1 * v0)
            J[row, 3], J[row, 4], J[row, 5] = j0, j1, j2
            for q in range(3):
                JR[a, q] = j0 * R[0, q] + j1 * R[1, q] + j2 * R[2, q]
            for q in range(E):
                J[row, 6 + q] = JR[a, 0] * exp_b[q, k, 0] + JR[a, 1] * exp_b[q, k, 1] + JR[a, 2] * exp_b[q, k, 2]
            for q in range(K):
                J[row, npf + q] = JR[a, 0] * id_b[q, k, 0] + JR[a, 1] * id_b[q, k, 1] + JR[a, 2] * id_b[q, k, 2]
            if fit_focal:  # d pi / d log f = pi - c
                J[row, npf + K] = Pm[k, a, 0] * (u0 - c[0]) * w + Pm[k, a, 1] * (u1 - c[1]) * w
