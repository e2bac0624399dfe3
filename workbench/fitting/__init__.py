"""Model fitting (paper sec. 4): landmark tracking, identity, per-frame expression and pose.

:func:`fit_file` fits a video or photo end to end (decode, track the 68
landmarks with a detector plugin, fit) and returns a :class:`FitResult` whose
``performance`` is the :class:`Performance`: one identity, one camera, and
per-frame expression, pose and landmark confidence, saved as a versioned
``.npz`` file (:func:`load_performance`). The steps are public too: the
tracker (:func:`track_frames`, :class:`LandmarkTracker`), the fit of a
landmark track (:func:`fit_landmarks`, :class:`FrameFitter` for one frame at
a time) and its Levenberg-Marquardt solver (:func:`levenberg_marquardt`).
A landmark detector plugin implements :class:`LandmarkDetector`
(docs/plugins.md).
"""

from workbench.fitting.correspondences import load_landmark_offsets, offsets_file, save_landmark_offsets
from workbench.fitting.fit import (
    EXACT_LANDMARKS,
    FitOptions,
    FitResult,
    FrameFit,
    FrameFitter,
    fit_landmarks,
    identity_plausibility,
    is_plausible,
)
from workbench.fitting.confidence import landmark_confidence
from workbench.fitting.fit_video import as_detector, default_detector, find_faces, fit_file, summary
from workbench.fitting.performance import LOW_CONFIDENCE, Performance, check_match, load_performance
from workbench.fitting.solver import FitWeights, FrameState, LandmarkModel, levenberg_marquardt
from workbench.fitting.tracking import LandmarkTrack, LandmarkTracker, TrackResult, reference_shape, track_frames
from workbench.protocols import LandmarkDetector

__all__ = [
    "EXACT_LANDMARKS", "FitOptions", "FitResult", "FitWeights", "FrameFit", "FrameFitter", "FrameState",
    "LOW_CONFIDENCE", "LandmarkDetector", "LandmarkModel", "LandmarkTrack", "LandmarkTracker", "Performance",
    "TrackResult", "as_detector", "check_match", "default_detector", "find_faces", "fit_file", "fit_landmarks",
    "identity_plausibility", "is_plausible", "landmark_confidence", "levenberg_marquardt", "load_landmark_offsets",
    "load_performance", "offsets_file", "reference_shape", "save_landmark_offsets", "summary", "track_frames",
]
