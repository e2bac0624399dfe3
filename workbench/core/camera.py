"""Pinhole camera in OpenCV's convention, and rotation helpers: the camera of the whole project.

Camera space: x right, y down, z forward (into the scene). A model point ``v``
(mm, model frame) of frame t is at ``X = R_t v + t_t`` and projects to pixel
``(f X/Z + c_x, f Y/Z + c_y)``; pixel centres are at integer coordinates.

The SFM's model frame has y up and z towards the viewer, so a face looking
straight into the camera has ``R = diag(1, -1, -1)`` (:data:`R_FRONTAL`).

:class:`Camera` is that camera as an object (perspective or orthographic,
with its image size), the one the contour drawings (paper sec. 7), the
window and the API place in front of a mesh; :meth:`Camera.look_at` frames a
mesh from a head pose. The project's rotation matrices are built here:
:func:`rot_x`, :func:`rot_y` (degrees), :func:`rodrigues` (a rotation vector,
radians) and :func:`head_rotation` (yaw, pitch, roll in degrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba.extending import register_jitable

#: Rotation of a face that looks straight into the camera.
R_FRONTAL = np.diag([1.0, -1.0, -1.0])


def project(X: np.ndarray, f: float, c: np.ndarray) -> np.ndarray:
    """Project camera-space points.

    Parameters
    ----------
    X : (..., 3) float
        Points in camera space (mm), Z > 0.
    f : float
        Focal length in pixels.
    c : (2,) float
        Principal point in pixels.

    Returns
    -------
    (..., 2) float
        Pixel coordinates.
    """
    return f * X[..., :2] / X[..., 2:3] + c


def transform(V: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Model to camera space, ``X = V R^T + t``. ``V`` (..., 3), ``R`` (3, 3), ``t`` (3,)."""
    return V @ R.T + t


def project_jacobian(X: np.ndarray, f: float) -> np.ndarray:
    """Jacobian of :func:`project` with respect to X.

    Parameters
    ----------
    X : (n, 3) float
    f : float

    Returns
    -------
    (n, 2, 3) float
    """
    iz = 1.0 / X[:, 2]
    J = np.zeros((X.shape[0], 2, 3))
    J[:, 0, 0] = f * iz
    J[:, 1, 1] = f * iz
    J[:, 0, 2] = -f * X[:, 0] * iz * iz
    J[:, 1, 2] = -f * X[:, 1] * iz * iz
    return J


def normalize(a: np.ndarray) -> np.ndarray:
    """Unit vectors along the last axis of ``a`` (..., k); zero vectors stay zero."""
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.where(n > 0, n, 1.0)


def rot_x(deg: float) -> np.ndarray:
    """Rotation (3, 3) by ``deg`` degrees about the x axis, right-handed (positive turns y towards z).

    In the SFM's model frame (y up, z towards the viewer) a positive angle
    lifts the chin: the pitch of :func:`head_angles`.
    """
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(deg: float) -> np.ndarray:
    """Rotation (3, 3) by ``deg`` degrees about the y axis, right-handed (positive turns z towards x).

    In the SFM's model frame a positive angle turns the face towards the
    image's right: the yaw of :func:`head_angles`. ``R_FRONTAL @ rot_y(yaw) @
    rot_x(pitch)`` is :func:`head_rotation` ``(yaw, pitch, 0)`` up to
    rounding (a few 1e-16: the two formulas round differently).
    """
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


# Also compiled into the per-frame fit (workbench.fitting.solver._fit_frame). numba's on-disk cache keys
# on solver.py alone, so after editing rodrigues or rotation_vector, touch solver.py (or clear the cache).
@register_jitable
def rodrigues(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``w`` (3,), angle ``|w|`` in radians."""
    w = np.asarray(w, dtype=np.float64)
    theta = np.linalg.norm(w)
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])  # [w]_x
    if theta < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + np.sin(theta) / theta * K + (1 - np.cos(theta)) / theta**2 * (K @ K)


@register_jitable
def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of a rotation matrix ``R`` (3, 3), angle in radians: the inverse of
    :func:`rodrigues` (accurate for small angles, robust at 0).

    Examples
    --------
    >>> import numpy as np
    >>> w = np.array([0.1, -0.2, 0.05])
    >>> bool(np.allclose(rotation_vector(rodrigues(w)), w))
    True
    """
    # Scalar math (the per-frame fit calls this 18 times a frame; numpy's trace and clip cost more than the
    # arithmetic).
    cos = min(max((float(R[0, 0]) + float(R[1, 1]) + float(R[2, 2]) - 1) / 2, -1.0), 1.0)
    theta = math.acos(cos)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    if theta < 1e-8:
        return w
    return w * theta / math.sin(theta)


def rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle in degrees between rotations (..., 3, 3) ``Ra`` and ``Rb``."""
    Rd = np.einsum("...ji,...jk->...ik", Ra, Rb)
    cos = (np.trace(Rd, axis1=-2, axis2=-1) - 1) / 2
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def head_rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """The model rotation (3, 3) whose :func:`head_angles` are ``(yaw, pitch, roll)`` degrees (its inverse)."""
    a = np.radians([yaw, pitch, roll])
    H = rodrigues([0.0, a[0], 0.0]) @ rodrigues([a[1], 0.0, 0.0]) @ rodrigues([0.0, 0.0, a[2]])
    return R_FRONTAL @ H


def head_angles(R: np.ndarray) -> np.ndarray:
    """Yaw, pitch and roll in degrees of model rotations relative to :data:`R_FRONTAL`.

    Parameters
    ----------
    R : (..., 3, 3) float

    Returns
    -------
    (..., 3) float
        Yaw (turn towards the image's right is positive), pitch (chin up
        positive), roll (head tilted clockwise in the image positive).
    """
    # Head rotation expressed in the model frame: R = R_FRONTAL @ H.
    H = np.einsum("ij,...jk->...ik", R_FRONTAL.T, R)
    # H = Ry(yaw) Rx(pitch) Rz(roll) decomposition (y up, x to the subject's left).
    yaw = np.arctan2(H[..., 0, 2], H[..., 2, 2])
    pitch = np.arcsin(np.clip(-H[..., 1, 2], -1, 1))
    roll = np.arctan2(H[..., 1, 0], H[..., 1, 1])
    return np.degrees(np.stack([yaw, pitch, roll], axis=-1))


@dataclass
class Camera:
    """A perspective (``f``) or orthographic (``scale``) camera in the workbench's OpenCV convention.

    A model point ``v`` is at ``X = R v + t`` in camera space (x right, y
    down, z forward) and lands on pixel ``f X_xy / X_z + c`` (perspective) or
    ``scale X_xy + c`` (orthographic); pixel centres are at integers.

    Attributes
    ----------
    R : (3, 3) float
    t : (3,) float
        mm.
    width, height : int
        Image size in pixels.
    f : float, optional
        Focal length in pixels (perspective camera).
    c : (2,) float, optional
        Principal point; default the image centre ``((w - 1) / 2, (h - 1) / 2)``.
    scale : float, optional
        Pixels per mm (orthographic camera); give either ``f`` or ``scale``.
    """

    R: np.ndarray
    t: np.ndarray
    width: int
    height: int
    f: float | None = None
    c: np.ndarray | None = None
    scale: float | None = None

    def __post_init__(self):
        self.R = np.asarray(self.R, dtype=np.float64).reshape(3, 3)
        self.t = np.asarray(self.t, dtype=np.float64).reshape(3)
        self.width, self.height = int(self.width), int(self.height)
        if (self.f is None) == (self.scale is None):
            raise ValueError("give exactly one of f (perspective) or scale (orthographic)")
        if self.f is not None:
            self.f = float(self.f)
        if self.scale is not None:
            self.scale = float(self.scale)
        if self.c is None:
            self.c = np.array([(self.width - 1) / 2.0, (self.height - 1) / 2.0])
        self.c = np.asarray(self.c, dtype=np.float64).reshape(2)

    @property
    def orthographic(self) -> bool:
        return self.scale is not None

    def to_camera(self, V: np.ndarray) -> np.ndarray:
        """Camera-space coordinates ``R v + t`` of (..., 3) points."""
        return np.asarray(V, dtype=np.float64) @ self.R.T + self.t

    def project(self, V: np.ndarray) -> np.ndarray:
        """Pixel coordinates (..., 2) of model points (..., 3)."""
        X = self.to_camera(V)
        if self.orthographic:
            return self.scale * X[..., :2] + self.c
        return project(X, self.f, self.c)

    @property
    def eye(self) -> np.ndarray:
        """Centre of projection in the model frame (perspective cameras)."""
        return -self.R.T @ self.t

    @property
    def view_axis(self) -> np.ndarray:
        """Unit direction the camera looks along, in the model frame."""
        return self.R[2].copy()

    def view_dirs(self, V: np.ndarray) -> np.ndarray:
        """Unit vectors (..., 3) from the camera to the points (orthographic: the view axis everywhere)."""
        V = np.asarray(V, dtype=np.float64)
        if self.orthographic:
            return np.broadcast_to(self.view_axis, V.shape).copy()
        return normalize(V - self.eye)

    def pixel_size(self, V: np.ndarray) -> np.ndarray:
        """Size in mm of one pixel at the points' depth, shape (...,)."""
        V = np.asarray(V, dtype=np.float64)
        if self.orthographic:
            return np.full(V.shape[:-1], 1.0 / self.scale)
        return self.to_camera(V)[..., 2] / self.f

    def to_dict(self) -> dict:
        """JSON-ready description (``R``, ``t``, ``f`` or ``scale``, ``c``, image size)."""
        d = {"projection": "orthographic" if self.orthographic else "perspective",
             "R": self.R.tolist(), "t": self.t.tolist(), "c": self.c.tolist(),
             "width": self.width, "height": self.height}
        d["scale" if self.orthographic else "f"] = self.scale if self.orthographic else self.f
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Camera":
        return cls(R=d["R"], t=d["t"], width=d["width"], height=d["height"], f=d.get("f"), c=d.get("c"),
                   scale=d.get("scale"))

    @classmethod
    def look_at(cls, V: np.ndarray, yaw_deg: float = 0.0, pitch_deg: float = 0.0, width: int = 800,
                height: int = 800, *, orthographic: bool = False, fov_deg: float = 20.0,
                distance: float | None = None, margin: float = 0.05) -> "Camera":
        """A camera that frames the mesh ``V`` seen from the viewpoint ``(yaw, pitch)``.

        The model frame is the SFM's (x from the subject's right to left, i.e.
        image left to right in a frontal view, y up, z towards the viewer); the
        frontal view is ``R = diag(1, -1, -1)``. The view is that of the head
        turned by ``yaw`` (towards the image's right positive) and pitched by
        ``pitch`` (chin up positive) in front of a frontal camera:
        ``R = R_FRONTAL @ Ry(yaw) @ Rx(pitch)``, so that
        :func:`head_angles` reads ``(yaw, pitch, 0)``
        back. Equivalently the camera orbits the head by ``-yaw``.

        Parameters
        ----------
        V : (N, 3) float
        yaw_deg, pitch_deg : float
        width, height : int
        orthographic : bool
            Orthographic camera (``scale`` px/mm) instead of perspective.
        fov_deg : float
            Horizontal field of view of the perspective camera; the distance is
            chosen so that the mesh fills the image up to ``margin``.
        distance : float, optional
            Distance (mm) from the camera to the centre of the mesh's box
            instead; the focal length is then chosen to frame the mesh.
        margin : float
            Fraction of the half-image left free on each side.
        """
        V = np.asarray(V, dtype=np.float64)
        R = R_FRONTAL @ rot_y(yaw_deg) @ rot_x(pitch_deg)
        Y = V @ R.T
        m = (Y.min(0) + Y.max(0)) / 2
        Y = Y - m
        hw, hh = width / 2.0 * (1 - margin), height / 2.0 * (1 - margin)
        ext = float(np.linalg.norm(V.max(0) - V.min(0)))
        if orthographic:
            sx = hw / max(np.abs(Y[:, 0]).max(), 1e-9)
            sy = hh / max(np.abs(Y[:, 1]).max(), 1e-9)
            d = ext if distance is None else float(distance)
            return cls(R=R, t=-m + [0, 0, d], width=width, height=height, scale=min(sx, sy))
        if distance is None:
            f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
            need = np.maximum(f * np.abs(Y[:, 0]) / hw, f * np.abs(Y[:, 1]) / hh) - Y[:, 2]
            d = float(need.max())
        else:
            d = float(distance)
            Z = Y[:, 2] + d
            if np.any(Z <= 0):
                raise ValueError(f"distance {d} puts part of the mesh behind the camera")
            f = float(min((hw * Z / np.maximum(np.abs(Y[:, 0]), 1e-9)).min(),
                          (hh * Z / np.maximum(np.abs(Y[:, 1]), 1e-9)).min()))
        return cls(R=R, t=-m + [0, 0, d], width=width, height=height, f=f)
