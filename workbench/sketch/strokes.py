"""The stroke file: what the user drew on frame t0 (docs/formats.md).

JSON ``{"version": 1, "frame": t0, "image_size": [w, h],
"strokes": [{"points": [[x, y], ...], "times": [...]}]}`` in frame pixel
coordinates (pixel centres at integers), strokes in the order drawn.

File-level problems (not JSON, wrong version, wrong structure) raise
:class:`~workbench.core.errors.InputFileError`. A single bad stroke (NaN or
infinite coordinates, fewer than two distinct points, entirely outside the
image) is kept with ``problem`` set, so the mapping rejects it with that
reason and the other strokes go on.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.core.errors import InputFileError
from workbench.core.io import atomic_path, read_json

STROKES_VERSION = 1


@dataclass(frozen=True, eq=False)
class Stroke:
    """One stroke. ``points`` (n, 2) float pixels; ``times`` (n,) seconds or None; ``problem`` why unusable."""

    points: np.ndarray
    times: np.ndarray | None = None
    problem: str = ""

    def to_json(self) -> dict:
        d = {"points": np.asarray(self.points, dtype=float).tolist()}
        if self.times is not None:
            d["times"] = np.asarray(self.times, dtype=float).tolist()
        return d


@dataclass(frozen=True, eq=False)
class Sketch:
    """The strokes drawn on one frame, in drawing order."""

    frame: int
    image_size: tuple
    strokes: tuple = field(default_factory=tuple)

    def to_json(self) -> dict:
        return {"version": STROKES_VERSION, "frame": int(self.frame), "image_size": [int(v) for v in self.image_size],
                "strokes": [s.to_json() for s in self.strokes]}

    def save(self, path: str | os.PathLike) -> None:
        """Write the stroke file atomically."""
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(self.to_json(), indent=1))


def stroke_problem(points: np.ndarray, image_size: tuple) -> str:
    """Why a stroke cannot be used ("" if it can).

    Parameters
    ----------
    points : (n, 2) float
    image_size : (2,) int
        (width, height).
    """
    if points.ndim != 2 or points.shape[1] != 2:
        return "points must be a list of [x, y] pairs"
    if len(points) == 0:
        return "empty stroke"
    if not np.all(np.isfinite(points)):
        return "NaN or infinite coordinates"
    if len(points) < 2 or np.all(np.abs(points - points[0]).max(axis=1) == 0):
        return "single-point stroke (needs at least two distinct points)"
    w, h = image_size
    inside = (points[:, 0] >= -0.5) & (points[:, 0] <= w - 0.5) & (points[:, 1] >= -0.5) & (points[:, 1] <= h - 0.5)
    if not inside.any():
        return "stroke lies entirely outside the image"
    return ""


def parse_sketch(doc, path: str | os.PathLike = "<strokes>") -> Sketch:
    """Validate a decoded stroke document (see the module docstring)."""
    if not isinstance(doc, dict):
        raise InputFileError(path, "a stroke file is a JSON object")
    if doc.get("version") != STROKES_VERSION:
        raise InputFileError(path, f"stroke file version {doc.get('version')!r} is not supported "
                                   f"(this workbench reads version {STROKES_VERSION})")
    try:
        frame = int(doc["frame"])
        w, h = (int(v) for v in doc["image_size"])
    except (KeyError, TypeError, ValueError):
        raise InputFileError(path, "needs 'frame' (int) and 'image_size' [width, height]") from None
    if w <= 0 or h <= 0:
        raise InputFileError(path, f"image_size {w}x{h} is empty")
    raw = doc.get("strokes", [])
    if not isinstance(raw, list):
        raise InputFileError(path, "'strokes' must be a list")
    strokes = []
    for k, item in enumerate(raw):
        if not isinstance(item, dict) or "points" not in item:
            raise InputFileError(path, f"stroke {k} must be an object with 'points'")
        try:
            pts = np.array(item["points"], dtype=np.float64).reshape(-1, 2) if item["points"] else np.zeros((0, 2))
        except (TypeError, ValueError):
            strokes.append(Stroke(np.zeros((0, 2)), None, "points must be a list of [x, y] numbers"))
            continue
        times = item.get("times")
        t = None
        if times is not None:
            try:
                t = np.asarray(times, dtype=np.float64).ravel()
            except (TypeError, ValueError):
                t = None
            if t is None or t.size != len(pts):
                raise InputFileError(path, f"stroke {k}: 'times' must have one number per point")
        strokes.append(Stroke(pts, t, stroke_problem(pts, (w, h))))
    return Sketch(frame, (w, h), tuple(strokes))


def check_sketch(sketch: Sketch, perf, path: str | os.PathLike = "<strokes>") -> None:
    """Refuse strokes that do not belong to a Performance's video.

    Parameters
    ----------
    sketch : Sketch
    perf : Performance
        Its ``image_size`` (width, height) and ``n_frames``.
    path : path-like
        The stroke file, named in the error.

    Raises
    ------
    InputFileError
        The strokes were drawn on frames of another size, or on a frame the Performance does not have.
    """
    size = tuple(int(v) for v in perf.image_size)
    if tuple(sketch.image_size) != size:
        raise InputFileError(path, f"the strokes were drawn on {list(sketch.image_size)} frames; the video's "
                                   f"are {list(size)}")
    if not 0 <= sketch.frame < perf.n_frames:
        raise InputFileError(path, f"the strokes were drawn on frame {sketch.frame}; the Performance has "
                                   f"frames 0-{perf.n_frames - 1}")


def load_sketch(path: str | os.PathLike) -> Sketch:
    """Read and validate a stroke file.

    Raises
    ------
    InputFileError
        Missing, not JSON, wrong version or structure.
    """
    path = Path(path)
    doc = read_json(path)
    return parse_sketch(doc, path)
