"""The pinhole model: conventions, projection and plane unprojection."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from kinematics import CameraConfig, invert_transform, project, unproject_to_plane

CAM = CameraConfig()


def test_extrinsics_are_opencv_top_down() -> None:
    T = CAM.T_cam_world
    R = T[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    T_world_cam = invert_transform(T)
    np.testing.assert_allclose(T_world_cam[:3, 3], CAM.eye_xyz, atol=1e-12)
    # Camera z (forward) looks straight down; image up (-y_cam) is world +x.
    np.testing.assert_allclose(T_world_cam[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(-T_world_cam[:3, 1], CAM.up_xyz, atol=1e-12)


def test_intrinsics_follow_tinyrenderer_principal_point() -> None:
    for w, h in ((128, 128), (64, 64), (160, 96)):
        K = dataclasses.replace(CAM, width=w, height=h).K
        assert K[0, 2] == pytest.approx(w / 2.0)
        assert K[1, 2] == pytest.approx(h / 2.0 - 1.0)
        assert K[1, 1] == pytest.approx(h / 2.0 / np.tan(np.radians(CAM.fov_deg) / 2.0))


def test_target_projects_to_principal_point_and_offsets_have_right_signs() -> None:
    K, T = CAM.K, CAM.T_cam_world
    uv = project(np.array(CAM.target_xyz), K, T)
    np.testing.assert_allclose(uv, K[:2, 2], atol=1e-9)
    further = project(np.array(CAM.target_xyz) + [0.1, 0.0, 0.0], K, T)
    left = project(np.array(CAM.target_xyz) + [0.0, 0.1, 0.0], K, T)
    assert further[1] < uv[1]  # +x is image up
    assert left[0] < uv[0]  # +y is image left


def test_strike_region_and_bucket_are_in_view_and_ball_is_big_enough() -> None:
    corners = np.array([[0.53, 0.17, 0.0], [0.53, -0.17, 0.0], [1.04, 0.07, -0.04], [1.04, -0.07, -0.04]])
    uv = CAM.camera.project(corners)
    assert np.all((uv >= 0) & (uv <= CAM.width - 1))
    edge = CAM.camera.project(np.array([[0.8, 0.0, 0.0], [0.8, 0.05, 0.0]]))
    assert np.linalg.norm(edge[1] - edge[0]) >= 8.0  # a 5 cm ball spans at least 8 px


@given(
    u=st.floats(0, 127),
    v=st.floats(0, 127),
    z=st.floats(-0.2, 0.2),
)
def test_pixel_to_plane_to_pixel_round_trip(u, v, z) -> None:
    xyz = unproject_to_plane(np.array([u, v]), z, CAM.K, CAM.T_cam_world)
    assert xyz[2] == pytest.approx(z, abs=1e-12)
    np.testing.assert_allclose(project(xyz, CAM.K, CAM.T_cam_world), [u, v], atol=1e-9)


def test_batched_cameras_broadcast() -> None:
    cams = [dataclasses.replace(CAM, eye_xyz=(0.79, d, 1.0 + d)) for d in (0.0, 0.02)]
    K = np.stack([c.K for c in cams])
    T = np.stack([c.T_cam_world for c in cams])
    pts = np.array([[0.8, 0.0, 0.0], [0.8, 0.0, 0.0]])
    uv = project(pts, K, T)
    assert uv.shape == (2, 2)
    assert not np.allclose(uv[0], uv[1])
    back = unproject_to_plane(uv, 0.0, K, T)
    np.testing.assert_allclose(back, pts, atol=1e-12)


def test_cached_matrices_are_per_config_and_cannot_be_changed_by_callers() -> None:
    from kinematics.camera import look_at_view_matrix

    cam = CameraConfig()
    K = cam.K
    K[0, 0] = -1.0  # a caller scribbling on its copy
    assert cam.K[0, 0] > 0
    moved = dataclasses.replace(cam, eye_xyz=(0.7, 0.01, 1.1))
    np.testing.assert_allclose(moved.view_matrix, look_at_view_matrix((0.7, 0.01, 1.1), cam.target_xyz, cam.up_xyz))
    assert not np.allclose(moved.T_cam_world, cam.T_cam_world)


def test_pinhole_camera_caches_its_inverse_and_agrees_with_the_function_forms() -> None:
    from kinematics import PinholeCamera

    rng = np.random.default_rng(3)
    moved = dataclasses.replace(CAM, eye_xyz=(0.8, 0.02, 1.05), fov_deg=33.0)
    K, T = moved.K, moved.T_cam_world
    cam = PinholeCamera(K, T, moved.width, moved.height)
    np.testing.assert_allclose(cam.K_inv @ K, np.eye(3), atol=1e-15)
    np.testing.assert_array_equal(cam.K_inv, np.linalg.inv(K))
    assert cam.K_inv is cam.K_inv and cam.position_world is cam.position_world  # computed once
    assert not cam.K_inv.flags.writeable
    np.testing.assert_array_equal(cam.R_world_cam, invert_transform(T)[:3, :3])
    np.testing.assert_allclose(cam.position_world, moved.eye_xyz, atol=1e-12)
    xyz = rng.uniform(-0.2, 0.2, (4, 6, 3)) + [0.8, 0.0, 0.0]
    np.testing.assert_array_equal(cam.project(xyz), project(xyz, K, T))
    np.testing.assert_allclose(cam.project_cached(xyz), project(xyz, K, T), rtol=0, atol=1e-10)
    np.testing.assert_allclose(cam.depth(xyz[0, 0]), (T @ [*xyz[0, 0], 1.0])[2], rtol=1e-14)
    for uv, z in zip(rng.uniform(-5, 133, (20, 2)), rng.uniform(-0.2, 0.2, 20), strict=True):
        expected = unproject_to_plane(uv, z, K, T)
        np.testing.assert_array_equal(cam.unproject_to_plane(uv, z), expected)
        np.testing.assert_allclose(cam.unproject(uv, z), expected, rtol=0, atol=1e-12)
        assert cam.unproject(uv, z)[2] == pytest.approx(z, abs=1e-14)
