"""Fit one identity, one camera and per-frame expression and pose to a landmark track.

Steps (docs/fitting.md):

1. initial pose of every valid frame by PnP on the mean face's fixed landmarks;
2. keyframes that cover the poses seen (farthest-point sampling of yaw,
   pitch and roll, then time);
3. focal length and identity from a joint fit of the keyframes (a focal
   length is tried on a log grid and the lowest-energy one refined);
4. every frame in order with the identity fixed and a temporal prior towards
   the previous frame (causal, so it also works on a stream).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from workbench.core.camera import R_FRONTAL, head_angles, project
from workbench.fitting.performance import Performance
from workbench.fitting.solver import FitWeights, FrameState, LandmarkModel, gauss_newton
from workbench.model.expressions import ExpressionBasis
from workbench.model.sfm import FaceModel


@dataclass(frozen=True)
class FitOptions:
    """Settings of :func:`fit_landmarks`.

    Attributes
    ----------
    weights : FitWeights
    n_keyframes : int
        Keyframes for the identity fit.
    focal : float or None
        Known focal length in pixels; None estimates it.
    frame_iterations : int
        Gauss-Newton iterations per frame.
    """

    weights: FitWeights = field(default_factory=FitWeights)
    n_keyframes: int = 120
    focal: float | None = None
    frame_iterations: int = 6
    identity_iterations: int = 12


def _pnp_state(model: FaceModel, lm: np.ndarray, f: float, c: np.ndarray, E: int) -> FrameState:
    """Pose of the mean face from the fixed inner landmarks (EPnP, then LM refinement)."""
    idx = model.inner_landmarks
    obj = model.mean[model.landmark_to_vertex[idx]]
    K = np.array([[f, 0, c[0]], [0, f, c[1]], [0, 0, 1.0]])
    ok, rvec, tvec = cv2.solvePnP(obj, lm[idx], K, None, flags=cv2.SOLVEPNP_EPNP)
    if ok:
        ok, rvec, tvec = cv2.solvePnP(obj, lm[idx], K, None, rvec, tvec, True, flags=cv2.SOLVEPNP_ITERATIVE)
    R = cv2.Rodrigues(rvec)[0] if ok else R_FRONTAL.copy()
    t = tvec.ravel() if ok else np.array([0.0, 0.0, f * 93.0 / max(np.ptp(lm[:, 0]), 1.0)])
    if t[2] <= 0:  # a mirrored solution: fall back to the frontal guess
        R, t = R_FRONTAL.copy(), np.array([0.0, 0.0, f * 93.0 / max(np.ptp(lm[:, 0]), 1.0)])
    return FrameState(R, t, np.zeros(E))


def choose_keyframes(R: np.ndarray, frames: np.ndarray, n: int) -> np.ndarray:
    """Keyframes that cover the poses seen.

    Parameters
    ----------
    R : (M, 3, 3) float
        Initial rotations of the M valid frames.
    frames : (M,) int
        Their frame indices.
    n : int

    Returns
    -------
    (min(n, M),) int
        Selected frame indices, sorted.
    """
    if len(frames) <= n:
        return np.asarray(frames)
    ang = head_angles(R)
    span = max(frames[-1] - frames[0], 1)
    # 5 degrees of pose weigh as much as a tenth of the video's duration.
    feat = np.column_stack([ang[:, 0] / 5, ang[:, 1] / 5, ang[:, 2] / 10, 10 * (frames - frames[0]) / span / 10])
    first = int(np.argmin(np.abs(ang[:, 0]) + np.abs(ang[:, 1])))
    chosen = [first]
    d = np.linalg.norm(feat - feat[first], axis=1)
    while len(chosen) < n:
        k = int(np.argmax(d))
        chosen.append(k)
        d = np.minimum(d, np.linalg.norm(feat - feat[k], axis=1))
    return np.sort(frames[chosen])


@dataclass
class FitResult:
    """A Performance plus timings (s) of the stages."""

    performance: Performance
    timings: dict


def fit_landmarks(
    model: FaceModel,
    basis: ExpressionBasis,
    landmarks: np.ndarray,
    valid: np.ndarray,
    image_size: tuple,
    *,
    options: FitOptions = FitOptions(),
    meta: dict | None = None,
    progress=None,
) -> FitResult:
    """Fit the model to a landmark track.

    Parameters
    ----------
    model : FaceModel
    basis : ExpressionBasis
    landmarks : (T, 68, 2) float
        NaN where invalid.
    valid : (T,) bool
    image_size : (2,) int
        (width, height).
    options : FitOptions
    meta : dict, optional
        Extra entries for the Performance's meta.
    progress : callable, optional
        Called with the number of frames done in step 4.

    Returns
    -------
    FitResult
    """
    T = landmarks.shape[0]
    valid = np.asarray(valid, bool).copy()
    w, h = int(image_size[0]), int(image_size[1])
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    E = basis.size
    W = options.weights
    lmodel = LandmarkModel(model, basis)
    vidx = np.flatnonzero(valid)
    timings = {}
    t0 = time.perf_counter()
    if vidx.size == 0:
        raise ValueError("no valid frame to fit")

    # 1-2. initial poses and keyframes
    f_init = options.focal or 1.2 * max(w, h)
    init = {int(i): _pnp_state(model, landmarks[i], f_init, c, E) for i in vidx}
    keys = choose_keyframes(np.array([init[int(i)].R for i in vidx]), vidx, options.n_keyframes)
    timings["init"] = time.perf_counter() - t0

    # 3. focal and identity from the keyframes
    t1 = time.perf_counter()
    K = W.n_identity
    key_lms = [landmarks[i] for i in keys]

    states = [_pnp_state(model, landmarks[i], f_init, c, E) for i in keys]
    if options.focal is None:
        # Identity and log focal length jointly, with a weak prior towards a typical field of view.
        f0 = W.focal_prior_factor * max(w, h)
        key_states, u, key_cost, focal = gauss_newton(
            lmodel, key_lms, states, np.zeros(K), f_init, c, W, fit_identity=True, fit_focal=True,
            focal_prior=f0, iterations=options.identity_iterations)
    else:
        key_states, u, key_cost, focal = gauss_newton(
            lmodel, key_lms, states, np.zeros(K), float(options.focal), c, W, fit_identity=True,
            iterations=options.identity_iterations)
    focal = float(focal)
    timings["identity"] = time.perf_counter() - t1

    # 4. every frame, identity fixed, temporal prior towards the previous frame
    t2 = time.perf_counter()
    R = np.tile(np.eye(3), (T, 1, 1))
    tr = np.zeros((T, 3))
    ex = np.zeros((T, E))
    lm_vertices = np.full((T, 68), -1, dtype=np.int64)
    fitted = np.full((T, 68, 2), np.nan)
    I = model.identity_mesh(u)
    prev = None
    for n_done, i in enumerate(range(T)):
        if not valid[i]:
            prev = None
        else:
            start = prev.copy() if prev is not None else _pnp_state(model, landmarks[i], focal, c, E)
            (s,), _, _, _ = gauss_newton(lmodel, [landmarks[i]], [start], u, focal, c, W, fit_identity=False,
                                      prev=prev,
                                      # a cold start (no previous frame) needs more iterations
                                      iterations=options.frame_iterations * (1 if prev is not None else 4))
            R[i], tr[i], ex[i] = s.R, s.t, s.e
            has = s.lm_index >= 0
            lm_vertices[i, has] = lmodel.vertices[s.lm_index[has]]
            V = I[lm_vertices[i, has]] + np.tensordot(s.e, basis.shapes[:, lm_vertices[i, has]], axes=1)
            fitted[i, has] = project(V @ s.R.T + s.t, focal, c)
            prev = s
        if progress is not None:
            progress(n_done + 1)
    timings["frames"] = time.perf_counter() - t2
    timings["per_frame_ms"] = 1000 * timings["frames"] / max(vidx.size, 1)

    lms = np.where(valid[:, None, None], landmarks, np.nan)
    info = dict(meta or {})
    info.update(
        model=model.name, model_checksum=model.checksum, expression_basis=basis.name,
        expression_names=list(basis.names), keyframes=[int(k) for k in keys],
        weights=W.__dict__, identity_cost=float(key_cost),
    )
    perf = Performance(
        landmarks=lms, fitted_landmarks=fitted, valid=valid, identity=u, expression=ex, rotation=R,
        translation=tr, focal=focal, principal_point=c, image_size=np.array([w, h]),
        residual=lms - fitted, identity_vertices=I, expression_basis=np.asarray(basis.shapes),
        triangles=model.triangles, landmark_vertices=lm_vertices, meta=info,
    )
    return FitResult(perf, timings)
