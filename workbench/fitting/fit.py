"""Fit one identity, one camera and per-frame expression and pose to a landmark track.

Steps (docs/fitting.md):

1. initial pose of every valid frame by PnP on the mean face's fixed landmarks;
2. keyframes that cover the poses seen (farthest-point sampling of yaw,
   pitch and roll, then time);
3. focal length and identity from a joint fit of the keyframes (a focal
   length is tried on a log grid and the lowest-energy one refined);
4. every frame in order with the identity fixed and a temporal prior towards
   the previous pose moved on by a share of its last motion
   (``FitWeights.temporal_velocity``; causal, so it also works on a stream).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from workbench.core.camera import R_FRONTAL, head_angles, project, rodrigues, rotation_vector
from workbench.fitting.correspondences import DEFAULT_DETECTOR, FROM_DETECTOR, resolve_offsets
from workbench.fitting.performance import LOW_CONFIDENCE, Performance
from workbench.fitting.solver import FitWeights, FrameState, LandmarkModel, fit_frame, levenberg_marquardt
from workbench.fitting.tracking import Companion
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
        Levenberg-Marquardt iterations per frame.
    identity_iterations : int
        Levenberg-Marquardt iterations of the identity fit.
    landmark_offsets : (68, 3) float, "detector" or None
        Where the detector's landmarks sit relative to their SFM vertices (mm,
        model frame; :class:`workbench.fitting.solver.LandmarkModel`).
        "detector" (default): the offsets shipped with the detector that made
        the landmarks (:mod:`workbench.fitting.correspondences`). None: on the
        vertices (docs/fitting.md, "The fit in 3D", measures both).
    identity_companion : str or None
        A second landmark detector (a plugin name), independent of the first: steps 1-3 (the identity
        and focal length) fit the mean of the two detectors' points on each keyframe, with the mean of
        their offsets; step 4 fits the first detector's alone. Each detector's errors on a face are its
        own, and dlib's favour a long focal length where MediaPipe's favour a short one
        (docs/fitting.md, "Two detectors for the identity"). Where it names the first detector itself,
        the other of the pair (dlib) is the companion (:func:`~workbench.fitting.fit_video.companion_detector`).
        None: the first detector alone.
    pull_back : bool
        Fit the identity again with a stronger prior where it lies outside the model
        (:func:`fit_keyframes`, docs/fitting.md, "Plausible on any clip").
    two_sided : bool
        Step 4 runs over the track forwards and then backwards, and each frame's pose and
        expression are the mean of the two passes' (:func:`fit_frames`): a causal pass lags a
        moving head by its temporal prior, and the two lags are opposite. The head's rotation is
        closer to the truth and smoother (docs/fitting.md, "Two passes"). A finished video is fitted
        so by default; False fits forwards only, as a stream must. The renderer smooths a one-sided
        fit's poses itself (:meth:`workbench.render.compose.RenderSettings.sigma_for`).
    """

    weights: FitWeights = field(default_factory=FitWeights)
    n_keyframes: int = 120
    focal: float | None = None
    frame_iterations: int = 6
    identity_iterations: int = 12
    landmark_offsets: np.ndarray | str | None = FROM_DETECTOR
    identity_companion: str | None = "mediapipe"
    pull_back: bool = True
    two_sided: bool = True


#: Options for landmarks that are exact projections of the SFM landmark vertices plus independent noise
#: (synthetic ground truth, or a detector calibrated onto the vertices): no offsets, and the priors count
#: once, since independent errors do average out over the keyframes. The defaults instead assume a real
#: detector, whose bias is shared by every frame (docs/fitting.md, "The fit in 3D"). Everything else is
#: as before issue 15 too (one detector, no pull-back, step 4 forwards only), so that the renders'
#: textures, fitted with these, stay as they were.
EXACT_LANDMARKS = FitOptions(weights=FitWeights(identity=1.0, focal=20.0, per_frame_priors=False),
                             landmark_offsets=None, identity_companion=None, pull_back=False, two_sided=False)


def identity_points(key_landmarks: np.ndarray, offsets: np.ndarray | None, companion_landmarks: np.ndarray,
                    companion_offsets: np.ndarray | None) -> tuple:
    """``(landmarks, offsets)`` that steps 1-3 fit with a companion detector: the mean of the two
    detectors' points on each keyframe, and the mean of their offsets (mm, model frame).

    A point of a detector is its vertex plus the detector's offset plus an error. The mean of the two
    detectors' points is then the vertex plus the mean offset plus the mean of the two errors (to first
    order in the offsets, which are a few millimetres).

    Parameters
    ----------
    key_landmarks, companion_landmarks : (n, 68, 2) float
        The keyframes' points of each detector (both found the face on every keyframe).
    offsets, companion_offsets : (68, 3) float or None (on the vertices)
    """
    zero = np.zeros((68, 3))
    a = zero if offsets is None else np.asarray(offsets, np.float64)
    b = zero if companion_offsets is None else np.asarray(companion_offsets, np.float64)
    return 0.5 * (np.asarray(key_landmarks) + np.asarray(companion_landmarks)), 0.5 * (a + b)


def identity_plausibility(model: FaceModel, u: np.ndarray) -> dict:
    """How far an identity lies from the model's prior.

    Parameters
    ----------
    model : FaceModel
    u : (K,) float
        Identity coefficients, in standard deviations.

    Returns
    -------
    dict
        ``norm``: the length of u (sqrt(K) is typical); ``bound``: 1.5 sqrt(K);
        ``beyond_3sigma``: coefficients with ``abs(u_k) > 3``; ``max_vertex_sigma``:
        the largest deviation of a vertex from the mean face, in that
        vertex's own standard deviation along the deviation's direction (the
        model's 3-sigma envelope is 3).

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.fitting import identity_plausibility
    >>> from workbench.model import load_model
    >>> model = load_model()
    >>> identity_plausibility(model, np.zeros(63))["norm"]  # the mean face
    0.0
    >>> u = np.zeros(63)
    >>> u[0] = 2.0  # two standard deviations along the first component
    >>> p = identity_plausibility(model, u)
    >>> p["norm"], p["beyond_3sigma"], round(p["max_vertex_sigma"], 2)
    (2.0, 0, 1.97)
    """
    u = np.asarray(u, dtype=np.float64)
    K = len(u)
    B = model.identity_basis[:K]  # (K, N, 3): one standard deviation each
    dev = np.tensordot(u, B, axes=1)
    length = np.linalg.norm(dev, axis=1)
    n = dev / np.maximum(length, 1e-12)[:, None]
    sd = np.sqrt((np.einsum("knd,nd->kn", B, n) ** 2).sum(0))
    return {"norm": float(np.linalg.norm(u)), "bound": 1.5 * float(np.sqrt(K)),
            "beyond_3sigma": int(np.sum(np.abs(u) > 3)), "max_vertex_sigma": float((length / np.maximum(sd, 1e-9)).max())}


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
    # 5 degrees of yaw or pitch (10 of roll) weigh as much as a tenth of the video's duration.
    feat = np.column_stack([ang[:, 0] / 5, ang[:, 1] / 5, ang[:, 2] / 10, 10 * (frames - frames[0]) / span])
    first = int(np.argmin(np.abs(ang[:, 0]) + np.abs(ang[:, 1])))
    chosen = [first]
    d = np.linalg.norm(feat - feat[first], axis=1)
    while len(chosen) < n:
        k = int(np.argmax(d))
        chosen.append(k)
        d = np.minimum(d, np.linalg.norm(feat - feat[k], axis=1))
    return np.sort(frames[chosen])


@dataclass
class FrameFit:
    """The fit of one frame by :class:`FrameFitter`.

    Attributes
    ----------
    rotation : (3, 3) float
    translation : (3,) float
        mm, camera space.
    expression : (E,) float
    landmark_vertices : (68,) int
        Vertex of each landmark (-1 where none).
    fitted_landmarks : (68, 2) float
        Projection of those vertices (NaN where none).
    """

    rotation: np.ndarray
    translation: np.ndarray
    expression: np.ndarray
    landmark_vertices: np.ndarray
    fitted_landmarks: np.ndarray


class FrameFitter:
    """Step 4 of :func:`fit_landmarks` on its own: one frame at a time, identity and camera fixed.

    Each call to :meth:`fit` starts from, and centres the temporal prior
    on, the previous frame's solution moved on by ``temporal_velocity`` of
    its last motion (causal), as frames of a stream arrive; :meth:`reset` (a frame without a face) makes the next frame
    start from PnP with more iterations. ``workbench bench fit`` times
    exactly this path ("fit with the identity known"); :func:`fit_frames` with
    ``FitOptions.two_sided`` runs it over a track forwards and then backwards.

    Parameters
    ----------
    model : FaceModel
    basis : ExpressionBasis
        E expression shapes.
    focal : float
        Focal length (px).
    c : (2,) float
        Principal point (px).
    identity : (K,) float, optional
        Identity coefficients u.
    identity_vertices : (N, 3) float, optional
        The neutral identity mesh I instead of ``identity`` (e.g. an
        identity-edit file's ``identity_vertices``); it need not lie in the
        model's PCA span. Exactly one of the two is given.
    options : FitOptions
    landmark_model : LandmarkModel, optional
        Reuse one already built for ``model`` and ``basis``.
    detector : str, optional
        The detector that makes the landmarks, for ``options.landmark_offsets == "detector"``
        (default :data:`~workbench.fitting.correspondences.DEFAULT_DETECTOR`).
    """

    def __init__(self, model: FaceModel, basis: ExpressionBasis, focal: float, c: np.ndarray, *,
                 identity: np.ndarray | None = None, identity_vertices: np.ndarray | None = None,
                 options: FitOptions = FitOptions(), landmark_model: LandmarkModel | None = None,
                 detector: str | None = None):
        if (identity is None) == (identity_vertices is None):
            raise ValueError("give exactly one of identity (coefficients) or identity_vertices")
        self.model, self.basis = model, basis
        self.lmodel = landmark_model or LandmarkModel(model, basis, resolve_offsets(options.landmark_offsets, detector))
        self.focal = float(focal)
        self.c = np.asarray(c, dtype=np.float64)
        self.options = options
        if identity is not None:
            self.u = np.asarray(identity, dtype=np.float64)
            self.identity_vertices = model.identity_mesh(self.u)
        else:
            I = np.asarray(identity_vertices, dtype=np.float64)
            if I.shape != model.mean.shape:
                raise ValueError(f"identity_vertices {I.shape} do not match the model's {model.mean.shape}")
            self.identity_vertices = I
            # With the identity fixed the solver only reads the landmark candidates' positions.
            self.u = np.zeros(0)
            self.lmodel.pin_identity(self.u, I)
        self.previous: FrameState | None = None
        self._before: FrameState | None = None  # the frame before the previous one (its motion)
        # The outline hull's sort order of the candidates, kept from frame to frame (fit_frame sorts it).
        self._hull_order = np.arange(len(self.lmodel.vertices))

    def reset(self) -> None:
        """Forget the previous frames (the next one is a cold start)."""
        self.previous = self._before = None

    def _predicted(self) -> FrameState | None:
        """The previous frame's state moved on by ``temporal_velocity`` of its own motion (the temporal
        prior's centre and the start), or the previous state where there is no motion to go on."""
        prev, before = self.previous, self._before
        gamma = self.options.weights.temporal_velocity
        if prev is None or before is None or gamma == 0:
            return prev
        pred = prev.copy()
        pred.R = rodrigues(gamma * rotation_vector(prev.R @ before.R.T)) @ prev.R
        pred.t = prev.t + gamma * (prev.t - before.t)
        return pred

    def fit(self, landmarks: np.ndarray) -> FrameFit:
        """Fit pose and expression to one frame's ``(68, 2)`` landmarks (no NaN)."""
        E = self.basis.size
        prev = self._predicted()
        start = prev.copy() if prev is not None else _pnp_state(self.model, landmarks, self.focal, self.c, E)
        s, _ = fit_frame(self.lmodel, landmarks, start, self.u, self.focal, self.c, self.options.weights, prev=prev,
                         # a cold start (no previous frame) needs more iterations
                         iterations=self.options.frame_iterations * (1 if prev is not None else 4),
                         order=self._hull_order)
        self.previous, self._before = s, self.previous
        return self.frame_fit(s)

    def frame_fit(self, s: FrameState) -> FrameFit:
        """The :class:`FrameFit` of a solver state: its pose, expression and fitted landmarks (the
        landmarks' candidate rows as the state matched them)."""
        lm_vertices = np.full(68, -1, dtype=np.int64)
        fitted = np.full((68, 2), np.nan)
        has = s.lm_index >= 0
        lm_vertices[has] = self.lmodel.vertices[s.lm_index[has]]
        V = self.identity_vertices[lm_vertices[has]] + self.lmodel.row_offsets[s.lm_index[has]] + np.tensordot(
            s.e, self.basis.shapes[:, lm_vertices[has]], axes=1)
        fitted[has] = project(V @ s.R.T + s.t, self.focal, self.c)
        return FrameFit(s.R, s.t, s.e, lm_vertices, fitted)


@dataclass
class FitResult:
    """A Performance plus timings (s) of the stages."""

    performance: Performance
    timings: dict


@dataclass
class IdentityFit:
    """Steps 1-3 of the fit (paper sec. 4): the identity and camera, from keyframes of a whole video.

    Attributes
    ----------
    identity : (K,) float
        Identity coefficients u, standard deviations.
    focal : float
        Pixels.
    principal_point : (2,) float
    image_size : (2,) int
        (width, height).
    keyframes : (n,) int
        The frames the identity was fitted on.
    cost : float
        The identity fit's final energy.
    offsets : (68, 3) float or None
        The detector's landmark offsets (mm, model frame) the fit used.
    confidence : (T,) float
        Landmark confidence per frame (0 where invalid).
    timings : dict
        Seconds of the initial poses (``init``) and the identity fit (``identity``).
    prior_factor : float
        How many times the identity prior had to be raised for the face to lie within the model
        (:func:`fit_keyframes`); 1 where the shipped prior sufficed.
    companion : str or None
        The second detector whose points were averaged in (:attr:`FitOptions.identity_companion`).
    """

    identity: np.ndarray
    focal: float
    principal_point: np.ndarray
    image_size: np.ndarray
    keyframes: np.ndarray
    cost: float
    offsets: np.ndarray | None
    confidence: np.ndarray
    timings: dict = field(default_factory=dict)
    prior_factor: float = 1.0
    companion: str | None = None


#: The identity prior is raised by this factor at a time, at most :data:`MAX_PRIOR_STEPS` times, until the
#: fitted face lies within the model (:func:`is_plausible`).
PRIOR_STEP = 2.0
MAX_PRIOR_STEPS = 8


def is_plausible(model: FaceModel, u: np.ndarray) -> bool:
    """Whether an identity lies within the model: the length of u within 1.5 sqrt(K), and every vertex
    within the model's 3-sigma envelope (:func:`identity_plausibility`)."""
    p = identity_plausibility(model, u)
    return p["norm"] <= p["bound"] and p["max_vertex_sigma"] <= 3.0


def _camera_start(image_size: tuple, options: FitOptions) -> tuple:
    """The focal length the poses start from and the principal point (the image centre)."""
    w, h = int(image_size[0]), int(image_size[1])
    return options.focal or 1.2 * max(w, h), np.array([(w - 1) / 2.0, (h - 1) / 2.0])


def initial_rotations(model: FaceModel, landmarks: np.ndarray, valid: np.ndarray, image_size: tuple, *,
                      options: FitOptions = FitOptions()) -> np.ndarray:
    """Step 1: each valid frame's head rotation, the mean face's by PnP at the starting focal length.

    Frames are independent here, so a long video's chunks compute theirs apart (:mod:`workbench.batch`).

    Parameters
    ----------
    landmarks : (T, 68, 2) float
    valid : (T,) bool
    image_size : (2,) int

    Returns
    -------
    (T, 3, 3) float
        NaN where invalid.
    """
    f, c = _camera_start(image_size, options)
    R = np.full((len(valid), 3, 3), np.nan)
    for i in np.flatnonzero(valid):
        R[i] = _pnp_state(model, landmarks[i], f, c, 0).R
    return R


def select_keyframes(rotations: np.ndarray, valid: np.ndarray, confidence: np.ndarray | None = None, *,
                     options: FitOptions = FitOptions()) -> np.ndarray:
    """Step 2: the keyframes, covering the poses of the trusted frames (:func:`choose_keyframes`).

    Parameters
    ----------
    rotations : (T, 3, 3) float
        :func:`initial_rotations`.
    valid : (T,) bool
    confidence : (T,) float, optional

    Returns
    -------
    (n,) int
    """
    valid = np.asarray(valid, bool)
    vidx = np.flatnonzero(valid)
    if vidx.size == 0:
        raise ValueError("no valid frame to fit")
    conf = valid.astype(np.float64) if confidence is None else np.where(valid, confidence, 0.0)
    # The identity is learnt from trusted frames only: a drifted shape would teach it a wrong face.
    kidx = vidx[conf[vidx] >= LOW_CONFIDENCE]
    if kidx.size < min(options.n_keyframes, vidx.size):
        kidx = vidx
    return choose_keyframes(rotations[kidx], kidx, options.n_keyframes)


def fit_keyframes(model: FaceModel, basis: ExpressionBasis, key_landmarks: np.ndarray, keyframes: np.ndarray,
                  image_size: tuple, confidence: np.ndarray, *, options: FitOptions = FitOptions(),
                  detector: str | None = None, companion: tuple | None = None) -> IdentityFit:
    """Step 3: the identity and focal length from the keyframes' landmarks.

    Parameters
    ----------
    key_landmarks : (n, 68, 2) float
        The landmarks of ``keyframes``.
    keyframes : (n,) int
    image_size : (2,) int
    confidence : (T,) float
        Every frame's (0 where invalid): the IdentityFit keeps it.
    companion : (companion_key_landmarks (n, 68, 2), detector name), optional
        A second detector's points on the same keyframes: the fit takes the mean of the two
        (:func:`identity_points`). The IdentityFit's offsets stay the first detector's, for step 4.
    """
    W = options.weights
    f_init, c = _camera_start(image_size, options)
    offsets = resolve_offsets(options.landmark_offsets, detector)
    points, fit_offsets = np.asarray(key_landmarks), offsets
    if companion is not None:
        points, fit_offsets = identity_points(points, offsets, companion[0],
                                              resolve_offsets(FROM_DETECTOR, companion[1]))
    lmodel = LandmarkModel(model, basis, fit_offsets)
    t1 = time.perf_counter()
    key_lms = list(points)
    states = [_pnp_state(model, lm, f_init, c, basis.size) for lm in key_lms]

    # Without a known focal length, identity and log focal length jointly, with a weak prior towards a
    # typical field of view.
    focal_terms = {"fit_focal": True,
                   "focal_prior": W.focal_prior_factor * max(int(image_size[0]), int(image_size[1]))} \
        if options.focal is None else {}

    def solve(weights):
        return levenberg_marquardt(lmodel, key_lms, [s.copy() for s in states], np.zeros(W.n_identity),
                                   float(f_init), c, weights, fit_identity=True,
                                   iterations=options.identity_iterations, **focal_terms)[1:]

    u, cost, focal = solve(W)
    factor = 1.0
    # A face that the landmarks bend outside the model (a detector far off, a stretched video) is no face:
    # the prior is raised until the face is one again (docs/fitting.md, "Plausible on any clip").
    while options.pull_back and factor < PRIOR_STEP ** MAX_PRIOR_STEPS and not is_plausible(model, u):
        factor *= PRIOR_STEP
        u, cost, focal = solve(replace(W, identity=W.identity * factor))
    return IdentityFit(u, float(focal), c, np.array([int(image_size[0]), int(image_size[1])]),
                       np.asarray(keyframes), float(cost), offsets, np.asarray(confidence, np.float64),
                       {"identity": time.perf_counter() - t1}, prior_factor=factor,
                       companion=None if companion is None else companion[1])


def identity_frames(valid: np.ndarray, companion_valid: np.ndarray | None) -> tuple:
    """``(frames, with_companion)``: the frames (T,) bool the identity's keyframes are chosen among.

    Where both detectors found the face, when there is a companion (``companion_valid``, (T,) bool) and it
    found the face at least once; else every ``valid`` frame, and the first detector alone.
    """
    valid = np.asarray(valid, bool)
    if companion_valid is not None:
        both = valid & np.asarray(companion_valid, bool)
        if both.any():
            return both, True
    return valid, False


def fit_identity(model: FaceModel, basis: ExpressionBasis, landmarks: np.ndarray, valid: np.ndarray,
                 image_size: tuple, *, options: FitOptions = FitOptions(), confidence: np.ndarray | None = None,
                 detector: str | None = None, companion: Companion | None = None) -> IdentityFit:
    """The identity and focal length of a landmark track, from keyframes over all of it (steps 1-3:
    :func:`initial_rotations`, :func:`select_keyframes`, :func:`fit_keyframes`).

    Parameters as :func:`fit_landmarks`. With a ``companion``, the keyframes are chosen among the frames
    where both detectors found the face (all valid frames where the companion found none).
    """
    valid = np.asarray(valid, bool)
    t0 = time.perf_counter()
    R = initial_rotations(model, landmarks, valid, image_size, options=options)
    both, joined = identity_frames(valid, None if companion is None else companion.valid)
    companion = companion if joined else None
    keys = select_keyframes(R, both, confidence, options=options)
    init = time.perf_counter() - t0
    conf = valid.astype(np.float64) if confidence is None else np.where(valid, confidence, 0.0)
    ident = fit_keyframes(model, basis, landmarks[keys], keys, image_size, conf, options=options, detector=detector,
                          companion=None if companion is None else (companion.landmarks[keys], companion.detector))
    ident.timings = {"init": init, **ident.timings}
    return ident


def _midway(a: FrameState, b: FrameState) -> FrameState:
    """The mean of two states of one frame: the rotation halfway along the geodesic from ``a`` to ``b``,
    the mean translation and expression (within the bounds, which are a box), ``a``'s jaw matches."""
    s = a.copy()
    s.R = rodrigues(0.5 * rotation_vector(b.R @ a.R.T)) @ a.R
    s.t, s.e = 0.5 * (a.t + b.t), 0.5 * (a.e + b.e)
    return s


def fit_frames(model: FaceModel, basis: ExpressionBasis, ident: IdentityFit, landmarks: np.ndarray,
               valid: np.ndarray, *, options: FitOptions = FitOptions(), progress=None) -> dict:
    """Step 4: every frame of a track in order, identity and camera fixed, each from its predecessor.

    With ``options.two_sided`` the track is fitted a second time backwards, each frame from its
    successor, and each frame gets the mean of its two fits (:func:`_midway`): a causal pass lags a
    turning head by its temporal prior, and the backward pass lags the other way (docs/fitting.md,
    "Two passes").

    A chunk of a video can be fitted on its own (:mod:`workbench.batch`): started a few frames early
    and ended a few frames late, each pass's temporal prior has settled by the chunk's ends.

    Parameters
    ----------
    ident : IdentityFit
    landmarks : (T, 68, 2) float
    valid : (T,) bool

    Returns
    -------
    dict
        ``rotation`` (T, 3, 3), ``translation`` (T, 3) mm, ``expression`` (T, E), ``landmark_vertices``
        (T, 68) int, ``fitted_landmarks`` (T, 68, 2) pixels (NaN where invalid), ``identity_vertices``
        (N, 3) mm, ``seconds``.
    """
    T, E = landmarks.shape[0], basis.size
    t0 = time.perf_counter()
    out = {"rotation": np.tile(np.eye(3), (T, 1, 1)), "translation": np.zeros((T, 3)),
           "expression": np.zeros((T, E)), "landmark_vertices": np.full((T, 68), -1, dtype=np.int64),
           "fitted_landmarks": np.full((T, 68, 2), np.nan)}
    fitter = FrameFitter(model, basis, ident.focal, ident.principal_point, identity=ident.identity, options=options,
                         landmark_model=LandmarkModel(model, basis, ident.offsets))
    passes = (range(T), range(T - 1, -1, -1)) if options.two_sided else (range(T),)
    states, done = [], 0
    for order in passes:
        fitter.reset()
        states.append([None] * T)
        for i in order:
            if not valid[i]:
                fitter.reset()
            else:
                fitter.fit(landmarks[i])
                states[-1][i] = fitter.previous
            done += 1
            if progress is not None:  # frames of the track done, both passes together
                progress(done // len(passes))
    for i in np.flatnonzero(valid):
        fr = fitter.frame_fit(states[0][i] if len(states) == 1 else _midway(states[0][i], states[1][i]))
        out["rotation"][i], out["translation"][i], out["expression"][i] = fr.rotation, fr.translation, fr.expression
        out["landmark_vertices"][i], out["fitted_landmarks"][i] = fr.landmark_vertices, fr.fitted_landmarks
    out["identity_vertices"] = fitter.identity_vertices
    out["seconds"] = time.perf_counter() - t0
    return out


def assemble_performance(model: FaceModel, basis: ExpressionBasis, ident: IdentityFit, frames: dict,
                         landmarks: np.ndarray, valid: np.ndarray, *, options: FitOptions = FitOptions(),
                         meta: dict | None = None, detector: str | None = None) -> Performance:
    """The Performance of an identity fit and its frames' fits (of the whole track, in order)."""
    valid = np.asarray(valid, bool)
    lms = np.where(valid[:, None, None], landmarks, np.nan)
    info = dict(meta or {})
    info.update(
        model=model.name, model_checksum=model.checksum, expression_basis=basis.name,
        expression_names=list(basis.names), keyframes=[int(k) for k in ident.keyframes],
        weights=options.weights.__dict__, two_sided=bool(options.two_sided), identity_cost=ident.cost,
        identity_prior_factor=float(ident.prior_factor),
        identity_detectors=[detector or DEFAULT_DETECTOR] + ([ident.companion] if ident.companion else []),
        identity_max_sigma=identity_plausibility(model, ident.identity)["max_vertex_sigma"],
    )
    info["landmark_offsets_from"] = (f"detector {detector or DEFAULT_DETECTOR}"
                                     if isinstance(options.landmark_offsets, str)
                                     else "given" if ident.offsets is not None else "none")
    fitted = frames["fitted_landmarks"]
    return Performance(
        landmarks=lms, fitted_landmarks=fitted, valid=valid, identity=ident.identity, expression=frames["expression"],
        rotation=frames["rotation"], translation=frames["translation"], focal=ident.focal,
        principal_point=ident.principal_point, image_size=ident.image_size, residual=lms - fitted,
        identity_vertices=frames["identity_vertices"], expression_basis=np.asarray(basis.shapes),
        triangles=model.triangles, landmark_vertices=frames["landmark_vertices"], meta=info,
        confidence=ident.confidence,
        landmark_offsets=None if ident.offsets is None else np.asarray(ident.offsets, dtype=np.float64),
    )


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
    confidence: np.ndarray | None = None,
    detector: str | None = None,
    companion: Companion | None = None,
) -> FitResult:
    """Fit the model to a landmark track: :func:`fit_identity`, then :func:`fit_frames`.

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
    confidence : (T,) float, optional
        Landmark confidence per frame (:func:`workbench.fitting.confidence.landmark_confidence`).
        Keyframes for the identity are chosen among trusted frames only
        (confidence >= the Performance's threshold) when there are enough
        of them; it is stored in the Performance. Default: 1 on every valid frame.
    detector : str, optional
        The detector that made the landmarks: its shipped offsets are used when
        ``options.landmark_offsets`` is "detector" (default
        :data:`~workbench.fitting.correspondences.DEFAULT_DETECTOR`).
    companion : Companion, optional
        A second detector's track over the same frames, for steps 1-3
        (:attr:`FitOptions.identity_companion`).

    Returns
    -------
    FitResult
    """
    valid = np.asarray(valid, bool).copy()
    ident = fit_identity(model, basis, landmarks, valid, image_size, options=options, confidence=confidence,
                         detector=detector, companion=companion)
    frames = fit_frames(model, basis, ident, landmarks, valid, options=options, progress=progress)
    timings = dict(ident.timings, frames=frames["seconds"],
                   per_frame_ms=1000 * frames["seconds"] / max(int(valid.sum()), 1))
    perf = assemble_performance(model, basis, ident, frames, landmarks, valid, options=options, meta=meta,
                                detector=detector)
    return FitResult(perf, timings)
