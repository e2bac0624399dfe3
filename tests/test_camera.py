"""Camera projection, its Jacobian and rotation helpers."""

from __future__ import annotations

import numpy as np

from workbench.core.camera import (
    R_FRONTAL,
    head_angles,
    head_rotation,
    normalize,
    project,
    project_jacobian,
    rodrigues,
    rot_x,
    rot_y,
    rotation_angle,
)


def test_projection_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(5, 3)) * 50 + [0, 0, 600]
    J = project_jacobian(X, 800.0)
    eps = 1e-4
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        num = (project(X + d, 800.0, np.zeros(2)) - project(X - d, 800.0, np.zeros(2))) / (2 * eps)
        np.testing.assert_allclose(J[:, :, k], num, rtol=1e-6, atol=1e-8)


def test_principal_point_and_pixel_centres():
    # A point on the optical axis lands on the principal point ((w-1)/2, (h-1)/2 for centred).
    np.testing.assert_allclose(project(np.array([0.0, 0, 500]), 700.0, np.array([239.5, 239.5])), [239.5, 239.5])


def test_rodrigues_is_a_rotation_of_the_right_angle():
    w = np.array([0.1, -0.4, 0.25])
    R = rodrigues(w)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    assert np.isclose(rotation_angle(R, np.eye(3)), np.degrees(np.linalg.norm(w)))


def test_head_angles_of_a_yaw():
    yaw = rodrigues(np.array([0.0, np.radians(20), 0.0]))  # about the model's up axis
    ang = head_angles(R_FRONTAL @ yaw)
    np.testing.assert_allclose(ang, [20.0, 0.0, 0.0], atol=1e-9)
    assert np.allclose(head_angles(R_FRONTAL), 0.0)


def test_rot_x_and_rot_y_are_pitch_and_yaw_in_degrees():
    rng = np.random.default_rng(1)
    for yaw, pitch in rng.uniform(-80, 80, size=(20, 2)):
        np.testing.assert_allclose(rot_y(yaw), rodrigues([0.0, np.radians(yaw), 0.0]), atol=1e-15)
        np.testing.assert_allclose(rot_x(pitch), rodrigues([np.radians(pitch), 0.0, 0.0]), atol=1e-15)
        R = R_FRONTAL @ rot_y(yaw) @ rot_x(pitch)
        np.testing.assert_allclose(R, head_rotation(yaw, pitch, 0.0), atol=1e-15)
        np.testing.assert_allclose(head_angles(R), [yaw, pitch, 0.0], atol=1e-9)


def test_normalize_keeps_zero_vectors():
    np.testing.assert_allclose(normalize(np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])), [[0.6, 0.8, 0.0], [0, 0, 0]])
