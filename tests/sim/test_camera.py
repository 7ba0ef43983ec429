"""The top-down camera: PyBullet matrices, K against rendered masks, classes, depth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as pb
import pytest

from kinematics import CameraConfig, inverse
from sim import BASE_CLASS_NAMES, CLASS_IDS, SceneConfig, World, render

CAM = CameraConfig()


def test_numpy_view_and_projection_equal_pybullets() -> None:
    for cam in (CAM, dataclasses.replace(CAM, eye_xyz=(0.8, 0.01, 0.9), fov_deg=35.0, width=96, height=64)):
        view = pb.computeViewMatrix(cam.eye_xyz, cam.target_xyz, cam.up_xyz)
        proj = pb.computeProjectionMatrixFOV(cam.fov_deg, cam.aspect, cam.near, cam.far)
        # PyBullet computes in float32.
        np.testing.assert_allclose(cam.view_matrix, view, atol=1e-6)
        np.testing.assert_allclose(cam.projection_matrix, proj, rtol=1e-6, atol=1e-6)


BALL_XY = [(0.8, 0.0), (0.6, 0.12), (0.7, -0.1), (0.85, 0.15), (0.55, -0.15), (0.66, 0.03), (0.79, -0.07)]


@pytest.mark.parametrize("resolution", [64, 128])
def test_projected_ball_centre_lands_on_its_mask_centroid(world: World, resolution: int) -> None:
    cam = dataclasses.replace(CAM, width=resolution, height=resolution)
    errors = []
    for x, y in BALL_XY:
        centre = np.array([x, y, 0.0])
        world.reset_ball(centre)
        frame = render(world, cam)
        v, u = np.nonzero(frame.mask == CLASS_IDS["ball"])
        uv = cam.camera.project(centre)
        errors.append([u.mean() - uv[0], v.mean() - uv[1]])
    errors = np.array(errors)
    assert np.abs(errors).max() <= 0.25, errors
    # No systematic offset: a wrong principal point would shift every frame alike.
    assert np.abs(errors.mean(axis=0)).max() <= 0.1, errors.mean(axis=0)


def test_principal_point_shift_is_needed(world: World) -> None:
    """With OpenGL's textbook convention the centroids are off by half a pixel."""
    textbook = dataclasses.replace(CAM, principal_offset_px=(0.0, 0.0))
    errs = []
    for x, y in BALL_XY:
        centre = np.array([x, y, 0.0])
        world.reset_ball(centre)
        v, u = np.nonzero(render(world).mask == CLASS_IDS["ball"])
        errs.append(np.array([u.mean(), v.mean()]) - textbook.camera.project(centre))
    mean = np.mean(errs, axis=0)
    assert mean[0] == pytest.approx(0.5, abs=0.1)
    assert mean[1] == pytest.approx(-0.5, abs=0.1)


def test_mask_classes_match_the_scene() -> None:
    with World() as w:
        w.reset_arm(inverse(np.array([0.7, 0.05, 0.0])).q_rad)  # bat in view
        w.add_distractor("box", (0.02, 0.02, 0.02), (0.62, -0.12, -0.005), (0.1, 0.8, 0.1, 1.0))
        frame = render(w)
    counts = np.bincount(frame.mask.ravel(), minlength=len(BASE_CLASS_NAMES))
    assert len(counts) == len(BASE_CLASS_NAMES) and counts.min() > 0, counts  # every class of a world without posts
    assert frame.mask.dtype == np.uint8 and frame.rgb.dtype == np.uint8
    ball_uv = np.round(CAM.camera.project(np.array([0.8, 0.0, 0.0]))).astype(int)
    assert frame.mask[ball_uv[1], ball_uv[0]] == CLASS_IDS["ball"]
    box_uv = np.round(CAM.camera.project(np.array([0.62, -0.12, 0.015]))).astype(int)
    assert frame.mask[box_uv[1], box_uv[0]] == CLASS_IDS["background"]
    bucket_uv = np.round(CAM.camera.project(np.array([0.97, 0.0, -0.154]))).astype(int)
    assert frame.mask[bucket_uv[1], bucket_uv[0]] == CLASS_IDS["bucket"]


def test_ball_spans_at_least_8_pixels_at_128(world: World) -> None:
    world.reset_ball(np.array([0.8, 0.0, 0.0]))
    frame = render(world)
    v, u = np.nonzero(frame.mask == CLASS_IDS["ball"])
    assert u.max() - u.min() + 1 >= 8 and v.max() - v.min() + 1 >= 8


def test_depth_is_metric(world: World) -> None:
    world.reset_ball(np.array([0.8, 0.0, 0.0]))
    frame = render(world)
    scene = SceneConfig()
    eye_z = CAM.eye_xyz[2]
    table_uv = np.round(CAM.camera.project(np.array([0.6, 0.1, scene.table.top_z]))).astype(int)
    assert frame.depth_m[table_uv[1], table_uv[0]] == pytest.approx(eye_z - scene.table.top_z, abs=2e-3)
    ball_uv = np.round(CAM.camera.project(np.array([0.8, 0.0, 0.0]))).astype(int)
    ball_top = eye_z - scene.ball.radius
    assert frame.depth_m[ball_uv[1], ball_uv[0]] == pytest.approx(ball_top, abs=3e-3)
