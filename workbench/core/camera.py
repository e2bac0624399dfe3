"""Pinhole camera in OpenCV's convention, and rotation helpers.

Camera space: x right, y down, z forward (into the scene). A model point ``v``
(mm, model frame) of frame t is at ``X = R_t v + t_t`` and projects to pixel
``(f X/Z + c_x, f Y/Z + c_y)``; pixel centres are at integer coordinates.

The SFM's model frame has y up and z towards the viewer, so a face looking
straight into the camera has ``R = diag(1, -1, -1)`` (:data:`R_FRONTAL`).
"""

from __future__ import annotations

import numpy as np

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


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[v]_x`` of (..., 3) vectors, shape (..., 3, 3)."""
    v = np.asarray(v, dtype=np.float64)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def rodrigues(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``w`` (3,), angle ``|w|`` in radians."""
    w = np.asarray(w, dtype=np.float64)
    theta = np.linalg.norm(w)
    K = skew(w)
    if theta < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + np.sin(theta) / theta * K + (1 - np.cos(theta)) / theta**2 * (K @ K)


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
