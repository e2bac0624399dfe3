"""Default landmark detector: dlib's HOG frontal face detector and 68-point shape predictor.

The predictor's weights come from the ``face_recognition_models`` package
(``shape_predictor_68_face_landmarks.dat``), installed from PyPI: nothing is
downloaded at run time.
"""

from __future__ import annotations

import numpy as np


class DlibLandmarkDetector:
    """:class:`workbench.fitting.tracking.LandmarkDetector` backed by dlib.

    Parameters
    ----------
    predictor_path : str, optional
        A dlib 68-point shape-predictor file; defaults to the one in
        ``face_recognition_models``.
    upsample : int
        Times the detector upsamples the image (finds smaller faces, slower).
    """

    name = "dlib"

    def __init__(self, predictor_path: str | None = None, upsample: int = 0):
        import dlib

        if predictor_path is None:
            import face_recognition_models

            predictor_path = face_recognition_models.pose_predictor_model_location()
        self._detector = dlib.get_frontal_face_detector()
        self._predictor = dlib.shape_predictor(str(predictor_path))
        self.upsample = upsample
        self._dlib = dlib

    @staticmethod
    def _gray(image: np.ndarray) -> np.ndarray:
        import cv2

        return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)

    def detect(self, image: np.ndarray) -> np.ndarray:
        """Face boxes in a BGR or grey uint8 image, ``(n, 4)`` float, largest first."""
        rects = self._detector(self._gray(image), self.upsample)
        boxes = np.array([[r.left(), r.top(), r.right(), r.bottom()] for r in rects], dtype=np.float64)
        if boxes.size == 0:
            return np.zeros((0, 4))
        area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
        return boxes[np.argsort(-area)]

    def landmarks(self, image: np.ndarray, box: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        """68 points ``(68, 2)`` in ``box``; ``previous`` is not used (the predictor starts from the box)."""
        l, t, r, b = (int(round(v)) for v in box)
        # The predictor reads pixels near the box only: convert and pass just that region.
        m = max(r - l, b - t) // 2 + 2
        h, w = image.shape[:2]
        x0, y0 = max(l - m, 0), max(t - m, 0)
        x1, y1 = min(r + m, w), min(b + m, h)
        if x1 - x0 < 2 or y1 - y0 < 2:
            x0, y0, x1, y1 = 0, 0, w, h
        crop = np.ascontiguousarray(self._gray(image[y0:y1, x0:x1]))
        shape = self._predictor(crop, self._dlib.rectangle(l - x0, t - y0, r - x0, b - y0))
        return np.array([[p.x + x0, p.y + y0] for p in shape.parts()], dtype=np.float64)


def factory(**kwargs) -> DlibLandmarkDetector:
    """Entry point of the ``dlib`` landmark detector."""
    return DlibLandmarkDetector(**kwargs)
