"""Window cameras: the off-centre projection matrix and the window's intrinsics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kinematics import (
    CameraConfig,
    clamp_window,
    intrinsics_from_projection_matrix,
    project,
    projection_matrix_from_intrinsics,
    window_intrinsics,
)

CAM = CameraConfig()


def test_the_centred_intrinsics_give_back_the_cameras_projection() -> None:
    for cam in (CAM, dataclasses.replace(CAM, width=96, height=64, fov_deg=35.0)):
        P = projection_matrix_from_intrinsics(cam.K, cam.width, cam.height, cam.near, cam.far,
                                              cam.principal_offset_px)
        np.testing.assert_allclose(P, cam.projection_matrix, atol=1e-12)


def test_projection_from_intrinsics_inverts_intrinsics_from_projection() -> None:
    K = window_intrinsics(CAM.K, (17, 33, 32, 48))
    P = projection_matrix_from_intrinsics(K, 32, 48, CAM.near, CAM.far)
    np.testing.assert_allclose(intrinsics_from_projection_matrix(P, 32, 48), K, atol=1e-12)
    assert P[8] != 0.0 and P[9] != 0.0  # an off-centre frustum (column-major P[0, 2], P[1, 2])


def test_a_windows_pixels_are_the_frames_shifted_by_its_origin() -> None:
    xyz = np.array([[0.7, 0.05, 0.0], [0.85, -0.1, -0.08]])
    box = (30, 12, 32, 32)
    Kw = window_intrinsics(CAM.K, box)
    np.testing.assert_allclose(project(xyz, Kw, CAM.T_cam_world),
                               project(xyz, CAM.K, CAM.T_cam_world) - box[:2], atol=1e-9)
    batched = window_intrinsics(np.stack([CAM.K, CAM.K]), np.array([box, (0, 0, 8, 8)]))
    np.testing.assert_allclose(batched[0], Kw)
    np.testing.assert_allclose(batched[1], CAM.K)


def test_clamp_window_centres_then_shifts_inside_the_image() -> None:
    assert clamp_window(np.array([64.0, 63.0]), (32, 32), (128, 128)) == (48, 47, 32, 32)
    assert clamp_window(np.array([64.4, 62.6]), (33, 33), (128, 128)) == (48, 47, 33, 33)
    assert clamp_window(np.array([2.0, 126.0]), (32, 32), (128, 128)) == (0, 96, 32, 32)
    assert clamp_window(np.array([-50.0, 500.0]), (16, 48), (128, 128)) == (0, 80, 16, 48)
    with pytest.raises(ValueError, match="does not fit"):
        clamp_window(np.array([64.0, 64.0]), (160, 32), (128, 128))
    with pytest.raises(ValueError, match="not finite"):
        clamp_window(np.array([np.nan, 64.0]), (32, 32), (128, 128))
