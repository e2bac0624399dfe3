"""Derive the map from MediaPipe's 468 mesh points to the 68 iBUG points.

MediaPipe's mesh has no iBUG numbering. Each iBUG point is written as a
convex combination of the few mesh points nearest to it (weights >= 0,
summing to one, so the map commutes with any similarity of the image). The
weights are fitted by non-negative least squares to pairs of the two
detectors' outputs on the same frames: MediaPipe's 468 points against
dlib's 68, on video frames where dlib's fresh detection and its tracker
agree (NME < 0.02), so that dlib's own failures do not teach the map. dlib
was trained on the iBUG annotations, so its points follow that convention.
The human-annotated images in ``../shared/data/faces`` are kept out of the
fit and measure the result (``workbench bench track``).

Run ``python -m workbench_plugins.mediapipe_mapping`` to rewrite
``data/mediapipe_to_ibug68.json`` from the shared clips.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

from workbench_plugins.mediapipe_landmarks import MAPPING_FILE

#: Mesh points considered for each iBUG point (nearest in the aligned mean shape).
CANDIDATES = 6


def _align(anchor: np.ndarray) -> tuple[complex, complex]:
    """Similarity ``z -> a z + b`` that takes the eye-corner pair ``anchor`` (2, 2) to (-1, 0), (1, 0)."""
    z = anchor[:, 0] + 1j * anchor[:, 1]
    a = 2.0 / (z[1] - z[0])
    return a, -a * (z[0] + z[1]) / 2


def derive(meshes: np.ndarray, ibug: np.ndarray, candidates: int = CANDIDATES) -> tuple[np.ndarray, dict]:
    """Fit the (68, 468) map.

    Parameters
    ----------
    meshes : (F, 468, 2) float
        MediaPipe points, pixels.
    ibug : (F, 68, 2) float
        The same frames' iBUG points, pixels.

    Returns
    -------
    W : (68, 468) float
        Rows sum to one; at most ``candidates`` non-zero entries each.
    stats : dict
        ``rms`` (68,): each point's RMS fit error in units of the outer-eye-corner distance.
    """
    # Work in a frame where the outer eye corners (iBUG 36, 45) are at (-1, 0) and (1, 0).
    zm = np.empty(meshes.shape[:2], complex)
    zi = np.empty(ibug.shape[:2], complex)
    for f in range(len(meshes)):
        a, b = _align(ibug[f, [36, 45]])
        zm[f] = a * (meshes[f, :, 0] + 1j * meshes[f, :, 1]) + b
        zi[f] = a * (ibug[f, :, 0] + 1j * ibug[f, :, 1]) + b
    mean_m, mean_i = zm.mean(0), zi.mean(0)
    W = np.zeros((68, meshes.shape[1]))
    rms = np.zeros(68)
    for i in range(68):
        near = np.argsort(np.abs(mean_m - mean_i[i]))[:candidates]
        A = np.vstack([zm[:, near].real, zm[:, near].imag])  # (2F, c)
        y = np.concatenate([zi[:, i].real, zi[:, i].imag])
        big = 100.0  # a heavily weighted row makes the weights sum to one
        w, _ = nnls(np.vstack([A, big * np.ones(candidates)]), np.concatenate([y, [big]]))
        w /= w.sum()
        W[i, near] = w
        rms[i] = np.sqrt(np.mean(np.abs(zm[:, near] @ w - zi[:, i]) ** 2)) / 2  # eye distance is 2 here
    return W, {"rms": rms}


def save(W: np.ndarray, path: str | Path = MAPPING_FILE, **provenance) -> None:
    """Write the map as JSON: per iBUG point, its mesh vertices and weights."""
    pts = []
    for row in W:
        nz = np.flatnonzero(row > 1e-6)
        pts.append({"vertices": nz.tolist(), "weights": [round(float(v), 6) for v in row[nz] / row[nz].sum()]})
    doc = {"format": "workbench.mediapipe_to_ibug68", "version": 1, **provenance, "points": pts}
    Path(path).write_text(json.dumps(doc, indent=1) + "\n")


def training_pairs(clips, detector, dlib_detector, model, *, step: int = 2, agree: float = 0.02):
    """(meshes, ibug) from the frames of ``clips`` where dlib's tracker and its fresh detection agree.

    Fresh detection: dlib's HOG detector (upsample 1) on the whole frame, the
    largest box, then its shape predictor. MediaPipe: its detector, then the
    mesh, on the same frame.
    """
    import cv2

    from workbench.fitting.tracking import track_frames
    from workbench.model.landmarks import normalised_error
    from workbench.video.io import open_frames

    inner = np.arange(17, 68)
    meshes, ibug = [], []
    for clip in clips:
        src = open_frames(clip)
        frames = [f for _, f in src.frames(0, src.frame_count)]
        tracked = track_frames(enumerate(frames), len(frames), dlib_detector, model).landmarks
        for t in range(0, len(frames), step):
            gray = cv2.cvtColor(frames[t], cv2.COLOR_BGR2GRAY)
            boxes = dlib_detector.detect(gray)
            mp_boxes = detector.detect(frames[t])
            if not len(boxes) or not len(mp_boxes):
                continue
            fresh = dlib_detector.landmarks(gray, boxes[0])
            if not normalised_error(tracked[t], fresh, inner) < agree:
                continue
            m = detector.mesh_in_box(frames[t], mp_boxes[0])
            meshes.append(m[:, :2])
            ibug.append(fresh)
    return np.asarray(meshes), np.asarray(ibug)


def main() -> None:
    from workbench.model.sfm import load_model
    from workbench_plugins.dlib_landmarks import DlibLandmarkDetector
    from workbench_plugins.mediapipe_landmarks import MediaPipeLandmarkDetector

    clips = [Path("../shared/data/videos") / f"liveportrait_{n}.mp4" for n in ("d12", "d13", "d18")]
    meshes, ibug = training_pairs(clips, MediaPipeLandmarkDetector(), DlibLandmarkDetector(upsample=1),
                                  load_model())
    W, stats = derive(meshes, ibug)
    save(W, frames=int(len(meshes)), clips=[c.name for c in clips], candidates=CANDIDATES,
         fit_rms_iod=round(float(stats["rms"].mean()), 5))
    print(f"{len(meshes)} frames; fit RMS {stats['rms'].mean():.4f} of the eye distance "
          f"(jaw {stats['rms'][:17].mean():.4f}, inner {stats['rms'][17:].mean():.4f}); wrote {MAPPING_FILE}")


if __name__ == "__main__":
    main()
