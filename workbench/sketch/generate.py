"""Synthetic strokes drawn over a face's landmarks, for the stroke benchmark and for training.

All coordinates are face units (:mod:`workbench.sketch.keypoints`): origin at
the outer eye corners' midpoint, unit their distance, y down. Kinds:

``clean``
    the group's polyline, densified and mildly smoothed, after a mild random
    change (scale 0.95-1.15, rotation +-3 degrees, shift +-0.015), drawn in
    the group's direction or reversed;
``noisy``
    a stronger edit (scale 0.9-1.25, rotation +-5 degrees, shift +-0.03) plus
    one or two of jitter, wobble, overshoot and partial coverage;
``ambiguous``
    a stroke between an upper eyelid and its eyebrow, the blend
    ``(1 - f) lid + f brow`` of the two polylines with f in [0.4, 0.55] (from
    f = 0.5 on it is nearer the brow), drawn right after a stroke on the same
    eye's lower lid; the intended group is the upper eyelid (paper Fig. 5);
``invalid``
    a scribble on a cheek or a stroke off the face, between two valid strokes.

Groups that no stroke could tell apart on a frame (:func:`distinct_groups`:
the two inner lips of a closed mouth lie on one line) are not drawn there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.model.landmarks import LandmarkGroups
from workbench.sketch.keypoints import resample


@dataclass
class GeneratedSketch:
    """Strokes (list of (m, 2) face-unit arrays), their true groups (index or None) and which to score."""

    strokes: list
    truth: list
    scored: list


def _smooth(p: np.ndarray, passes: int = 2) -> np.ndarray:
    for _ in range(passes):
        q = p.copy()
        q[1:-1] = 0.25 * p[:-2] + 0.5 * p[1:-1] + 0.25 * p[2:]
        p = q
    return p


def _similarity(p: np.ndarray, rng, scale=(0.9, 1.25), angle=5.0, shift=0.03) -> np.ndarray:
    c = p.mean(0)
    a = np.radians(rng.uniform(-angle, angle))
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return (p - c) @ R.T * rng.uniform(*scale) + c + rng.uniform(-shift, shift, 2)


def clean_stroke(group: np.ndarray, rng, *, scale=(0.95, 1.15), angle=3.0, shift=0.015) -> np.ndarray:
    """A clean stroke over a group's (n, 2) landmarks."""
    p = _smooth(resample(group, max(24, 6 * len(group))))
    p = _similarity(p, rng, scale, angle, shift)
    return p[::-1] if rng.random() < 0.5 else p


def noisy_stroke(group: np.ndarray, rng) -> np.ndarray:
    """An edited stroke with one or two of: jitter, wobble, overshoot, partial coverage."""
    p = clean_stroke(group, rng, scale=(0.9, 1.25), angle=5.0, shift=0.03)
    length = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
    kinds = rng.choice(["jitter", "wobble", "overshoot", "partial"], size=rng.integers(1, 3), replace=False)
    for kind in kinds:
        if kind == "jitter":
            p = p + rng.normal(0.0, 0.012, p.shape)
        elif kind == "wobble":
            t = np.linspace(0, 1, len(p))
            d = np.gradient(p, axis=0)
            n = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
            p = p + n * (0.02 * np.sin(2 * np.pi * rng.uniform(1.0, 2.5) * t + rng.uniform(0, 2 * np.pi)))[:, None]
        elif kind == "overshoot":
            e = rng.uniform(0.08, 0.2) * length
            a = p[0] + (p[0] - p[1]) / max(np.linalg.norm(p[0] - p[1]), 1e-9) * e
            b = p[-1] + (p[-1] - p[-2]) / max(np.linalg.norm(p[-1] - p[-2]), 1e-9) * e
            p = np.vstack([a, p, b]) if rng.random() < 0.5 else (np.vstack([a, p]) if rng.random() < 0.5
                                                                  else np.vstack([p, b]))
        else:
            k = int(len(p) * rng.uniform(0.1, 0.2))
            p = p[k:] if rng.random() < 0.5 else p[: len(p) - k]
    return p


def invalid_stroke(landmarks: np.ndarray, rng) -> np.ndarray:
    """A scribble on a cheek or a stroke off the face, (m, 2)."""
    if rng.random() < 0.5:
        # Cheek centre: between the outer eye corner, the nose base side and the jaw.
        side = rng.choice([0, 1])
        eye, nose, jaw = (36, 31, 3) if side == 0 else (45, 35, 13)
        c = (landmarks[eye] + landmarks[nose] + landmarks[jaw]) / 3 + rng.normal(0, 0.03, 2)
        n = rng.integers(5, 10)
        return c + rng.uniform(-0.09, 0.09, (n, 2))
    lo, hi = landmarks.min(0), landmarks.max(0)
    span = hi - lo
    where = rng.choice(["above", "left", "right"])
    if where == "above":
        y = lo[1] - rng.uniform(0.45, 0.8) * span[1]
        x0 = rng.uniform(lo[0], hi[0] - 0.3 * span[0])
        a, b = np.array([x0, y]), np.array([x0 + rng.uniform(0.2, 0.5) * span[0], y + rng.uniform(-0.1, 0.1)])
    else:
        x = lo[0] - rng.uniform(0.3, 0.6) * span[0] if where == "left" else hi[0] + rng.uniform(0.3, 0.6) * span[0]
        y0 = rng.uniform(lo[1], hi[1] - 0.3 * span[1])
        a, b = np.array([x, y0]), np.array([x + rng.uniform(-0.1, 0.1), y0 + rng.uniform(0.2, 0.5) * span[1]])
    return resample(np.vstack([a, b]), 12)


def distinct_groups(landmarks: np.ndarray, groups: LandmarkGroups, min_distance: float = 0.06) -> np.ndarray:
    """Groups whose exact stroke is at least ``min_distance`` (face units) from every other group, (G,) bool."""
    from workbench.sketch.keypoints import stroke_distance

    G = [landmarks[idx] for idx in groups.indices]
    ok = np.ones(len(G), bool)
    for a in range(len(G)):
        for b in range(len(G)):
            if a != b and stroke_distance(G[a], G[b])[0] < min_distance:
                ok[a] = False
    return ok


def _ordered_groups(groups: LandmarkGroups, rng, n: int, allowed: np.ndarray | None = None) -> list:
    """n distinct groups in a plausible drawing order: related groups drawn one after the other."""
    names = list(groups.names)
    order = []
    pool = [int(j) for j in rng.permutation(len(names)) if allowed is None or allowed[j]]
    while pool and len(order) < n:
        j = int(pool.pop(0))
        order.append(j)
        partners = [k for k in pool if groups.is_related(names[j], names[k])]
        if partners and len(order) < n and rng.random() < 0.7:
            k = int(partners[0])
            pool.remove(k)
            order.append(k)
    return order


def generate_sketch(landmarks: np.ndarray, groups: LandmarkGroups, kind: str, rng,
                    allowed: np.ndarray | None = None) -> GeneratedSketch:
    """One sketch of ``kind`` over (68, 2) face-unit landmarks.

    ``allowed`` (G,) bool limits the groups drawn (default :func:`distinct_groups`).
    """
    G = [landmarks[idx] for idx in groups.indices]
    if allowed is None:
        allowed = distinct_groups(landmarks, groups)
    if kind in ("clean", "noisy"):
        make = clean_stroke if kind == "clean" else noisy_stroke
        order = _ordered_groups(groups, rng, int(rng.integers(1, 7)), allowed)
        return GeneratedSketch([make(G[j], rng) for j in order], list(order), [True] * len(order))
    if kind == "ambiguous":
        side = rng.choice(["right", "left"])
        up, low, brow = (groups.index(f"{side}_upper_eyelid"), groups.index(f"{side}_lower_eyelid"),
                         groups.index(f"{side}_eyebrow"))
        f = rng.uniform(0.4, 0.55)
        lid, brow_pts = resample(G[up], 24), resample(G[brow], 24)
        if np.linalg.norm(lid[0] - brow_pts[0]) > np.linalg.norm(lid[0] - brow_pts[-1]):
            brow_pts = brow_pts[::-1]  # blend corresponding ends
        amb = _smooth((1 - f) * lid + f * brow_pts)
        amb = amb[::-1] if rng.random() < 0.5 else amb
        return GeneratedSketch([clean_stroke(G[low], rng), amb], [low, up], [False, True])
    if kind == "invalid":
        # An invalid stroke between two valid ones: the valid ones must stay right.
        a, b = _ordered_groups(groups, rng, 2, allowed)[:2]
        strokes = [clean_stroke(G[a], rng), invalid_stroke(landmarks, rng), clean_stroke(G[b], rng)]
        return GeneratedSketch(strokes, [a, None, b], [False, True, False])
    raise ValueError(f"unknown stroke kind {kind!r}")
