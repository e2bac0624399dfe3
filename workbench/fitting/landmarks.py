"""68-point landmark tracking through a detector plugin.

The detector finds face boxes (slow: HOG over the whole frame); the shape
predictor places 68 points inside a box (fast). In a video the tracker starts
each frame's predictor from a box derived from the previous frame's
landmarks and runs the detector, on a downscaled frame, only when tracking is
lost: at the first frame, after a frame without a face, or when the tracked
shape stops looking like a face (:func:`shape_residual`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from workbench.model.landmarks import interocular


@runtime_checkable
class LandmarkDetector(Protocol):
    """What a landmark-detector plugin provides.

    Boxes are ``(left, top, right, bottom)`` float pixel coordinates.
    """

    name: str

    def detect(self, gray: np.ndarray) -> np.ndarray:
        """Face boxes in a grey ``(h, w) uint8`` image, ``(n, 4)`` float, largest first."""

    def landmarks(self, gray: np.ndarray, box: np.ndarray) -> np.ndarray:
        """68 iBUG points ``(68, 2)`` float (pixel centres at integers) inside ``box`` (4,)."""


def shape_residual(points: np.ndarray, reference: np.ndarray) -> float:
    """Similarity-Procrustes residual of ``points`` to ``reference`` over the inner 51 points.

    Parameters
    ----------
    points, reference : (68, 2) float

    Returns
    -------
    float
        RMS distance after the best similarity alignment, divided by the
        reference's outer-eye-corner distance.
    """
    a = points[17:] - points[17:].mean(0)
    b = reference[17:] - reference[17:].mean(0)
    # Complex-number least squares: b ~ s * a (rotation + scale).
    za, zb = a[:, 0] + 1j * a[:, 1], b[:, 0] + 1j * b[:, 1]
    s = np.vdot(za, zb) / max(np.vdot(za, za).real, 1e-12)
    res = np.abs(s * za - zb)
    return float(np.sqrt(np.mean(res**2)) / interocular(reference))


@dataclass
class TrackResult:
    """Landmarks of a frame. ``points`` (68, 2) float or None; ``reason`` when None."""

    points: np.ndarray | None
    detected: bool
    reason: str = ""


class LandmarkTracker:
    """Frame-to-frame landmark tracker.

    Parameters
    ----------
    detector : LandmarkDetector
    reference : (68, 2) float
        A plausible face shape (any scale) for the lost-track test.
    detect_size : int
        Frames are downscaled so that their longer side is at most this many
        pixels before the detector runs.
    max_residual : float
        :func:`shape_residual` above which the track is considered lost.
    verify_every : int
        Every this many tracked frames the detector confirms, on a small crop
        around the tracked face only (about 2 ms), that a face is still there.
    min_contrast : float
        The track is lost when the grey-level standard deviation inside the
        landmarks' box falls below this fraction of its value at the last
        detection (a covered lens, a blank or faded frame).
    """

    def __init__(self, detector: LandmarkDetector, reference: np.ndarray, *, detect_size: int = 640,
                 max_residual: float = 0.25, verify_every: int = 10,
                 min_contrast: float = 0.4):
        self.detector = detector
        self.reference = np.asarray(reference, dtype=np.float64)
        self.detect_size = detect_size
        self.max_residual = max_residual
        self.verify_every = verify_every
        self.min_contrast = min_contrast
        self._contrast = 0.0
        self._since_check = 0
        self.previous: np.ndarray | None = None
        self.box_from_points: np.ndarray | None = None  # (4,) relation learnt at a detection
        self.n_detections = 0

    @staticmethod
    def _points_box(p: np.ndarray) -> np.ndarray:
        lo, hi = p.min(0), p.max(0)
        return np.array([lo[0], lo[1], hi[0], hi[1]])

    def _box_from_previous(self) -> np.ndarray:
        pb = self._points_box(self.previous)
        w, h = pb[2] - pb[0], pb[3] - pb[1]
        rel = self.box_from_points
        return np.array([pb[0] + rel[0] * w, pb[1] + rel[1] * h, pb[2] + rel[2] * w, pb[3] + rel[3] * h])

    def _detect(self, gray: np.ndarray) -> np.ndarray | None:
        import cv2

        h, w = gray.shape
        scale = min(1.0, self.detect_size / max(h, w))
        small = cv2.resize(gray, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA) \
            if scale < 1.0 else gray
        boxes = self.detector.detect(small)
        self.n_detections += 1
        if len(boxes) == 0 and scale < 1.0:
            boxes = self.detector.detect(gray)
            scale = 1.0
        if len(boxes) == 0:
            return None
        return np.asarray(boxes[0], dtype=np.float64) / scale

    @staticmethod
    def _box_contrast(gray: np.ndarray, p: np.ndarray) -> float:
        """Grey-level standard deviation inside the landmarks' box (every 4th pixel)."""
        h, w = gray.shape
        x0, y0 = np.clip(np.floor(p.min(0)).astype(int), 0, [w - 1, h - 1])
        x1, y1 = np.clip(np.ceil(p.max(0)).astype(int) + 1, 1, [w, h])
        patch = gray[y0:y1:4, x0:x1:4]
        return float(patch.std()) if patch.size else 0.0

    def _plausible(self, p: np.ndarray, gray: np.ndarray, *, tracked: bool) -> bool:
        h, w = gray.shape
        if not np.all(np.isfinite(p)):
            return False
        inside = (p[:, 0] > -0.1 * w) & (p[:, 0] < 1.1 * w) & (p[:, 1] > -0.1 * h) & (p[:, 1] < 1.1 * h)
        if inside.mean() <= 0.8 or shape_residual(p, self.reference) >= self.max_residual:
            return False
        return not tracked or self._box_contrast(gray, p) >= self.min_contrast * self._contrast

    def update(self, gray: np.ndarray) -> TrackResult:
        """Landmarks of the next frame (grey ``(h, w) uint8``)."""
        if self.previous is not None:
            box = self._box_from_previous()
            p = self.detector.landmarks(gray, box)
            self._since_check += 1
            if self._plausible(p, gray, tracked=True) and (self._since_check < self.verify_every
                                                   or self._face_in_crop(gray, box)):
                self.previous = p
                return TrackResult(p, detected=False)
        box = self._detect(gray)
        if box is None:
            self.previous = None
            return TrackResult(None, False, "no face detected")
        p = self.detector.landmarks(gray, box)
        if not self._plausible(p, gray, tracked=False):
            self.previous = None
            return TrackResult(None, True, "detected face has an implausible landmark shape")
        pb = self._points_box(p)
        w, h = pb[2] - pb[0], pb[3] - pb[1]
        self.box_from_points = np.array([(box[0] - pb[0]) / w, (box[1] - pb[1]) / h,
                                         (box[2] - pb[2]) / w, (box[3] - pb[3]) / h])
        self.previous = p
        self._since_check = 0
        self._contrast = self._box_contrast(gray, p)
        return TrackResult(p, detected=True)

    def _face_in_crop(self, gray: np.ndarray, box: np.ndarray) -> bool:
        """Run the detector on a crop of 1.5x the box, scaled so the face is about 107 px."""
        import cv2

        self._since_check = 0
        size = 0.75 * max(box[2] - box[0], box[3] - box[1])
        cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
        h, w = gray.shape
        x0, y0 = int(max(cx - size, 0)), int(max(cy - size, 0))
        x1, y1 = int(min(cx + size, w)), int(min(cy + size, h))
        crop = gray[y0:y1, x0:x1]
        if crop.size == 0:
            return False
        scale = min(1.0, 160.0 / max(crop.shape))
        if scale < 1.0:
            crop = cv2.resize(crop, (round(crop.shape[1] * scale), round(crop.shape[0] * scale)),
                              interpolation=cv2.INTER_AREA)
        self.n_detections += 1
        return len(self.detector.detect(crop)) > 0


def reference_shape(model) -> np.ndarray:
    """(68, 2) frontal projection of the model's mean-face landmarks (jaw from the contour chains).

    Used as the face-likeness reference of :class:`LandmarkTracker`.
    """
    from workbench.core.camera import R_FRONTAL, project

    L = model.landmark_to_vertex.copy()
    # A plausible outline for the sliding jaw points: every other contour-chain vertex.
    L[0:8] = model.contour_right[1::2][:8]
    L[9:17] = model.contour_left[1::2][:8][::-1]
    L[60], L[64] = L[48], L[54]
    X = model.mean[L] @ R_FRONTAL.T + np.array([0.0, 0.0, 600.0])
    return project(X, 600.0, np.zeros(2))


@dataclass
class LandmarkTrack:
    """Landmarks of every frame of a source.

    Attributes
    ----------
    landmarks : (T, 68, 2) float
        NaN where invalid.
    valid : (T,) bool
    reasons : dict
        Frame index -> why it is invalid.
    n_detections : int
        Times the face detector ran.
    seconds : float
        Wall time of tracking (decoding excluded).
    """

    landmarks: np.ndarray
    valid: np.ndarray
    reasons: dict
    n_detections: int
    seconds: float


def track_frames(frames, n_frames: int, detector: LandmarkDetector, model, *, progress=None) -> LandmarkTrack:
    """Track landmarks through an iterable of ``(index, BGR frame)``.

    Parameters
    ----------
    frames : iterable of (int, (h, w, 3) uint8)
    n_frames : int
        Number of frames the iterable yields.
    detector : LandmarkDetector
    model : FaceModel
        For the reference face shape.
    progress : callable, optional
        Called once per frame.
    """
    import time

    import cv2

    tracker = LandmarkTracker(detector, reference_shape(model))
    L = np.full((n_frames, 68, 2), np.nan)
    valid = np.zeros(n_frames, bool)
    reasons = {}
    spent = 0.0
    for i, frame in frames:
        if frame is None:  # an undecodable frame (see FrameSource.frames_tolerant)
            reasons[int(i)] = "frame could not be decoded"
            tracker.previous = None
            if progress is not None:
                progress()
            continue
        t0 = time.perf_counter()
        gray = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        res = tracker.update(gray)
        spent += time.perf_counter() - t0
        if res.points is None:
            reasons[int(i)] = res.reason
        else:
            L[i], valid[i] = res.points, True
        if progress is not None:
            progress()
    return LandmarkTrack(L, valid, reasons, tracker.n_detections, spent)
