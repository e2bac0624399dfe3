"""Plugin discovery through entry points, lazy import and the protocol check."""

from __future__ import annotations

from importlib.metadata import EntryPoint

import numpy as np
import pytest

from conftest import IMAGE_0010
from workbench import plugins
from workbench.core.errors import WorkbenchError
from workbench.fitting.landmarks import LandmarkDetector

GROUP = "workbench.landmark_detectors"


class NotADetector:
    name = "broken"


def test_dlib_plugin_is_declared_and_loads():
    import cv2

    eps = plugins.available(GROUP)
    assert eps["dlib"].value == "workbench_plugins.dlib_landmarks:factory"
    det = plugins.load(GROUP, "dlib", LandmarkDetector)
    assert isinstance(det, LandmarkDetector) and det.name == "dlib"
    gray = cv2.cvtColor(cv2.imread(str(IMAGE_0010)), cv2.COLOR_BGR2GRAY)
    boxes = det.detect(gray)
    assert boxes.shape == (1, 4)
    pts = det.landmarks(gray, boxes[0])
    assert pts.shape == (68, 2) and np.all((pts >= 0) & (pts < gray.shape[::-1]))


def test_unknown_plugin_names_the_available_ones():
    with pytest.raises(WorkbenchError, match=r"no plugin 'nope' .*available: dlib"):
        plugins.load(GROUP, "nope")


def test_plugin_breaking_the_protocol_is_refused(monkeypatch):
    fake = EntryPoint(name="broken", value=f"{__name__}:NotADetector", group=GROUP)
    monkeypatch.setattr(plugins, "available", lambda group: {"broken": fake})
    with pytest.raises(WorkbenchError, match="does not implement LandmarkDetector"):
        plugins.load(GROUP, "broken", LandmarkDetector)

