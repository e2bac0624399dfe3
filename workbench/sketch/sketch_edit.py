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


def map_strokes(perf, strokes, frame: int | None = None, *, matcher: str = "hmm", sigma: float | None = None,
                weight: float | None = None, performance_path: str | os.PathLike | None = None,
                performance_checksum: str | None = None, groups: LandmarkGroups | None = None) -> SketchEdit:
    """Map strokes drawn on one frame of a fitted video to landmark groups and deform them (sec. 5).

    The one entry from strokes to a :class:`SketchEdit`: the command line, the window, the stream and
    :func:`workbench.map_strokes` all come through here, with the same checks.

    Parameters
    ----------
    perf : Performance
        The fit of the video the strokes were drawn on.
    strokes : path-like or Sketch
        A stroke file (docs/formats.md) or a :class:`~workbench.sketch.strokes.Sketch`.
    frame : int, optional
        Must equal the frame the strokes were drawn on, if given.
    matcher : str
        A stroke-matcher plugin (``hmm``, ``geometry``, ``learned``, or a third party's).
    sigma, weight : float, optional
        Emission width (outer-eye-corner distances) and eq. 7's shape weight (default
        :data:`~workbench.sketch.mapping.SIGMA` and :data:`~workbench.sketch.deform.WEIGHT`).
    performance_path : path-like, optional
        The Performance's file: its checksum is recorded in the edit, and errors name it.
    performance_checksum : str, optional
        The Performance file's checksum, where the caller has it already (else read from
        ``performance_path``).
    groups : LandmarkGroups, optional
        Default the iBUG-68 groups.

    Returns
    -------
    SketchEdit

    Raises
    ------
    InputFileError
        Strokes of another frame size or frame, or drawn on a frame without a face.
    """
    from workbench.core.errors import InputFileError
    from workbench.core.io import file_checksum
    from workbench.sketch.mapping import load_matcher
    from workbench.sketch.strokes import check_sketch, load_sketch

    sketch = strokes if isinstance(strokes, Sketch) else load_sketch(strokes)
    name = "<strokes>" if isinstance(strokes, Sketch) else strokes
    if frame is not None and frame != sketch.frame:
        raise InputFileError(name, f"strokes were drawn on frame {sketch.frame}, not on frame {frame}")
    check_sketch(sketch, perf, name)
    if not perf.valid[sketch.frame]:
        raise InputFileError(performance_path or name,
                             f"frame {sketch.frame} has no face ({perf.untrusted_reason(sketch.frame)})")
    groups = groups or load_groups()
    sigma = sigma or SIGMA
    return map_sketch(perf.landmarks[sketch.frame], sketch, matcher=load_matcher(matcher, groups, sigma),
                      groups=groups, sigma=sigma, weight=WEIGHT if weight is None else weight,
                      performance_checksum=performance_checksum if performance_checksum is not None
                      else file_checksum(performance_path) if performance_path else "")


def load_sketch_edit(path: str | os.PathLike, *, performance_checksum: str | None = None,
                     groups: LandmarkGroups | None = None) -> SketchEdit:
    """Read a sketch-edit file (docs/formats.md) into a validated :class:`SketchEdit`.

    Parameters
    ----------
    path : path-like
    performance_checksum : str, optional
        The file must have been made for the Performance with this checksum.
    groups : LandmarkGroups, optional
        The landmark scheme the file is checked against (default the iBUG-68 groups).

    Returns
    -------
    SketchEdit
        Its matches carry no key points (the file does not store them).

    Raises
    ------
    InputFileError
        Not a sketch-edit file; ``landmarks`` / ``edited_landmarks`` not (n, 2) for the scheme's n
        landmarks, or not finite; ``edited`` not landmark indices; ``frame`` not a frame index; a group
        name the scheme lacks; made for another Performance.
    """
    from workbench.core.errors import InputFileError
    from workbench.sketch.mapping import StrokeMatch
    from workbench.sketch.strokes import parse_sketch

    groups = groups or load_groups()
    n = int(max(int(i.max()) for i in groups.indices)) + 1
    doc = read_format_json(path, EDIT_FORMAT, EDIT_VERSION, "sketch-edit file")
    try:
        L = np.asarray(doc["landmarks"], dtype=float)
        Lh = np.asarray(doc["edited_landmarks"], dtype=float)
        edited_ids = np.asarray(doc.get("edited", []), dtype=int).reshape(-1)
        frame, mapping = doc["frame"], list(doc.get("mapping", []))
        unknown = [m[k] for m in mapping for k in ("group", "runner_up")
                   if m.get(k) is not None and m[k] not in groups.names]
        if unknown:
            raise InputFileError(path, f"group {unknown[0]!r} is not one of the landmark scheme's "
                                       f"({', '.join(groups.names)})")
        matches = [StrokeMatch(None if m["group"] is None else groups.index(m["group"]), m.get("reason") or "",
                               float("inf") if m.get("distance") is None else float(m["distance"]),
                               float(m.get("probability", 0.0)),
                               None if m.get("runner_up") is None else groups.index(m["runner_up"]))
                   for m in mapping]
        weight = float(doc.get("weights", {}).get("shape", WEIGHT))
        sigma = float(doc.get("sigma", SIGMA))
    except (KeyError, TypeError, ValueError) as exc:
        raise InputFileError(path, f"not a complete sketch-edit file ({exc})") from None
    if L.shape != (n, 2) or Lh.shape != (n, 2):
        raise InputFileError(path, f"landmarks {L.shape} and edited_landmarks {Lh.shape} must be ({n}, 2)")
    if not (np.all(np.isfinite(L)) and np.all(np.isfinite(Lh))):
        raise InputFileError(path, "landmarks or edited_landmarks contain NaN or infinite values")
    if edited_ids.size and (edited_ids.min() < 0 or edited_ids.max() >= n):
        raise InputFileError(path, f"'edited' must be landmark indices 0-{n - 1}")
    if not isinstance(frame, int) or frame < 0:
        raise InputFileError(path, f"frame {frame!r} is not a frame index")
    if performance_checksum is not None:
        check_performance(doc, performance_checksum, path)
    sketch = parse_sketch(doc.get("strokes", {"version": 1, "frame": frame, "image_size": [1, 1]}), path)
    if len(matches) != len(sketch.strokes):
        raise InputFileError(path, f"{len(matches)} mapping entries for {len(sketch.strokes)} strokes")
    edited = np.zeros(n, bool)
    edited[edited_ids] = True
    return SketchEdit(frame=frame, sketch=sketch, matches=matches, landmarks=L, edited_landmarks=Lh, edited=edited,
                      sigma=sigma, weight=weight, matcher=str(doc.get("matcher", "")),
                      performance_checksum=str(doc.get("performance_checksum", "")), groups=groups)
