"""eos-py (Huber et al. 2016) run side by side as a measured peer: ``fit_shape_and_pose`` per frame.

Only the benchmarks import this (``pip install -e .[bench]``); the workbench
itself never needs eos. eos fits a scaled-orthographic camera, the same SFM
identity (63 coefficients) and the 6 SFM blendshapes to each frame on its own.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from workbench.model.sfm import FaceModel


@dataclass
class EosFrame:
    """One eos fit. ``fitted_landmarks`` (68, 2) (NaN where no fixed vertex), ``vertices`` (N, 3)
    neutral identity mesh, ``rotation`` (3, 3) model-to-camera in OpenCV axes, ``seconds``, ``identity``
    (K,) shape coefficients."""

    fitted_landmarks: np.ndarray
    identity_vertices: np.ndarray
    rotation: np.ndarray
    seconds: float
    identity: np.ndarray | None = None  # (K,) shape coefficients, standard deviations


class EosPeer:
    """eos set up with the SFM files of ``model.directory``.

    Parameters
    ----------
    model : FaceModel
    iterations : int
        eos's alternating iterations (5, as in its examples).
    """

    def __init__(self, model: FaceModel, iterations: int = 5):
        import eos

        d = model.directory
        shape = eos.morphablemodel.load_model(str(d / "sfm_shape_3448.bin"))
        blend = eos.morphablemodel.load_blendshapes(str(d / "expression_blendshapes_3448.bin"))
        self.mm = eos.morphablemodel.MorphableModel(
            shape.get_shape_model(), blend, color_model=eos.morphablemodel.PcaModel(),
            vertex_definitions=None, texture_coordinates=shape.get_texture_coordinates())
        self.mapper = eos.core.LandmarkMapper(str(d / "ibug_to_sfm.txt"))
        self.topology = eos.morphablemodel.load_edge_topology(str(d / "sfm_3448_edge_topology.json"))
        self.contour_landmarks = eos.fitting.ContourLandmarks.load(str(d / "ibug_to_sfm.txt"))
        self.model_contour = eos.fitting.ModelContour.load(str(d / "sfm_model_contours.json"))
        self.iterations = iterations
        self.model = model
        self._eos = eos

    def fit(self, landmarks: np.ndarray, image_size: tuple) -> EosFrame:
        """Fit one frame's (68, 2) landmarks; ``image_size`` is (width, height)."""
        eos = self._eos
        w, h = int(image_size[0]), int(image_size[1])
        lms = [eos.core.Landmark(str(i + 1), [float(x), float(y)]) for i, (x, y) in enumerate(landmarks)]
        t0 = time.perf_counter()
        mesh, pose, shape_coeffs, _ = eos.fitting.fit_shape_and_pose(
            self.mm, lms, self.mapper, w, h, self.topology, self.contour_landmarks, self.model_contour,
            num_iterations=self.iterations)
        seconds = time.perf_counter() - t0
        P = eos.fitting.get_3x4_affine_camera_matrix(pose, w, h)
        V = np.asarray(mesh.vertices, dtype=np.float64)
        L = self.model.landmark_to_vertex
        fitted = np.full((68, 2), np.nan)
        has = L >= 0
        Vh = np.c_[V[L[has]], np.ones(has.sum())]
        fitted[has] = (Vh @ np.asarray(P, dtype=np.float64).T)[:, :2]
        identity = self.model.identity_mesh(np.asarray(shape_coeffs))
        # eos's rotation is OpenGL-style (y up, z towards the viewer); OpenCV's flips y and z.
        R = np.diag([1.0, -1.0, -1.0]) @ np.asarray(pose.get_rotation_matrix()
                                                    if hasattr(pose, "get_rotation_matrix")
                                                    else _quat_to_matrix(pose.get_rotation()), dtype=np.float64)
        return EosFrame(fitted, identity, R, seconds, np.asarray(shape_coeffs, dtype=np.float64))


def _quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of an eos quaternion (x, y, z, w order as glm exposes it, or a 4-sequence)."""
    q = np.asarray(q, dtype=np.float64).ravel()
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
