"""Landmark detector built on MediaPipe's face detector and 468-point face mesh (TFLite, LiteRT).

Two networks, as in MediaPipe's face-mesh graph:

1. BlazeFace (full range): a 192x192 letterboxed RGB image in [-1, 1] gives
   2304 anchors, each with a score, a box and six keypoints (eyes, nose,
   mouth, ears). The best anchor and those overlapping it are averaged,
   weighted by score (MediaPipe's "weighted" non-maximum suppression).
2. The face mesh: a 192x192 crop in [0, 1], rotated so that the eyes are
   level, 1.5x the face box, gives 468 points (x, y in crop pixels, z) and a
   face-presence logit.

The 468 points are mapped to the 68 iBUG points by a fixed linear map
(``data/mediapipe_to_ibug68.json``, derived by
:mod:`workbench_plugins.mediapipe_mapping`; docs/fitting.md says how), so
everything downstream sees the same 68 landmarks as with dlib, and through
the model's ``ibug_to_sfm`` table the same SFM vertices.

The weights are installed by ``workbench models fetch mediapipe``
(:mod:`workbench_plugins.mediapipe_weights`); nothing is downloaded here.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

DETECT_SIZE = 192
MESH_SIZE = 192
ROI_SCALE = 1.5
MIN_SCORE = 0.5
NMS_IOU = 0.3
MAPPING_FILE = Path(__file__).with_name("data") / "mediapipe_to_ibug68.json"


def load_mapping(path: str | Path = MAPPING_FILE) -> np.ndarray:
    """(68, 468) float: each iBUG point as a weighted sum of mesh points (rows sum to 1)."""
    doc = json.loads(Path(path).read_text())
    W = np.zeros((68, 468))
    for i, entry in enumerate(doc["points"]):
        W[i, entry["vertices"]] = entry["weights"]
    return W


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-np.clip(x, -80.0, 80.0)))


def _affine(center, size, angle, out):
    """2x3 map from crop pixels (out x out) to image pixels: a square of ``size`` px turned by ``angle``."""
    c, s = np.cos(angle), np.sin(angle)
    k = size / out
    A = np.array([[c * k, -s * k], [s * k, c * k]])
    t = np.asarray(center) - A @ np.array([out / 2.0, out / 2.0])
    return np.hstack([A, t[:, None]])


class MediaPipeLandmarkDetector:
    """:class:`workbench.fitting.tracking.LandmarkDetector` backed by MediaPipe's TFLite models.

    Parameters
    ----------
    weights : path-like, optional
        Folder of the model files (default: where ``workbench models fetch mediapipe`` puts them).
    threads : int
        LiteRT interpreter threads.
    """

    name = "mediapipe"

    def __init__(self, weights=None, threads: int = 1):
        from ai_edge_litert.interpreter import Interpreter

        from workbench_plugins.mediapipe_weights import model_paths

        paths = model_paths(weights)
        self._det = Interpreter(model_path=str(paths["face_detection_full_range.tflite"]), num_threads=threads)
        self._mesh = Interpreter(model_path=str(paths["face_landmark.tflite"]), num_threads=threads)
        for it in (self._det, self._mesh):
            it.allocate_tensors()
        self._det_in = self._det.get_input_details()[0]["index"]
        outs = {d["name"]: d["index"] for d in self._det.get_output_details()}
        self._det_box = next(v for k, v in outs.items() if "regressor" in k)
        self._det_score = next(v for k, v in outs.items() if "classifier" in k)
        self._mesh_in = self._mesh.get_input_details()[0]["index"]
        mouts = sorted(self._mesh.get_output_details(), key=lambda d: -int(np.prod(d["shape"])))
        self._mesh_pts, self._mesh_flag = mouts[0]["index"], mouts[1]["index"]
        g = (np.arange(48) + 0.5) / 48
        self._anchors = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)  # (2304, 2), x then y, row-major
        self.mapping = load_mapping()
        #: Face-presence probability of the last :meth:`mesh` call.
        self.last_presence = float("nan")

    @staticmethod
    def _rgb(image: np.ndarray) -> np.ndarray:
        import cv2

        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB if image.ndim == 2 else cv2.COLOR_BGR2RGB)

    def detect_keypoints(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Faces in a BGR ``(h, w, 3)`` or grey ``(h, w)`` uint8 image.

        Returns
        -------
        boxes : (n, 4) float
            (left, top, right, bottom) pixels, best first.
        keypoints : (n, 6, 2) float
            Right eye, left eye, nose tip, mouth, right ear, left ear (subject's sides), pixels.
        scores : (n,) float
        """
        import cv2

        h, w = image.shape[:2]
        k = DETECT_SIZE / max(h, w)
        nw, nh = max(1, round(w * k)), max(1, round(h * k))
        small = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA)
        # Letterbox: the image centred on a black square (as MediaPipe pads it).
        px, py = (DETECT_SIZE - nw) // 2, (DETECT_SIZE - nh) // 2
        crop = self._rgb(cv2.copyMakeBorder(small, py, DETECT_SIZE - nh - py, px, DETECT_SIZE - nw - px,
                                            cv2.BORDER_CONSTANT, value=0))
        # Network coordinates (pixel j spans [j, j+1]) -> image pixels (centres at integers).
        M = np.array([[w / nw, 0.0, -px * w / nw - 0.5], [0.0, h / nh, -py * h / nh - 0.5]])
        x = (crop.astype(np.float32) / 127.5 - 1.0)[None]
        self._det.set_tensor(self._det_in, x)
        self._det.invoke()
        raw = self._det.get_tensor(self._det_box)[0].reshape(-1, 8, 2) / DETECT_SIZE
        score = _sigmoid(self._det.get_tensor(self._det_score)[0, :, 0])
        centre = raw[:, 0] + self._anchors
        half = raw[:, 1] / 2
        kps = raw[:, 2:] + self._anchors[:, None]
        boxes = np.hstack([centre - half, centre + half])
        order = [i for i in np.argsort(-score) if score[i] > MIN_SCORE and np.all(half[i] > 0)]
        out_b, out_k, out_s = [], [], []
        while order:
            best = order[0]
            iou = _iou(boxes[best], boxes[order])
            group = [order[j] for j in np.flatnonzero(iou > NMS_IOU)]
            wgt = score[group] / score[group].sum()
            out_b.append(wgt @ boxes[group])
            out_k.append(np.tensordot(wgt, kps[group], 1))
            out_s.append(score[best])
            order = [order[j] for j in np.flatnonzero(iou <= NMS_IOU)]
        if not out_b:
            return np.zeros((0, 4)), np.zeros((0, 6, 2)), np.zeros(0)
        to_img = lambda p: (p * DETECT_SIZE) @ M[:, :2].T + M[:, 2]  # noqa: E731
        b = to_img(np.asarray(out_b).reshape(-1, 2, 2)).reshape(-1, 4)
        k = to_img(np.asarray(out_k))
        return b, k, np.asarray(out_s)

    def detect(self, image: np.ndarray) -> np.ndarray:
        """Face boxes ``(n, 4)`` float, most confident first (see :meth:`detect_keypoints`)."""
        return self.detect_keypoints(image)[0]

    def mesh(self, image: np.ndarray, center, size: float, angle: float) -> np.ndarray:
        """The 468 mesh points ``(468, 3)`` (x, y image pixels; z in crop pixels) of a square crop.

        Parameters
        ----------
        image : (h, w, 3) BGR or (h, w) grey uint8
        center : (2,) float
            Crop centre, pixels.
        size : float
            Crop side, pixels (MediaPipe: 1.5x the face).
        angle : float
            Radians: the crop's x axis points along ``(cos, sin)`` in the image (the eye line).
        """
        import cv2

        M = _affine(center, size, angle, MESH_SIZE)
        # Crop first, then convert: only 192x192 pixels change colour space.
        crop = self._rgb(cv2.warpAffine(image, M, (MESH_SIZE, MESH_SIZE),
                                        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                        borderMode=cv2.BORDER_REPLICATE))
        self._mesh.set_tensor(self._mesh_in, (crop.astype(np.float32) / 255.0)[None])
        self._mesh.invoke()
        raw = self._mesh.get_tensor(self._mesh_pts).reshape(468, 3)
        self.last_presence = float(_sigmoid(self._mesh.get_tensor(self._mesh_flag).ravel()[-1]))
        out = raw.astype(np.float64).copy()
        # The network reads crop pixel j as the span [j, j+1]; warpAffine sampled it at M @ j.
        out[:, :2] = (raw[:, :2] - 0.5) @ M[:, :2].T + M[:, 2]
        return out

    def mesh_in_box(self, image: np.ndarray, box: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        """The 468 mesh points ``(468, 3)`` of the face in ``box`` (see :meth:`mesh`).

        The crop is 1.5x the box, turned so that the eyes are level: by the
        eye line of ``previous`` (the last frame's 68 iBUG points) when given,
        else by a first upright pass (mesh points 33 and 263, the outer eye
        corners, as MediaPipe does).
        """
        box = np.asarray(box, dtype=np.float64)
        center = (box[:2] + box[2:]) / 2
        size = ROI_SCALE * float(max(box[2] - box[0], box[3] - box[1]))
        if previous is not None and np.all(np.isfinite(previous)):
            angle = _eye_angle(previous[42:48].mean(0) - previous[36:42].mean(0))
        else:
            first = self.mesh(image, center, size, 0.0)
            angle = _eye_angle(first[263, :2] - first[33, :2])
        return self.mesh(image, center, size, angle)

    def landmarks(self, image: np.ndarray, box: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        """68 iBUG points ``(68, 2)`` of the face in ``box`` (see :meth:`mesh_in_box`)."""
        return self.mapping @ self.mesh_in_box(image, box, previous)[:, :2]


def _eye_angle(d: np.ndarray) -> float:
    """Image angle (radians) of the vector ``d`` (2,) from the right eye to the left."""
    return float(np.arctan2(d[1], d[0]))


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of box ``a`` (4,) with boxes ``b`` (n, 4)."""
    lo = np.maximum(a[:2], b[:, :2])
    hi = np.minimum(a[2:], b[:, 2:])
    inter = np.prod(np.clip(hi - lo, 0, None), axis=1)
    area = lambda x: np.prod(x[..., 2:] - x[..., :2], axis=-1)  # noqa: E731
    return inter / (area(a) + area(b) - inter)


def factory(**kwargs) -> MediaPipeLandmarkDetector:
    """Entry point of the ``mediapipe`` landmark detector."""
    return MediaPipeLandmarkDetector(**kwargs)
