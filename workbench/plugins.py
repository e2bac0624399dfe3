"""Plugin discovery through entry points, imported lazily, checked against a Protocol.

Groups (declared in ``setup.cfg`` under ``[options.entry_points]``):

``workbench.landmark_detectors``
    factories returning a :class:`workbench.fitting.landmarks.LandmarkDetector`.
``workbench.sketch_matchers``
    factories ``(groups, sigma)`` returning a :class:`workbench.sketch.mapping.StrokeMatcher`.
``workbench.warpers_2d``
    factories returning a :class:`workbench.render.pipeline.Warper2D` (``warp(frame,
    src_landmarks, dst_landmarks)``), the paper's 2D baseline.
``workbench.face_models``
    factories ``(directory=None)`` returning a :class:`workbench.model.sfm.FaceModel`;
    :func:`workbench.model.sfm.load_model` picks one by name (``$WORKBENCH_FACE_MODEL``,
    default ``sfm``).

A third party adds a plugin the same way, in its own package's metadata.
"""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Any

from workbench.core.errors import WorkbenchError

GROUPS = ("workbench.landmark_detectors", "workbench.sketch_matchers", "workbench.warpers_2d",
          "workbench.face_models")


def available(group: str) -> dict:
    """Entry points of ``group`` by name (nothing is imported)."""
    return {ep.name: ep for ep in entry_points(group=group)}


def load(group: str, name: str, protocol: type | None = None, **kwargs: Any) -> Any:
    """Import plugin ``name`` of ``group``, call its factory with ``kwargs``, check ``protocol``."""
    eps = available(group)
    if name not in eps:
        known = ", ".join(sorted(eps)) or "none installed"
        raise WorkbenchError(f"no plugin {name!r} in {group} (available: {known})")
    obj = eps[name].load()(**kwargs)
    if protocol is not None and not isinstance(obj, protocol):
        raise WorkbenchError(f"plugin {name!r} of {group} does not implement {protocol.__name__}")
    return obj
