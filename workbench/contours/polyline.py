"""Polylines on the surface, the unit of every contour drawing (paper sec. 7), and their splitting helpers.

A :class:`Polyline` is one line of the drawing: each point has its 3D
position (model frame, mm), its pixel position, the face it lies in and its
barycentric coordinates in that face, so that an edited line can be lifted
back onto the mesh. The helpers cut polylines into runs of flagged points
(:func:`flag_runs`, :func:`split_runs`), join the two ends of a closed line cut open
(:func:`merge_wrap`) and drop repeated points (:func:`clean`); the hidden-line
removal (:mod:`workbench.contours.scene`) and the silhouette
(:mod:`workbench.contours.silhouette`) use them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The kinds of line (the order of :func:`workbench.contours.drawing.extract_contours`'s output).
KINDS = ("silhouette", "occluding", "suggestive", "boundary", "feature")

#: Default minimum polyline length, as a fraction of the image diagonal.
MIN_LENGTH_FRACTION = 0.015


@dataclass
class Polyline:
    """One line of the drawing: points on the surface, in order (closed lines repeat the first point last).

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    points3d : (n, 3) float
        Model-frame points (mm).
    points2d : (n, 2) float
        Pixel positions.
    faces : (n,) int
        Face (index into ``F``) of each point.
    bary : (n, 3) float
        Barycentric coordinates of each point in its face: ``points3d[i] =
        bary[i] @ V[F[faces[i]]]``.
    name : str
        Optional label (the vertex chain's name for feature lines).
    """

    kind: str
    points3d: np.ndarray
    points2d: np.ndarray
    faces: np.ndarray
    bary: np.ndarray
    name: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown polyline kind {self.kind!r} (one of {', '.join(KINDS)})")
        self.points3d = np.asarray(self.points3d, dtype=np.float64).reshape(-1, 3)
        self.points2d = np.asarray(self.points2d, dtype=np.float64).reshape(-1, 2)
        self.faces = np.asarray(self.faces, dtype=np.int64).reshape(-1)
        self.bary = np.asarray(self.bary, dtype=np.float64).reshape(-1, 3)
        n = len(self.points2d)
        if not (len(self.points3d) == len(self.faces) == len(self.bary) == n):
            raise ValueError("points3d, points2d, faces and bary must have one row per point")

    def __len__(self) -> int:
        return len(self.points2d)

    @property
    def length_px(self) -> float:
        """Length of the 2D polyline in pixels."""
        if len(self) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.points2d, axis=0), axis=1).sum())

    def take(self, idx, kind: str | None = None) -> "Polyline":
        """The points ``idx`` (slice or index array) as a new polyline, optionally of another kind."""
        return Polyline(kind or self.kind, self.points3d[idx], self.points2d[idx], self.faces[idx],
                        self.bary[idx], self.name)

    def reversed(self) -> "Polyline":
        return self.take(slice(None, None, -1))


def concat(a: Polyline, b: Polyline, kind: str) -> Polyline:
    """``a`` followed by ``b`` as one polyline of ``kind`` (the name of the first that has one)."""
    return Polyline(kind, np.vstack([a.points3d, b.points3d]), np.vstack([a.points2d, b.points2d]),
                    np.concatenate([a.faces, b.faces]), np.vstack([a.bary, b.bary]), a.name or b.name)


def flag_runs(flags: np.ndarray, *, overlap: bool = False) -> list:
    """Index ranges ``(i, j)`` (half-open) of the runs of True; with ``overlap`` a run also takes the point after it
    and the one before it (so that complementary runs share their end points and leave no gap)."""
    f = np.concatenate([[False], flags.astype(bool), [False]])
    d = np.diff(f.astype(np.int8))
    starts, stops = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    if overlap:
        starts = np.maximum(starts - 1, 0)
        stops = np.minimum(stops + 1, len(flags))
    return [(int(a), int(b)) for a, b in zip(starts, stops)]


def clean(polys: list) -> list:
    """Drop repeated consecutive points (within 1e-9 mm: zero crossings at a vertex where the scalar is 0, joins)
    and lines left with fewer than 2 points."""
    out = []
    for p in polys:
        if len(p) >= 2:
            keep = np.append(np.linalg.norm(np.diff(p.points3d, axis=0), axis=1) > 1e-9, True)
            # of two equal points the second stays: its face is the one of the segment that follows
            if not keep.all():
                p = p.take(keep)
        if len(p) >= 2:
            out.append(p)
    return out


def split_runs(poly: Polyline, keep: np.ndarray, kind: str | None = None, overlap: bool = False) -> list:
    """The runs of ``keep`` (n,) bool along ``poly`` (:func:`flag_runs`) with at least 2 points, as polylines."""
    return [poly.take(slice(a, b), kind) for a, b in flag_runs(keep, overlap=overlap) if b - a >= 2]


def is_closed(P: np.ndarray) -> bool:
    """Whether the points (n, 3) are a closed line: more than 2 of them, the last equal to the first."""
    return len(P) > 2 and np.allclose(P[0], P[-1])


def merge_wrap(poly: Polyline, keep: np.ndarray, pieces: list) -> list:
    """A closed line's pieces that run through its first (= last) point are one piece."""
    if is_closed(poly.points3d) and keep[0] and keep[-1] and len(pieces) > 1:
        first, last = pieces[0], pieces.pop()
        pieces[0] = concat(last, first.take(slice(1, None)), first.kind)
    return pieces

