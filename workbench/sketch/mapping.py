"""Strokes to landmark groups: the paper's HMM with Viterbi decoding (sec. 5.1, eqs. 4-6).

Hidden states are the landmark groups, observations the strokes in drawing
order. Initial probabilities are uniform (1 / N_G). The emission is

    P(S | G) = exp(-d(S, G)^2 / (2 sigma^2))  if d(S, G) <= 3 sigma, else 0,

with d the mean key-point distance in face units (:mod:`keypoints`), divided
by the square root of the group's length where it exceeds one unit
(:func:`group_scale`). The
transition matrix has 1 everywhere and ``related_factor`` (2) for related
pairs, rows normalised. The most probable state sequence is found by Viterbi
in log space. A stroke whose emission is zero for every group is rejected
and skipped: the chain goes from the stroke before it to the one after.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.model.landmarks import LandmarkGroups
from workbench.protocols import StrokeMatcher  # noqa: F401  (its home before workbench.protocols)
from workbench.sketch.keypoints import resample_sizes

#: Default emission width in face units (outer-eye-corner distance). See docs/sketch.md.
SIGMA = 0.1


@dataclass
class StrokeMatch:
    """Where one stroke went.

    Attributes
    ----------
    group : int or None
        Group index, None if rejected.
    reason : str
        Why rejected ("" if matched).
    distance : float
        d(S, G) of the chosen group (face units); of the nearest group if rejected.
    probability : float
        Emission probability P(S | G) of the chosen group (0 if rejected).
    runner_up : int or None
        The next most likely group by emission.
    keypoints : (n_G, 2) float or None
        The stroke's key points in the chosen group's order (face units).
    """

    group: int | None
    reason: str
    distance: float
    probability: float
    runner_up: int | None
    keypoints: np.ndarray | None = None


def group_scale(groups: list) -> np.ndarray:
    """(G,) divisor of each group's key-point distance: sqrt(max(1, polyline length)) in face units.

    A long group (the jaw is about 3 eye-corner distances long) is edited by
    larger absolute amounts and drawn more partially than a short one; without
    this, half of the noisy jaw strokes fell beyond 3 sigma (docs/sketch.md).
    """
    length = np.array([np.sqrt(np.sum(np.diff(g, axis=0) ** 2, axis=1)).sum() for g in groups])
    return np.sqrt(np.maximum(length, 1.0))


def distance_matrix(strokes: list, groups: list, usable: np.ndarray) -> tuple[np.ndarray, list]:
    """d(S_k, G_j) for every usable stroke and group.

    d is the mean distance of corresponding key points (the better stroke
    direction), divided by :func:`group_scale`. Each stroke is resampled once
    to every distinct group size and compared with all groups at once.

    Returns
    -------
    D : (K, G) float
        inf where the stroke is unusable.
    keys : list of list of (n_j, 2) float or None
        ``keys[k][j]``: stroke k's key points in group j's order.
    """
    D = np.full((len(strokes), len(groups)), np.inf)
    keys = [[None] * len(groups) for _ in strokes]
    sizes = sorted({len(g) for g in groups})
    offset = dict(zip(sizes, np.concatenate(([0], np.cumsum(sizes)[:-1]))))
    # Gather indices into the concatenated resampled stroke, forwards and reversed, group by group.
    fwd = np.concatenate([offset[len(g)] + np.arange(len(g)) for g in groups])
    rev = np.concatenate([offset[len(g)] + np.arange(len(g))[::-1] for g in groups])
    starts = np.concatenate(([0], np.cumsum([len(g) for g in groups])[:-1]))
    counts = np.array([len(g) for g in groups], dtype=np.float64) * group_scale(groups)
    Gcat = np.concatenate(groups)
    for k, s in enumerate(strokes):
        if not usable[k]:
            continue
        kps = resample_sizes(s, sizes)
        cat = np.concatenate([kps[n] for n in sizes])
        d_f = np.add.reduceat(np.sqrt(np.sum((cat[fwd] - Gcat) ** 2, axis=1)), starts) / counts
        d_r = np.add.reduceat(np.sqrt(np.sum((cat[rev] - Gcat) ** 2, axis=1)), starts) / counts
        D[k] = np.minimum(d_f, d_r)
        for j, g in enumerate(groups):
            keys[k][j] = kps[len(g)][::-1] if d_r[j] < d_f[j] else kps[len(g)]
    return D, keys


def emission(D: np.ndarray, sigma: float) -> np.ndarray:
    """Eq. 5 for a distance matrix; 0 beyond 3 sigma."""
    P = np.exp(-(D**2) / (2 * sigma**2))
    P[~(D <= 3 * sigma)] = 0.0
    return P


def transition_matrix(groups: LandmarkGroups, related_factor: float = 2.0) -> np.ndarray:
    """(G, G) row-stochastic transitions: related pairs ``related_factor`` times the others."""
    n = len(groups)
    A = np.ones((n, n))
    for i, a in enumerate(groups.names):
        for j, b in enumerate(groups.names):
            if i != j and groups.is_related(a, b):
                A[i, j] = related_factor
    return A / A.sum(axis=1, keepdims=True)


def viterbi(log_pi: np.ndarray, log_A: np.ndarray, log_B: np.ndarray) -> np.ndarray:
    """Most probable state path.

    Parameters
    ----------
    log_pi : (G,) float
    log_A : (G, G) float
    log_B : (K, G) float
        Log emissions of K observations (finite somewhere in every row).

    Returns
    -------
    (K,) int
        Ties go to the lower state index (deterministic).
    """
    K, G = log_B.shape
    delta = log_pi + log_B[0]
    back = np.zeros((K, G), dtype=np.int64)
    for k in range(1, K):
        scores = delta[:, None] + log_A  # (from, to)
        back[k] = np.argmax(scores, axis=0)
        delta = scores[back[k], np.arange(G)] + log_B[k]
    path = np.empty(K, dtype=np.int64)
    path[-1] = int(np.argmax(delta))
    for k in range(K - 1, 0, -1):
        path[k - 1] = back[k, path[k]]
    return path


def _runner_up(P_row: np.ndarray, D_row: np.ndarray, chosen: int | None) -> int | None:
    order = np.lexsort((D_row, -P_row))
    for j in order:
        if j != chosen and (P_row[j] > 0 or chosen is None):
            return int(j)
    return None


class HMMMatcher:
    """The paper's matcher (sec. 5.1).

    Parameters
    ----------
    groups : LandmarkGroups
    sigma : float
        Emission width in face units.
    related_factor : float
        Transition weight of related pairs relative to the others.
    """

    name = "hmm"

    def __init__(self, groups: LandmarkGroups, sigma: float = SIGMA, related_factor: float = 2.0):
        self.groups, self.sigma = groups, float(sigma)
        self.log_A = np.log(transition_matrix(groups, related_factor))
        self.log_pi = np.full(len(groups), -np.log(len(groups)))

    def match(self, strokes: list, groups: list, *, problems: list | None = None) -> list:
        problems = problems or [""] * len(strokes)
        usable = np.array([not p for p in problems], dtype=bool)
        D, keys = distance_matrix(strokes, groups, usable)
        P = emission(D, self.sigma)
        valid = usable & (P.max(axis=1) > 0) if len(strokes) else usable
        out = []
        path = {}
        if valid.any():
            with np.errstate(divide="ignore"):
                log_B = np.log(P[valid])
            for k, j in zip(np.flatnonzero(valid), viterbi(self.log_pi, self.log_A, log_B)):
                path[int(k)] = int(j)
        for k in range(len(strokes)):
            if not usable[k]:
                out.append(StrokeMatch(None, problems[k], float("nan"), 0.0, None))
            elif k not in path:
                j = int(np.argmin(D[k]))
                out.append(StrokeMatch(None, f"farther than 3 sigma from every group (nearest "
                                             f"{self.groups.names[j]} at {D[k, j]:.3f})",
                                       float(D[k, j]), 0.0, j))
            else:
                j = path[k]
                out.append(StrokeMatch(j, "", float(D[k, j]), float(P[k, j]), _runner_up(P[k], D[k], j),
                                       keys[k][j]))
        return out


def hmm_factory(groups: LandmarkGroups, sigma: float = SIGMA) -> HMMMatcher:
    """Entry point of the ``hmm`` sketch matcher (the paper's)."""
    return HMMMatcher(groups, sigma)


def load_matcher(name: str, groups: LandmarkGroups, sigma: float = SIGMA) -> StrokeMatcher:
    """Sketch-matcher plugin ``name`` (entry-point group ``workbench.sketch_matchers``)."""
    from workbench.plugins import load

    return load("workbench.sketch_matchers", name, StrokeMatcher, groups=groups, sigma=sigma)
