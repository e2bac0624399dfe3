"""Baseline sketch matchers the paper compares against (sec. 9.4), behind the HMM's protocol.

``geometry`` (after Miranda et al. 2012)
    each stroke to the group nearest by shape distance d(S, G), alone: no
    drawing order, no prior; rejected beyond 3 sigma like the HMM.
``learned`` (after Nataneli et al. 2011)
    a k-nearest-neighbour classifier over stroke features (position, end
    points, length, extent, orientation, bend), trained on strokes generated
    over many synthetic faces (random identities, expressions and poses of the
    face model), with a class for strokes that are no feature at all.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from workbench.sketch.mapping import SIGMA, StrokeMatch, distance_matrix, emission


class GeometryMatcher:
    """Nearest group by key-point distance, each stroke on its own."""

    name = "geometry"

    def __init__(self, groups, sigma: float = SIGMA):
        self.groups, self.sigma = groups, float(sigma)

    def match(self, strokes: list, groups: list, *, problems: list | None = None) -> list:
        problems = problems or [""] * len(strokes)
        usable = np.array([not p for p in problems], dtype=bool)
        D, keys = distance_matrix(strokes, groups, usable)
        P = emission(D, self.sigma)
        out = []
        for k in range(len(strokes)):
            if not usable[k]:
                out.append(StrokeMatch(None, problems[k], float("nan"), 0.0, None))
                continue
            order = np.argsort(D[k], kind="stable")
            j, r = int(order[0]), int(order[1])
            if P[k, j] == 0:
                out.append(StrokeMatch(None, f"farther than 3 sigma from every group (nearest "
                                             f"{self.groups.names[j]} at {D[k, j]:.3f})", float(D[k, j]), 0.0, j))
            else:
                out.append(StrokeMatch(j, "", float(D[k, j]), float(P[k, j]), r, keys[k][j]))
        return out


def stroke_features(p: np.ndarray) -> np.ndarray:
    """(13,) features of a face-unit stroke (m, 2), independent of drawing direction."""
    a, b = p[0], p[-1]
    if (b[0], b[1]) < (a[0], a[1]):
        p, a, b = p[::-1], b, a
    chord = b - a
    L = float(np.linalg.norm(chord))
    path = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
    theta = np.arctan2(chord[1], chord[0])
    n = np.array([-chord[1], chord[0]]) / max(L, 1e-9)
    bend = float(((p - a) @ n).mean()) / max(L, 1e-9)
    ext = p.max(0) - p.min(0)
    c = p.mean(0)
    return np.array([c[0], c[1], a[0], a[1], b[0], b[1], L, path, ext[0], ext[1],
                     np.cos(2 * theta), np.sin(2 * theta), bend])


@lru_cache(maxsize=2)
def _training_set(n_faces: int, seed: int):
    """Features and labels (-1 = no feature) of strokes over ``n_faces`` synthetic faces."""
    from workbench.core.camera import head_rotation, project
    from workbench.model.expressions import expression_basis
    from workbench.model.landmarks import load_groups, outline_jaw_landmarks
    from workbench.model.sfm import load_model
    from workbench.sketch.generate import clean_stroke, invalid_stroke, noisy_stroke
    from workbench.sketch.keypoints import face_frame, normalise

    model = load_model()
    basis = expression_basis(model, "extended")
    groups = load_groups()
    rng = np.random.default_rng(seed)
    L = model.landmark_to_vertex.copy()
    L[60], L[64] = L[48], L[54]
    X, y = [], []
    for _ in range(n_faces):
        e = np.where(rng.random(basis.size) < 0.3, rng.uniform(0, 0.8, basis.size), 0.0)
        V = model.identity_mesh(rng.normal(0, 1, model.n_identity)) + np.tensordot(e, basis.shapes, 1)
        R = head_rotation(rng.uniform(-20, 20), rng.uniform(-10, 10), rng.uniform(-10, 10))
        uv = project(V @ R.T + np.array([0, 0, 600.0]), 800.0, np.zeros(2))
        lm = uv[L]
        lm[:17] = outline_jaw_landmarks(uv, L)[0]
        # The SFM has no inner mouth corners: put them a fifth of the way from the outer corners
        # to the inner lips' middle, where a detector marks them.
        mid = 0.5 * (lm[62] + lm[66])
        lm[60], lm[64] = lm[48] + 0.2 * (mid - lm[48]), lm[54] + 0.2 * (mid - lm[54])
        lm = normalise(lm, *face_frame(lm))
        for j, idx in enumerate(groups.indices):
            for make in (clean_stroke, noisy_stroke, noisy_stroke):
                X.append(stroke_features(make(lm[idx], rng)))
                y.append(j)
        for _ in range(8):
            X.append(stroke_features(invalid_stroke(lm, rng)))
            y.append(-1)
    return np.array(X), np.array(y)


class LearnedMatcher:
    """k-NN over stroke features, trained on generated strokes (see the module docstring).

    Parameters
    ----------
    groups : LandmarkGroups
    sigma : float
        Unused (the classifier has no distance threshold); kept for the common factory signature.
    k : int
        Neighbours that vote.
    n_faces : int
        Synthetic faces in the training set (about 40 strokes each).
    """

    name = "learned"

    def __init__(self, groups, sigma: float = SIGMA, k: int = 5, n_faces: int = 100, seed: int = 1234):
        self.groups, self.sigma, self.k = groups, float(sigma), int(k)
        X, self.labels = _training_set(n_faces, seed)
        self.mean, self.std = X.mean(0), X.std(0) + 1e-9
        self.X = (X - self.mean) / self.std

    def match(self, strokes: list, groups: list, *, problems: list | None = None) -> list:
        problems = problems or [""] * len(strokes)
        usable = np.array([not p for p in problems], dtype=bool)
        D, keys = distance_matrix(strokes, groups, usable)
        out = []
        for k, s in enumerate(strokes):
            if not usable[k]:
                out.append(StrokeMatch(None, problems[k], float("nan"), 0.0, None))
                continue
            f = (stroke_features(np.asarray(s)) - self.mean) / self.std
            near = np.argsort(np.sum((self.X - f) ** 2, axis=1))[: self.k]
            votes = np.bincount(self.labels[near] + 1, minlength=len(groups) + 1)
            ranked = np.argsort(-votes, kind="stable")
            best, second = int(ranked[0]) - 1, int(ranked[1]) - 1
            prob = votes[ranked[0]] / self.k
            if best < 0:
                j = int(np.argmin(D[k]))
                out.append(StrokeMatch(None, "classified as no facial feature", float(D[k, j]), 0.0,
                                       second if second >= 0 else None))
            else:
                out.append(StrokeMatch(best, "", float(D[k, best]), float(prob), second if second >= 0 else None,
                                       keys[k][best]))
        return out


def geometry_factory(groups, sigma: float = SIGMA) -> GeometryMatcher:
    """Entry point of the ``geometry`` sketch matcher."""
    return GeometryMatcher(groups, sigma)


def learned_factory(groups, sigma: float = SIGMA) -> LearnedMatcher:
    """Entry point of the ``learned`` sketch matcher."""
    return LearnedMatcher(groups, sigma)
