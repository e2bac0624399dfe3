"""Where a landmark detector's points sit on the face model: learnt 3D offsets, one file per detector.

A detector's "outer eye corner" is not exactly the SFM's outer-eye-corner vertex: each detector was
trained on its own annotation convention, and what it finds on a face differs from the vertex by a few
millimetres, differently for each landmark (docs/fitting.md, "The fit in 3D"). A fit that trusts the
vertices bends the face to reach the detector's points. Each fixed inner landmark therefore gets an
offset from its vertex, in the model frame (mm), so that it turns with the head;
:func:`workbench.evaluate.fit3d.learn_landmark_offsets` learns them from rendered videos whose truth is
known (``workbench bench fit --learn-offsets``).

A detector plugin ships its offsets as ``data/landmark_offsets_<name>.json`` in the package of its
entry point (group ``workbench.landmark_detectors``), so that they are found without loading the
detector. The file::

    {"format": "workbench.landmark_offsets", "version": 1, "detector": "dlib",
     "offsets_mm": [[dx, dy, dz], ... 68 rows ...], "learnt_on": {...}}

Jaw rows (the sliding contour points) and rows without a vertex are zero.
"""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import numpy as np

from workbench.core.errors import InputFileError
from workbench.core.io import atomic_path, read_format_json

FORMAT = "workbench.landmark_offsets"
VERSION = 1

#: The landmark detector used unless one is named (``workbench bench track`` measures why).
DEFAULT_DETECTOR = "dlib"

#: ``FitOptions.landmark_offsets`` value that means "the offsets shipped with the detector".
FROM_DETECTOR = "detector"


def save_landmark_offsets(path: str | os.PathLike, offsets: np.ndarray, detector: str, learnt_on: dict) -> None:
    """Write a detector's offsets (68, 3) mm, with where they were learnt (atomically)."""
    offsets = np.asarray(offsets, dtype=np.float64)
    if offsets.shape != (68, 3) or not np.all(np.isfinite(offsets)):
        raise ValueError(f"offsets must be a finite (68, 3) array, got {offsets.shape}")
    doc = {"format": FORMAT, "version": VERSION, "detector": detector,
           "offsets_mm": np.round(offsets, 4).tolist(), "learnt_on": learnt_on}
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(doc, indent=1))


def load_landmark_offsets(path: str | os.PathLike) -> tuple[np.ndarray, dict]:
    """A landmark-offsets file: ((68, 3) float mm, the document).

    Raises
    ------
    InputFileError
        Not such a file, or the offsets are not 68 finite 3-vectors.
    """
    doc = read_format_json(path, FORMAT, VERSION, "landmark-offsets file")
    try:
        offsets = np.asarray(doc["offsets_mm"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise InputFileError(path, "needs 'offsets_mm', 68 rows of [dx, dy, dz]") from None
    if offsets.shape != (68, 3) or not np.all(np.isfinite(offsets)):
        raise InputFileError(path, f"offsets_mm is {offsets.shape}, expected 68 finite rows of [dx, dy, dz]")
    return offsets, doc


def offsets_file(detector: str) -> Path | None:
    """Where the plugin of ``detector`` ships its offsets (``data/landmark_offsets_<name>.json`` beside
    its entry point's module), or None if it ships none or no such detector is installed."""
    from importlib import metadata, resources

    for ep in metadata.entry_points(group="workbench.landmark_detectors"):
        if ep.name == detector:
            package = ep.value.split(":")[0].rsplit(".", 1)[0]
            try:
                path = Path(str(resources.files(package) / "data" / f"landmark_offsets_{detector}.json"))
            except (ModuleNotFoundError, TypeError):
                return None
            return path if path.is_file() else None
    return None


@functools.lru_cache(maxsize=8)
def _detector_offsets(detector: str) -> np.ndarray | None:
    path = offsets_file(detector)
    if path is None:
        return None
    offsets, _ = load_landmark_offsets(path)
    offsets.setflags(write=False)
    return offsets


def resolve_offsets(offsets, detector: str | None) -> np.ndarray | None:
    """The (68, 3) offsets a fit uses: ``offsets`` itself, or for :data:`FROM_DETECTOR` those shipped
    with ``detector`` (default :data:`DEFAULT_DETECTOR`; None when it ships none: the landmarks are then
    taken to lie on their vertices)."""
    if isinstance(offsets, str):
        if offsets != FROM_DETECTOR:
            raise ValueError(f"landmark_offsets must be an array, None or {FROM_DETECTOR!r}, got {offsets!r}")
        return _detector_offsets(detector or DEFAULT_DETECTOR)
    return None if offsets is None else np.asarray(offsets, dtype=np.float64)
