"""68-point landmark tracking through a detector plugin.

The detector finds face boxes (slow: HOG over the whole frame); the shape
predictor places 68 points inside a box (fast). In a video the tracker starts
each frame's predictor from a box derived from the previous frame's
landmarks and runs the detector, on a downscaled frame, only when tracking is
lost: at the first frame, after a frame without a face, or when the tracked
shape stops looking like a face (:func:`~workbench.fitting.confidence.shape_residual`). How much each
frame's landmarks can be trusted is :mod:`workbench.fitting.confidence`.
"""

from __future__ import annotations

import inspect
import dataclasses
from dataclasses import dataclass

import numpy as np

from workbench.fitting.confidence import INNER, landmark_confidence, shape_residual
from workbench.model.landmarks import interocular, normalised_error
from workbench.protocols import LandmarkDetector  # noqa: F401  (its home before workbench.protocols)


#: Brows, eyes, nose, mouth: the parts whose image contrast :class:`LandmarkTracker` watches.
PARTS = (np.arange(17, 27), np.arange(36, 48), np.arange(27, 36), np.arange(48, 68))
#: Points that an expression hardly moves (eye corners, nose bridge and base): they place the box.
RIGID = np.array([36, 39, 42, 45, 27, 28, 29, 30, 31, 33, 35])


def inner_nme(a: np.ndarray, b: np.ndarray) -> float:
    """:func:`normalised_error` of two (68, 2) shapes over the inner points 17-67 (``b`` the reference)."""
    return float(normalised_error(a, b, INNER))


def _face_frame(p: np.ndarray) -> tuple[complex, complex]:
    """Similarity frame of a shape from its rigid points: origin and (scale x rotation) as complex numbers."""
    z = p[RIGID, 0] + 1j * p[RIGID, 1]
    eyes = (z[2] + z[3] - z[0] - z[1]) / 2  # right eye's corners to the left eye's
    return z.mean(), eyes


@dataclass
class TrackResult:
    """Landmarks of a frame.

    Attributes
    ----------
    points : (68, 2) float or None
    detected : bool
        The detector ran on the whole frame (start, or the track was lost).
    reason : str
        Why ``points`` is None.
    checked : bool
        A fresh detection on a crop checked this frame.
    agreement : float
        Inner NME between the tracked shape and the shape the predictor
        gives from the fresh box; NaN where no check ran, or where the fresh
        box matched the tracked one (within ``same_box``: the predictor would
        give the same shape, so it is not run again).
    reanchored : bool
        The check disagreed and the fresh shape replaced the tracked one.
    support : float
        Image support: the smallest ratio of a part's contrast (brows, eyes,
        nose, mouth) to its value when the track was last confirmed.
    """

    points: np.ndarray | None
    detected: bool
    reason: str = ""
    checked: bool = False
    agreement: float = float("nan")
    reanchored: bool = False
    support: float = float("nan")


class LandmarkTracker:
    """Frame-to-frame landmark tracker that re-anchors on a fresh detection whenever the two disagree.

    Each frame's box comes from the previous frame's *rigid* points (eye
    corners, nose) through the similarity learnt at the last detection, so a
    mouth that opens or a jaw point that slips cannot move the next box: the
    error of one frame does not feed the next. Every ``verify_every`` frames
    (and on the frame after a large jump) the detector runs on a small crop
    around the face and the predictor runs again from its box; when that
    fresh shape differs from the tracked one by more than ``reanchor_nme``
    the fresh one wins and the box relation is learnt anew.

    Parameters
    ----------
    detector : LandmarkDetector
    reference : (68, 2) float
        A plausible face shape (any scale) for the lost-track test.
    detect_size : int
        Frames are downscaled so that their longer side is at most this many
        pixels before the detector runs on the whole frame.
    max_residual : float
        :func:`shape_residual` above which the track is considered lost.
    verify_every : int
        Frames between checks against a fresh detection on a crop.
    reanchor_nme : float
        Inner NME between tracked and fresh shapes above which the tracker
        re-anchors; after a re-anchor the next frame is checked too.
    jump_nme : float
        Inner NME between consecutive tracked shapes that calls for a check.
    same_box : float
        A fresh box within this fraction of the box size (every side) of
        the tracked box confirms the track without a second predictor run
        (dlib's HOG boxes jitter by about 6 % between frames of a still face).
    crop_size : int
        The check's crop (1.5x the box) is scaled so that its longer side is this many pixels.
    min_contrast : float
        The track is lost when the grey-level standard deviation inside the
        landmarks' box falls below this fraction of its value at the last
        detection (a covered lens, a blank or faded frame).
    face : {"largest", "center"} or int
        Which face to follow when a frame has several (:meth:`_choose`).
    enlarge_small : bool
        Where a frame no larger than ``detect_size`` shows no face, look again at twice its size: a
        photo's small faces (dlib's HOG detector finds faces from about 80 px). For a single image; a
        video's frames without a face would each pay four times the detection.
    """

    def __init__(self, detector: LandmarkDetector, reference: np.ndarray, *, detect_size: int = 640,
                 max_residual: float = 0.25, verify_every: int = 6, reanchor_nme: float = 0.03,
                 jump_nme: float = 0.05, same_box: float = 0.08, crop_size: int = 140,
                 min_contrast: float = 0.4, face="largest", enlarge_small: bool = False):
        self.detector = detector
        self.enlarge_small = enlarge_small
        self.reference = np.asarray(reference, dtype=np.float64)
        self.detect_size = detect_size
        self.max_residual = max_residual
        self.verify_every = verify_every
        self.reanchor_nme = reanchor_nme
        self.crop_size = crop_size
        self.jump_nme = jump_nme
        self.same_box = same_box
        self._alert = False
        self.min_contrast = min_contrast
        self._contrast = 0.0
        self._parts_ref = None
        self._since_check = 0
        self.previous: np.ndarray | None = None
        self._relation: tuple | None = None  # box centre and half-size in the face frame
        self.n_detections = 0
        self.n_reanchors = 0
        self.face = face
        #: Faces in the first frame with one, and the chosen one's place from the left (1-based).
        self.faces_found: int | None = None
        self.face_rank: int | None = None
        self._last_centre: np.ndarray | None = None
        # Plugins written for the two-argument protocol (image, box) keep working.
        try:
            self._takes_previous = len(inspect.signature(detector.landmarks).parameters) >= 3
        except (TypeError, ValueError):
            self._takes_previous = False

    def _landmarks(self, image: np.ndarray, box: np.ndarray) -> np.ndarray:
        """The detector's landmarks in ``box``, given the last frame's when the plugin takes them."""
        if self._takes_previous:
            return self.detector.landmarks(image, box, self.previous)
        return self.detector.landmarks(image, box)

    def reset(self) -> None:
        """Forget the track (a cut, an undecodable frame): the next frame starts from a detection."""
        self.previous = None

    def _learn(self, box: np.ndarray, p: np.ndarray) -> None:
        self._last_centre = p[RIGID].mean(0)
        o, a = _face_frame(p)
        c = complex((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)
        self._relation = ((c - o) / a, (box[2] - box[0]) / 2 / abs(a), (box[3] - box[1]) / 2 / abs(a))

    def _box_from_previous(self) -> np.ndarray:
        o, a = _face_frame(self.previous)
        zc, hw, hh = self._relation
        c = o + a * zc
        return np.array([c.real - hw * abs(a), c.imag - hh * abs(a), c.real + hw * abs(a), c.imag + hh * abs(a)])

    def faces(self, image: np.ndarray) -> np.ndarray:
        """Every face the detector finds on the whole frame: ``(n, 4)`` boxes ``[x0, y0, x1, y1]`` in
        frame pixels, left to right (so ``face=k`` follows ``boxes[k - 1]``); ``(0, 4)`` for none.

        The frame is downscaled to ``detect_size`` first; only when that finds nothing is the
        full-size frame tried (a small face in a large frame), and with ``enlarge_small`` a small frame
        at twice its size.
        """
        import cv2

        h, w = image.shape[:2]
        scale = min(1.0, self.detect_size / max(h, w))
        small = cv2.resize(image, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA) \
            if scale < 1.0 else image
        boxes = self.detector.detect(small)
        self.n_detections += 1
        if len(boxes) == 0 and scale < 1.0:
            boxes = self.detector.detect(image)
            scale = 1.0
        elif len(boxes) == 0 and self.enlarge_small:
            scale = 2.0
            boxes = self.detector.detect(cv2.resize(image, (2 * w, 2 * h), interpolation=cv2.INTER_LINEAR))
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4) / scale
        return boxes[np.argsort((boxes[:, 0] + boxes[:, 2]) / 2, kind="stable")]

    def _detect(self, image: np.ndarray) -> np.ndarray | None:
        boxes = self.faces(image)
        return self._choose(boxes, image.shape) if len(boxes) else None

    def _choose(self, boxes: np.ndarray, shape: tuple) -> np.ndarray:
        """The face to track among ``boxes`` (n, 4), left to right (:meth:`faces`).

        Once a face has been tracked, the box nearest its last position (the same person, after a
        cut or a lost track). Before that, by :attr:`face`: ``"largest"``, ``"center"`` (nearest the
        frame's centre) or ``k`` (the k-th face from the left, counting from 1).
        """
        centres = (boxes[:, :2] + boxes[:, 2:]) / 2
        if self._last_centre is not None:
            k = int(np.argmin(np.linalg.norm(centres - self._last_centre, axis=1)))
        elif self.face == "largest":
            k = int(np.argmax((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])))
        elif self.face == "center":
            k = int(np.argmin(np.linalg.norm(centres - np.array([shape[1], shape[0]]) / 2, axis=1)))
        else:
            n = int(self.face)
            if not 1 <= n <= len(boxes):
                from workbench.core.errors import WorkbenchError

                raise WorkbenchError(f"--face {n}: {len(boxes)} faces were found in the first frame with a face "
                                     f"(count from 1, left to right)")
            k = n - 1
        if self.faces_found is None:
            self.faces_found = len(boxes)
            self.face_rank = k + 1
        return boxes[k]

    def _detect_in_crop(self, image: np.ndarray, box: np.ndarray) -> np.ndarray | None:
        """The detector on a crop of 1.5x ``box``, scaled to ``crop_size``: the box nearest ``box``, or None."""
        import cv2

        size = 0.75 * max(box[2] - box[0], box[3] - box[1])
        cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
        h, w = image.shape[:2]
        x0, y0 = int(max(cx - size, 0)), int(max(cy - size, 0))
        x1, y1 = int(min(cx + size, w)), int(min(cy + size, h))
        if min(x1 - x0, y1 - y0) < 8:
            return None
        # Decimate by an integer step first (cheap), then resize the small crop with area averaging.
        step = max(1, int(max(x1 - x0, y1 - y0) / self.crop_size))
        crop = np.ascontiguousarray(image[y0:y1:step, x0:x1:step])
        scale = min(1.0, self.crop_size / max(crop.shape[:2]))
        if scale < 1.0:
            crop = cv2.resize(crop, (round(crop.shape[1] * scale), round(crop.shape[0] * scale)),
                              interpolation=cv2.INTER_AREA)
        scale /= step
        self.n_detections += 1
        boxes = np.asarray(self.detector.detect(crop), dtype=np.float64)
        if len(boxes) == 0:
            return None
        boxes = boxes / scale + np.array([x0, y0, x0, y0])
        centres = (boxes[:, :2] + boxes[:, 2:]) / 2
        return boxes[np.argmin(np.linalg.norm(centres - [cx, cy], axis=1))]

    @staticmethod
    def _contrasts(image: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Grey-level standard deviation in the landmarks' box and around each of :data:`PARTS`, (5,).

        One grey copy of the face at about 48 px across serves all five (the parts' boxes grow by 0.15
        eye distances): a few hundred pixels, whatever the frame's size.
        """
        import cv2

        h, w = image.shape[:2]
        m = 0.15 * float(interocular(p))
        lo = np.clip(np.floor(p.min(0) - m).astype(int), 0, [w - 1, h - 1])
        hi = np.clip(np.ceil(p.max(0) + m).astype(int) + 1, lo + 1, [w, h])
        step = max(1, int((hi[0] - lo[0]) // 48))
        patch = np.ascontiguousarray(image[lo[1]:hi[1]:step, lo[0]:hi[0]:step])
        if patch.ndim == 3:
            patch = cv2.cvtColor(patch, cv2.COLOR_BGR2GRAY)
        q = (p - lo) / step
        out = np.zeros(1 + len(PARTS))
        for k, (a, b) in enumerate([(q.min(0), q.max(0))] + [(q[g].min(0) - m / step, q[g].max(0) + m / step)
                                                             for g in PARTS]):
            (x0, y0), (x1, y1) = np.floor(np.maximum(a, 0)).astype(int), np.ceil(b).astype(int) + 1
            region = patch[y0:y1, x0:x1]
            out[k] = float(cv2.meanStdDev(region)[1][0, 0]) if region.size else 0.0
        return out

    def _support(self, contrasts: np.ndarray, *, anchor: bool) -> float:
        """The smallest ratio of a part's contrast to its reference (1 = as textured as when last confirmed).

        A hand or an object over the mouth leaves a shape the predictor still draws there, but the
        pixels under it go flat. ``anchor``: this shape was just confirmed, so it updates the reference.
        """
        c = contrasts[1:]
        if self._parts_ref is None:
            self._parts_ref = c
        elif anchor:
            self._parts_ref = 0.5 * (self._parts_ref + c)
        return float(np.min(c / np.maximum(self._parts_ref, 1e-6)))

    def _plausible(self, p: np.ndarray, image: np.ndarray, *, tracked: bool) -> np.ndarray | None:
        """:meth:`_contrasts` of a shape that looks like a face where it is, else None."""
        h, w = image.shape[:2]
        if not np.all(np.isfinite(p)):
            return None
        inside = (p[:, 0] > -0.1 * w) & (p[:, 0] < 1.1 * w) & (p[:, 1] > -0.1 * h) & (p[:, 1] < 1.1 * h)
        if inside.mean() <= 0.8 or shape_residual(p, self.reference) >= self.max_residual:
            return None
        c = self._contrasts(image, p)
        return None if tracked and c[0] < self.min_contrast * self._contrast else c

    def update(self, image: np.ndarray) -> TrackResult:
        """Landmarks of the next frame (``(h, w, 3)`` BGR or ``(h, w)`` grey uint8)."""
        if self.previous is not None:
            box = self._box_from_previous()
            p = self._landmarks(image, box)
            self._since_check += 1
            contrasts = self._plausible(p, image, tracked=True)
            if contrasts is not None:
                # Check again at once after a disagreement or a large jump: drift comes in runs.
                due = self._alert or self._since_check >= self.verify_every \
                    or inner_nme(p, self.previous) > self.jump_nme
                if not due:
                    self.previous = p
                    return TrackResult(p, detected=False, support=self._support(contrasts, anchor=False))
                checked = self._check(image, box, p, contrasts)
                if checked is not None:
                    return checked
        return self._start(image)

    def _check(self, image: np.ndarray, box: np.ndarray, p: np.ndarray, contrasts: np.ndarray
               ) -> TrackResult | None:
        """Compare the tracked shape ``p`` with a fresh detection on a crop; None when no face is there."""
        self._since_check = 0
        fresh_box = self._detect_in_crop(image, box)
        if fresh_box is None:
            return None
        # A fresh box that matches the tracked one gives the same shape: skip the second predictor run.
        offset = np.abs(fresh_box - box).max() / max(box[2] - box[0], box[3] - box[1])
        if offset < self.same_box:
            self._alert = False
            self.previous = p
            return TrackResult(p, detected=False, checked=True, support=self._support(contrasts, anchor=True))
        q = self._landmarks(image, fresh_box)
        fresh_contrasts = self._plausible(q, image, tracked=True)
        if fresh_contrasts is None:
            return None
        agreement = inner_nme(p, q)
        self._learn(fresh_box, q)
        reanchor = agreement > self.reanchor_nme
        self._alert = reanchor
        if reanchor:
            self.n_reanchors += 1
            p, contrasts = q, fresh_contrasts
        self.previous = p
        return TrackResult(p, detected=False, checked=True, agreement=agreement, reanchored=reanchor,
                           support=self._support(contrasts, anchor=True))

    def _start(self, image: np.ndarray) -> TrackResult:
        """Detect on the whole frame and start a new track."""
        self._since_check = 0
        box = self._detect(image)
        if box is None:
            self.previous = None
            return TrackResult(None, False, "no face detected")
        p = self.detector.landmarks(image, box)
        contrasts = self._plausible(p, image, tracked=False)
        if contrasts is None:
            self.previous = None
            return TrackResult(None, True, "detected face has an implausible landmark shape")
        self._learn(box, p)
        self.previous = p
        self._contrast = contrasts[0]
        self._parts_ref = None
        return TrackResult(p, detected=True, checked=True, agreement=0.0, support=self._support(contrasts, anchor=True))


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
class Companion:
    """The landmark track of a second detector over the same frames as a :class:`LandmarkTrack`
    (:attr:`workbench.fitting.fit.FitOptions.identity_companion`).

    Attributes
    ----------
    landmarks : (T, 68, 2) float
        NaN where it is not used.
    valid : (T,) bool
        Where it found the face and agrees with the first detector (:data:`COMPANION_AGREEMENT_NME`).
    detector : str
        The plugin's name (its shipped offsets are used).
    seconds : float
        Wall time of its tracking (decoding excluded: it shares the first detector's frames).
    """

    landmarks: np.ndarray
    valid: np.ndarray
    detector: str
    seconds: float = 0.0

    def rows(self, a: int, b: int) -> "Companion":
        """Frames ``a <= t < b``, re-indexed from 0."""
        return dataclasses.replace(self, landmarks=self.landmarks[a:b], valid=self.valid[a:b])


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
        Times the face detector ran (whole frames and crops).
    seconds : float
        Wall time of tracking (decoding excluded).
    checked : (T,) bool
        Frames a fresh detection checked.
    agreement : (T,) float
        What each check measured (:class:`TrackResult`), else NaN.
    reanchored : (T,) bool
        Frames where the tracker took the fresh shape.
    confidence : (T,) float
        :func:`landmark_confidence` in [0, 1]; 0 where invalid.
    detector_name : str
    support : (T,) float
        Image support of each frame (:class:`TrackResult`); NaN where invalid.
    faces_found, face_rank : int or None
        Faces in the first frame with one, and the followed face's place from the left (1-based).
    companion : Companion or None
        A second detector's track of the same frames, for the identity
        (:attr:`workbench.fitting.fit.FitOptions.identity_companion`).
    """

    landmarks: np.ndarray
    valid: np.ndarray
    reasons: dict
    n_detections: int
    seconds: float
    checked: np.ndarray | None = None
    agreement: np.ndarray | None = None
    reanchored: np.ndarray | None = None
    confidence: np.ndarray | None = None
    detector_name: str = ""
    support: np.ndarray | None = None
    faces_found: int | None = None
    face_rank: int | None = None
    companion: Companion | None = None

    @property
    def n_reanchors(self) -> int:
        return int(self.reanchored.sum()) if self.reanchored is not None else 0

    _ARRAYS = ("landmarks", "valid", "checked", "agreement", "reanchored", "confidence", "support")

    def head(self, n: int) -> "LandmarkTrack":
        """The track of the first ``n`` frames (a video cut short keeps the frames it has)."""
        return self.rows(0, n)

    def rows(self, a: int, b: int) -> "LandmarkTrack":
        """The track of frames ``a <= t < b``, re-indexed from 0 (a chunk less its warm-up frames)."""
        cut = {f: (None if getattr(self, f) is None else getattr(self, f)[a:b]) for f in self._ARRAYS}
        return dataclasses.replace(self, reasons={k - a: v for k, v in self.reasons.items() if a <= k < b},
                                   companion=None if self.companion is None else self.companion.rows(a, b), **cut)

    def stats(self) -> dict:
        """What a Performance's meta records of the track (:func:`~workbench.fitting.fit_video.track_meta`):
        ``reasons`` (by frame, as strings), ``detections``, ``reanchors``, ``faces_found``, ``face``."""
        return {"reasons": {str(k): v for k, v in self.reasons.items()}, "detections": int(self.n_detections),
                "reanchors": self.n_reanchors, "faces_found": self.faces_found, "face": self.face_rank}

    @staticmethod
    def join_stats(stats: list, lengths: list) -> dict:
        """The :meth:`stats` of consecutive chunks' tracks (of ``lengths`` frames) as one track's: counts
        added, reasons renumbered, the first chunk's face choice."""
        offsets = np.cumsum([0] + list(lengths))
        return dict(stats[0], reasons={str(int(k) + int(o)): v for st, o in zip(stats, offsets)
                                       for k, v in st["reasons"].items()},
                    detections=sum(st["detections"] for st in stats), reanchors=sum(st["reanchors"] for st in stats))


#: A companion's points further than this from the first detector's (inner NME) are of another face, or
#: lost: that frame does not join the identity fit. On the renders of docs/fitting.md the two detectors
#: differ by a median of 0.03 and at most 0.17, at the largest head turns; another face is a whole face away.
COMPANION_AGREEMENT_NME = 0.25


class _Recorder:
    """One tracker's results over the frames of :func:`track_frames`, frame by frame."""

    def __init__(self, tracker: LandmarkTracker, n_frames: int):
        self.tracker, self.spent, self.reasons = tracker, 0.0, {}
        self.L = np.full((n_frames, 68, 2), np.nan)
        self.valid, self.checked, self.reanchored = (np.zeros(n_frames, bool) for _ in range(3))
        self.agreement, self.support = np.full(n_frames, np.nan), np.full(n_frames, np.nan)

    def add(self, i: int, frame) -> None:
        import time

        if frame is None:  # an undecodable frame (see FrameSource.frames_tolerant)
            self.reasons[int(i)] = "frame could not be decoded"
            self.tracker.reset()
            return
        t0 = time.perf_counter()
        res = self.tracker.update(frame)
        self.spent += time.perf_counter() - t0
        if res.points is None:
            self.reasons[int(i)] = res.reason
        else:
            self.L[i], self.valid[i] = res.points, True
            self.agreement[i], self.checked[i], self.reanchored[i] = res.agreement, res.checked, res.reanchored
            self.support[i] = res.support

    def track(self) -> LandmarkTrack:
        t = self.tracker
        conf = landmark_confidence(self.L, self.valid, t.reference, self.support)
        return LandmarkTrack(self.L, self.valid, self.reasons, t.n_detections, self.spent, self.checked,
                             self.agreement, self.reanchored, conf,
                             getattr(t.detector, "name", type(t.detector).__name__), self.support, t.faces_found,
                             t.face_rank)


def track_frames(frames, n_frames: int, detector: LandmarkDetector, model, *, progress=None,
                 tracker: LandmarkTracker | None = None, face="largest",
                 companion: LandmarkDetector | None = None) -> LandmarkTrack:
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
    tracker : LandmarkTracker, optional
        A configured tracker (default: :class:`LandmarkTracker` with its defaults and ``face``).
    face : {"largest", "center"} or int
        Which face to follow where there are several (:class:`LandmarkTracker`).
    companion : LandmarkDetector, optional
        A second detector, tracked on the same decoded frames by a tracker of its own (with the defaults
        and ``face``): the track's :attr:`~LandmarkTrack.companion`, for the identity
        (:attr:`workbench.fitting.fit.FitOptions.identity_companion`). A frame where the two detectors
        disagree by more than :data:`COMPANION_AGREEMENT_NME` is left out of it: the second follows
        another face there, or lost it.
    """
    def tracker_of(d):
        return LandmarkTracker(d, reference_shape(model), face=face, enlarge_small=n_frames == 1)

    recorders = [_Recorder(tracker or tracker_of(detector), n_frames)]
    if companion is not None:
        recorders.append(_Recorder(tracker_of(companion), n_frames))
    for i, frame in frames:
        for r in recorders:
            r.add(i, frame)
        if progress is not None:
            progress()
    track = recorders[0].track()
    if companion is not None:
        second = recorders[1].track()
        both = second.valid & track.valid
        if both.any():
            agree = normalised_error(second.landmarks[both], track.landmarks[both], model.inner_landmarks)
            both[np.flatnonzero(both)[agree > COMPANION_AGREEMENT_NME]] = False
        track.companion = Companion(np.where(both[:, None, None], second.landmarks, np.nan), both,
                                    second.detector_name, second.seconds)
    return track
