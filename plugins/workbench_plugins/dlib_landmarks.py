"""Default landmark detector: dlib's HOG frontal face detector and 68-point shape predictor.

The predictor's weights come from the ``face_recognition_models`` package
(``shape_predictor_68_face_landmarks.dat``), installed from PyPI: nothing is
downloaded at run time.
"""

from __future__ import annotations

import numpy as np


class DlibLandmarkDetector:
    """:class:`workbench.fitting.landmarks.LandmarkDetector` backed by dlib.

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

    def detect(self, gray: np.ndarray) -> np.ndarray:
        rects = self._detector(gray, self.upsample)
        boxes = np.array([[r.left(), r.top(), r.right(), r.bottom()] for r in rects], dtype=np.float64)
        if boxes.size == 0:
            return np.zeros((0, 4))
        area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
        return boxes[np.argsort(-area)]

    def landmarks(self, gray: np.ndarray, box: np.ndarray) -> np.ndarray:
        l, t, r, b = (int(round(v)) for v in box)
        shape = self._predictor(gray, self._dlib.rectangle(l, t, r, b))
        return np.array([[p.x, p.y] for p in shape.parts()], dtype=np.float64)


def factory(**kwargs) -> DlibLandmarkDetector:
    """Entry point of the ``dlib`` landmark detector."""
    return DlibLandmarkDetector(**kwargs)
