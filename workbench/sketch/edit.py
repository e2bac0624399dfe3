"""Sketch -> landmark edit at frame t0, and the edit file (docs/formats.md).

The groups are taken from the *detected* landmarks of frame t0 (what the
user sees and draws over). Each matched stroke deforms its group (eq. 7);
landmarks shared by two groups (eye and lip corners) take the mean of the
positions the edited groups give them; when two strokes map to the same
group the later one wins (a redraw). Unedited landmarks do not move.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from workbench.core.io import atomic_path, check_performance, read_format_json
from workbench.model.landmarks import LandmarkGroups, load_groups
from workbench.sketch.deform import WEIGHT, deform_group
from workbench.sketch.keypoints import denormalise, face_frame, normalise
from workbench.sketch.mapping import SIGMA, HMMMatcher, StrokeMatcher
from workbench.sketch.strokes import Sketch

EDIT_FORMAT = "workbench.sketch_edit"
EDIT_VERSION = 1


@dataclass
class SketchEdit:
    """The result of mapping a sketch at frame t0.

    Attributes
    ----------
    frame : int
    sketch : Sketch
    matches : list of StrokeMatch
    landmarks : (68, 2) float
        The frame's landmarks the strokes were matched to (pixels).
    edited_landmarks : (68, 2) float
    edited : (68,) bool
        Landmarks that moved.
    sigma, weight : float
    matcher : str
    performance_checksum : str
    """

    frame: int
    sketch: Sketch
    matches: list
    landmarks: np.ndarray
    edited_landmarks: np.ndarray
    edited: np.ndarray
    sigma: float
    weight: float
    matcher: str
    performance_checksum: str = ""
    groups: LandmarkGroups = field(default_factory=load_groups)

    def to_json(self) -> dict:
        names = self.groups.names
        return {
            "format": EDIT_FORMAT,
            "version": EDIT_VERSION,
            "frame": int(self.frame),
            "performance_checksum": self.performance_checksum,
            "matcher": self.matcher,
            "sigma": self.sigma,
            "weights": {"position": 1.0, "shape": self.weight},
            "strokes": self.sketch.to_json(),
            "mapping": [
                {"stroke": k, "group": None if m.group is None else names[m.group], "reason": m.reason or None,
                 "distance": None if not np.isfinite(m.distance) else round(m.distance, 6),
                 "probability": round(m.probability, 6),
                 "runner_up": None if m.runner_up is None else names[m.runner_up]}
                for k, m in enumerate(self.matches)
            ],
            "landmarks": np.round(self.landmarks, 4).tolist(),
            "edited_landmarks": np.round(self.edited_landmarks, 4).tolist(),
            "edited": np.flatnonzero(self.edited).tolist(),
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write the edit file atomically."""
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(self.to_json(), indent=1))


def map_sketch(landmarks: np.ndarray, sketch: Sketch, *, matcher: StrokeMatcher | None = None,
               groups: LandmarkGroups | None = None, sigma: float = SIGMA, weight: float = WEIGHT,
               performance_checksum: str = "") -> SketchEdit:
    """Map the strokes to groups and deform the matched groups.

    Parameters
    ----------
    landmarks : (68, 2) float
        Landmarks of frame ``sketch.frame`` (pixels).
    sketch : Sketch
    matcher : StrokeMatcher, optional
        Default :class:`HMMMatcher` with ``sigma``.
    groups : LandmarkGroups, optional
    sigma, weight : float
        Emission width and shape-prior weight, face units.

    Returns
    -------
    SketchEdit
    """
    groups = groups or load_groups()
    matcher = matcher or HMMMatcher(groups, sigma)
    origin, scale = face_frame(landmarks)
    L = normalise(landmarks, origin, scale)
    G = [L[idx] for idx in groups.indices]
    strokes = [normalise(s.points, origin, scale) if not s.problem else s.points for s in sketch.strokes]
    matches = matcher.match(strokes, G, problems=[s.problem for s in sketch.strokes])
    # The last stroke of each group wins; then shared landmarks average over the edited groups.
    last = {}
    for m in matches:
        if m.group is not None:
            last[m.group] = m
    acc = np.zeros((68, 2))
    count = np.zeros(68)
    for j, m in last.items():
        deformed, _, _ = deform_group(m.keypoints, G[j], weight=weight)
        np.add.at(acc, groups.indices[j], deformed)
        np.add.at(count, groups.indices[j], 1)
    edited = count > 0
    out = L.copy()
    out[edited] = acc[edited] / count[edited, None]
    return SketchEdit(frame=sketch.frame, sketch=sketch, matches=matches, landmarks=np.asarray(landmarks, float),
                      edited_landmarks=np.where(edited[:, None], denormalise(out, origin, scale), landmarks),
                      edited=edited, sigma=float(getattr(matcher, "sigma", sigma)), weight=float(weight),
                      matcher=matcher.name, performance_checksum=performance_checksum, groups=groups)


def load_edit(path: str | os.PathLike, *, performance_checksum: str | None = None) -> dict:
    """Read a sketch-edit file: the JSON document, after checking its format, version and arrays.

    Parameters
    ----------
    performance_checksum : str, optional
        The file must have been made for the Performance with this checksum.

    Raises
    ------
    InputFileError
        Not a sketch-edit file; ``landmarks`` / ``edited_landmarks`` not (68, 2), or not finite where
        edited; ``frame`` not a frame index; made for another Performance.
    """
    import numpy as np

    from workbench.core.errors import InputFileError

    doc = read_format_json(path, EDIT_FORMAT, EDIT_VERSION, "sketch-edit file")
    try:
        L = np.asarray(doc["landmarks"], dtype=float)
        Lh = np.asarray(doc["edited_landmarks"], dtype=float)
        frame = doc["frame"]
    except (KeyError, TypeError, ValueError) as exc:
        raise InputFileError(path, f"not a complete sketch-edit file ({exc})") from None
    if L.shape != (68, 2) or Lh.shape != (68, 2):
        raise InputFileError(path, f"landmarks {L.shape} and edited_landmarks {Lh.shape} must be (68, 2)")
    if not isinstance(frame, int) or frame < 0:
        raise InputFileError(path, f"frame {frame!r} is not a frame index")
    if performance_checksum is not None:
        check_performance(doc, performance_checksum, path)
    return doc
