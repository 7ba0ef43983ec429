"""spheres_in_window: a sphere is dropped only when none of its points can land in the window."""

from __future__ import annotations

import dataclasses

import numpy as np

from kinematics import CameraConfig, project
from kinematics.culling import spheres_in_window

CAM = dataclasses.replace(CameraConfig(), width=128, height=128)


def test_no_sphere_that_reaches_the_window_is_dropped() -> None:
    rng = np.random.default_rng(0)
    centre = np.column_stack([rng.uniform(0.3, 1.2, 400), rng.uniform(-0.4, 0.4, 400), rng.uniform(0.0, 0.3, 400)])
    radius = rng.uniform(0.005, 0.2, 400)
    box = (40, 50, 32, 32)
    seen = spheres_in_window(centre, radius, CAM.K, CAM.T_cam_world, box, CAM.near)
    # points on each sphere's surface: any that projects inside the window must have kept it
    d = rng.normal(size=(400, 500, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    uv = project(centre[:, None] + radius[:, None, None] * d, CAM.K, CAM.T_cam_world)
    inside = np.any((uv[..., 0] >= 39.5) & (uv[..., 0] <= 71.5) & (uv[..., 1] >= 49.5) & (uv[..., 1] <= 81.5), axis=1)
    assert not np.any(inside & ~seen)
    assert 0.05 < seen.mean() < 0.9  # it does drop spheres, and keeps some


def test_infinite_and_near_plane_spheres_are_kept() -> None:
    far_off = np.array([[5.0, 5.0, 0.0], [5.0, 5.0, 0.0], list(CAM.eye_xyz)])
    seen = spheres_in_window(far_off, np.array([0.01, np.inf, 0.05]), CAM.K, CAM.T_cam_world, (0, 0, 8, 8), CAM.near)
    assert seen.tolist() == [False, True, True]
