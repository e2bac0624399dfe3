"""How much a frame's landmarks can be trusted: the confidence of docs/fitting.md, "Confidence".

Three terms, each in inner-NME units (outer-eye-corner distances) over its own scale
(:data:`CONFIDENCE_SCALES`): non-rigid motion against the neighbouring frames
(:func:`nonrigid_motion`), the shape's distance from a face (:func:`shape_residual`) and how much of the
face the image supports (cover). ``c_t = exp(-(m^2 + s^2 + v^2) / 2)``.
"""

from __future__ import annotations

import numpy as np

from workbench.model.landmarks import interocular

#: The inner points (brows, eyes, nose, mouth): everything but the jaw.
INNER = np.arange(17, 68)


def shape_residual(points: np.ndarray, reference: np.ndarray) -> float:
    """Similarity-Procrustes residual of ``points`` to ``reference`` over the inner 51 points.

    Parameters
    ----------
    points, reference : (68, 2) float

    Returns
    -------
    float
        RMS distance after the best similarity alignment, divided by the
        reference's outer-eye-corner distance.
    """
    a = points[17:] - points[17:].mean(0)
    b = reference[17:] - reference[17:].mean(0)
    # Complex-number least squares: b ~ s * a (rotation + scale).
    za, zb = a[:, 0] + 1j * a[:, 1], b[:, 0] + 1j * b[:, 1]
    s = np.vdot(za, zb) / max(np.vdot(za, za).real, 1e-12)
    res = np.abs(s * za - zb)
    return float(np.sqrt(np.mean(res**2)) / interocular(reference))


#: Scales of the three confidence terms (inner NME units; see docs/fitting.md, "Confidence").
CONFIDENCE_SCALES = {"motion": 0.015, "shape": 0.15, "cover": 0.4}
#: Image support (smallest part-contrast ratio) from which a part counts as covered, fully at 0.
SUPPORT_FLOOR = 0.5
#: The motion scale for :func:`nonrigid_motion` with ``causal=True`` (streams).
CAUSAL_MOTION_SCALE = 0.02


def nonrigid_motion(landmarks: np.ndarray, *, causal: bool = False) -> np.ndarray:
    """Non-rigid jitter of each frame's inner points against its neighbours in time, (T,) eye distances.

    The neighbours ``t - 1`` and ``t + 1`` are each aligned onto frame ``t``
    by the best similarity (head motion, however fast, is removed) and
    averaged; the result is the inner points' mean distance from that
    average over the outer-eye-corner distance. A landmark that jumps off
    the face and back, or a shape that slides, shows here; a head that
    turns or moves does not. 0 at the ends and beside an invalid frame (no
    evidence either way).

    Parameters
    ----------
    landmarks : (T, 68, 2) float
        NaN where invalid.
    causal : bool
        Compare with frame ``t - 1`` only (a stream has no next frame yet);
        about 1.3x larger on the same track (:data:`CAUSAL_MOTION_SCALE`).
    """
    z = landmarks[:, INNER, 0] + 1j * landmarks[:, INNER, 1]
    T = len(z)
    out = np.zeros(T)
    if T < 2 or (T < 3 and not causal):
        return out
    c = z - z.mean(1, keepdims=True)

    def onto(nb, cur):  # similarity-align each neighbour onto the current frame (complex least squares)
        with np.errstate(invalid="ignore"):  # NaN frames (invalid) stay NaN and end as 0 below
            s = np.sum(np.conj(nb) * cur, 1) / np.maximum(np.sum(np.abs(nb) ** 2, 1), 1e-12)
        return s[:, None] * nb

    if causal:
        cur = c[1:]
        r = np.abs(onto(c[:-1], cur) - cur).mean(1) / interocular(landmarks[1:])
        out[1:] = np.where(np.isfinite(r), r, 0.0)
    else:
        cur = c[1:-1]
        r = np.abs((onto(c[:-2], cur) + onto(c[2:], cur)) / 2 - cur).mean(1) / interocular(landmarks[1:-1])
        out[1:-1] = np.where(np.isfinite(r), r, 0.0)
    return out


def cover_term(support):
    """How covered the worst part looks: 0 for image support >= :data:`SUPPORT_FLOOR`, 1 at 0 (NaN: 0)."""
    return np.clip(1.0 - np.nan_to_num(support, nan=1.0) / SUPPORT_FLOOR, 0.0, 1.0)


def confidence_from(motion, shape, support=None, *, causal: bool = False):
    """``exp(-((motion / m0)^2 + (shape / s0)^2 + (cover / c0)^2) / 2)`` (scales :data:`CONFIDENCE_SCALES`).

    ``cover`` is :func:`cover_term` of ``support`` (none: 0). ``causal`` takes the motion scale of
    :func:`nonrigid_motion` with ``causal=True``. NaN terms count as 0.
    """
    m0 = CAUSAL_MOTION_SCALE if causal else CONFIDENCE_SCALES["motion"]
    z = (np.nan_to_num(motion, nan=0.0) / m0) ** 2 + (np.nan_to_num(shape, nan=0.0) / CONFIDENCE_SCALES["shape"]) ** 2
    if support is not None:
        z = z + (cover_term(support) / CONFIDENCE_SCALES["cover"]) ** 2
    return np.exp(-0.5 * z)


def confidence_terms(landmarks: np.ndarray, valid: np.ndarray, checked: np.ndarray, agreement: np.ndarray,
                     reanchored: np.ndarray, reference: np.ndarray, support: np.ndarray | None = None) -> dict:
    """The per-frame signals behind :func:`landmark_confidence`.

    Parameters
    ----------
    landmarks : (T, 68, 2) float
    valid : (T,) bool
    checked : (T,) bool
        Frames a fresh detection checked.
    agreement : (T,) float
        What the checks measured (NaN where none ran, or where the boxes
        matched: that counts as agreement 0).
    reanchored : (T,) bool
        Checks that replaced the tracked shape by the fresh one.
    reference : (68, 2) float
        The face-likeness reference (:func:`reference_shape`).
    support : (T,) float, optional
        The tracker's image support (:class:`TrackResult`).

    Returns
    -------
    dict of (T,) float
        ``agreement``: what the next check found, scaled by how far the
        frame is from the check before (a drift is caught at the next
        check and grew since the last one). ``motion``:
        :func:`nonrigid_motion`. ``shape``: :func:`shape_residual`.
        ``cover``: :func:`cover_term` of ``support`` (0 without it).
        NaN where invalid.
    """
    T = len(valid)
    ag = np.nan_to_num(agreement, nan=0.0)
    checks = np.flatnonzero(checked & valid)
    spread = np.zeros(T)
    if checks.size:
        # A check measures how far the track had drifted since the check before it; the frames between
        # share that doubt, growing linearly (drift accumulates). A check that re-anchored outputs the
        # fresh shape itself, so it (and any frame before the first check) carries none.
        t = np.arange(T)
        nxt = np.searchsorted(checks, t, side="left")
        inside = (nxt < checks.size) & (nxt > 0)
        nxt_c, prv_c = checks[np.minimum(nxt, checks.size - 1)], checks[np.maximum(nxt - 1, 0)]
        ramp = np.where(nxt_c > prv_c, (t - prv_c) / np.maximum(nxt_c - prv_c, 1), 0.0)
        spread = np.where(inside & (t != nxt_c), ag[nxt_c] * ramp, 0.0)
        spread[checks] = np.where(reanchored[checks], 0.0, ag[checks])
    motion = nonrigid_motion(landmarks)
    shape = _shape_residuals(landmarks, valid, reference)
    nan = ~valid
    cover = cover_term(support) if support is not None else np.zeros(T)
    spread[nan], motion[nan], cover[nan] = np.nan, np.nan, np.nan
    return {"agreement": spread, "motion": motion, "shape": shape, "cover": cover}


def _shape_residuals(landmarks: np.ndarray, valid: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(T,) :func:`shape_residual` of each valid frame, NaN elsewhere."""
    return np.array([shape_residual(p, reference) if v else np.nan for p, v in zip(landmarks, valid)])


def landmark_confidence(landmarks: np.ndarray, valid: np.ndarray, reference: np.ndarray,
                        support: np.ndarray | None = None) -> np.ndarray:
    """How much each frame's landmarks can be trusted, (T,) in [0, 1]; 0 where invalid.

    :func:`confidence_from` of the motion, shape and cover terms of
    :func:`confidence_terms`. The motion and shape terms predict the error
    against a fresh per-frame detection on the shared clips (on d12: ROC AUC
    0.80 and 0.60 for frames off by more than 0.05); the checks' agreement
    does not (0.29: a check that disagrees has already replaced the drifted
    shape), so it is left out. The cover term catches what neither sees: a
    part hidden behind a hand, where the predictor still draws a plausible
    shape. ``workbench bench track`` measures each term.
    """
    motion = nonrigid_motion(landmarks)
    return np.where(valid, confidence_from(motion, _shape_residuals(landmarks, valid, reference), support), 0.0)
