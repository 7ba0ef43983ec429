"""Masks -> centres -> world on synthetic masks drawn at known sub-pixel positions."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from kinematics.camera import CameraConfig, project, unproject_to_plane
from vision.geometry import (
    ball_from_mask,
    bucket_from_mask,
    expected_radius_px,
    sphere_centre_uv,
)

SS = 16  # supersampling of the synthetic masks
CAM = CameraConfig()
K, T = CAM.K, CAM.T_cam_world
Z_BALL, R_BALL = 0.0, 0.025


def disc(centre_uv: tuple[float, float], radius: float, size: int = 128) -> np.ndarray:
    """Coverage (H, W) in [0, 1] of a disc, drawn by OpenCV at SS x and averaged (pixel-centre convention)."""
    big = np.zeros((size * SS, size * SS), np.uint8)
    shift = 8
    c = [int(round(((x + 0.5) * SS - 0.5) * 2**shift)) for x in centre_uv]
    cv2.circle(big, tuple(c), int(round(radius * SS * 2**shift)), 255, -1, cv2.LINE_8, shift)
    return big.reshape(size, SS, size, SS).mean(axis=(1, 3)) / 255.0


@pytest.mark.parametrize("seed", range(6))
def test_ball_centres_at_known_subpixel_positions(seed: int) -> None:
    rng = np.random.default_rng(seed)
    uv = rng.uniform(20, 108, 2)
    r = rng.uniform(5.0, 6.5)
    cover = disc(tuple(uv), r)
    est = ball_from_mask(cover > 0.5, cover, r)
    assert est.found and not est.partial
    assert np.linalg.norm(est.uv_refined - uv) < 0.05  # probability moments: far below a pixel
    assert np.linalg.norm(est.uv_hough - uv) < 1.5  # the Hough accumulator is coarse
    binary = ball_from_mask(cover > 0.5, None, r)
    assert np.linalg.norm(binary.uv_refined - uv) < 0.4
    assert abs(est.radius_hough - r) < 1.5


def test_empty_and_speck_masks_find_no_ball() -> None:
    assert not ball_from_mask(np.zeros((64, 64), bool), None, 5.0).found
    speck = np.zeros((64, 64), bool)
    speck[10, 10] = True
    assert not ball_from_mask(speck, None, 5.0).found


def test_a_partly_hidden_ball_is_flagged_and_fitted_from_its_free_edge() -> None:
    uv, r = np.array([60.3, 70.6]), 6.0
    cover = disc(tuple(uv), r)
    arm = np.zeros(cover.shape, bool)
    arm[:, 62:] = True  # the arm hides the right part of the ball
    visible = (cover > 0.5) & ~arm
    est = ball_from_mask(visible, cover * ~arm, r, occluder=arm)
    assert est.found and est.partial
    centroid = np.argwhere(visible)[:, ::-1].mean(0)
    assert np.linalg.norm(est.uv_refined - uv) < 0.6 < np.linalg.norm(centroid - uv)


def test_the_largest_blob_wins_over_a_distractor_speck() -> None:
    cover = disc((40.2, 50.7), 6.0) + disc((100.0, 20.0), 1.2)
    est = ball_from_mask(cover > 0.5, np.clip(cover, 0, 1), 6.0)
    assert np.linalg.norm(est.uv_refined - [40.2, 50.7]) < 0.3


def test_pixel_world_pixel_round_trip() -> None:
    rng = np.random.default_rng(0)
    uv = rng.uniform(0, 127, (50, 2))
    xyz = unproject_to_plane(uv, Z_BALL, K, T)
    assert np.allclose(xyz[:, 2], Z_BALL)
    assert np.allclose(project(xyz, K, T), uv, atol=1e-9)


def _sphere_coverage(centre_world: np.ndarray, radius: float, size: int = 128, ss: int = 8) -> np.ndarray:
    """Exact silhouette of a sphere by ray casting, ``ss`` x ``ss`` rays per pixel."""
    g = (np.arange(size * ss) + 0.5) / ss - 0.5
    u, v = np.meshgrid(g, g)
    rays = np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    rays /= np.linalg.norm(rays, axis=0)
    c_cam = T[:3, :3] @ centre_world + T[:3, 3]
    along = c_cam @ rays
    hit = (np.sum(c_cam**2) - along**2) <= radius**2
    return hit.reshape(size, ss, size, ss).mean(axis=(1, 3))


@pytest.mark.parametrize("xy", [(0.79, 0.0), (0.62, 0.14), (0.93, -0.15)])
def test_perspective_correction_recovers_the_sphere_centre(xy: tuple[float, float]) -> None:
    centre = np.array([*xy, Z_BALL])
    cover = _sphere_coverage(centre, R_BALL)
    r_px = expected_radius_px(K[:2, 2], Z_BALL, R_BALL, K, T)
    est = ball_from_mask(cover > 0.5, cover, r_px)
    uv_true = project(centre, K, T)
    uv = sphere_centre_uv(est.uv_refined, Z_BALL, R_BALL, K, T)
    world = unproject_to_plane(uv, Z_BALL, K, T)
    assert np.linalg.norm(uv - uv_true) < 0.03
    assert np.linalg.norm(world - centre) < 2e-4
    if np.hypot(*(uv_true - K[:2, 2])) > 30:  # off axis the silhouette centre lies farther out
        assert np.linalg.norm(est.uv_refined - K[:2, 2]) > np.linalg.norm(uv - K[:2, 2])


def _box_mask(rim_xy: np.ndarray, rim_z: float, half: float, height: float) -> np.ndarray:
    s = np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]], float) * half
    corners = np.concatenate([np.column_stack([rim_xy + s, np.full(4, z)]) for z in (rim_z, rim_z - height)])
    uv = project(corners, K, T)
    big = np.zeros((128 * SS, 128 * SS), np.uint8)
    hull = cv2.convexHull(np.round(((uv + 0.5) * SS - 0.5) * 16).astype(np.int32))
    cv2.fillConvexPoly(big, hull, 255, cv2.LINE_8, 4)
    return big.reshape(128, SS, 128, SS).mean(axis=(1, 3)) > 127


@pytest.mark.parametrize("rim_xy", [(0.97, 0.0), (0.985, -0.012), (0.955, 0.015)])
def test_bucket_rim_centre_fit_beats_the_bounding_box_midpoint(rim_xy: tuple[float, float]) -> None:
    rim = np.array(rim_xy)
    est = bucket_from_mask(_box_mask(rim, -0.04, 0.066, 0.12), K, T, -0.04, 0.066, 0.12)
    assert est.found
    bbox_world = unproject_to_plane(est.uv_bbox, -0.04, K, T)[:2]
    assert np.linalg.norm(est.xy_fit - rim) < 0.003  # half a pixel of rasterisation is ~2 mm
    assert np.linalg.norm(bbox_world - rim) > np.linalg.norm(est.xy_fit - rim)


def test_no_bucket_in_an_empty_mask() -> None:
    assert not bucket_from_mask(np.zeros((64, 64), bool), K, T, -0.04, 0.066, 0.12).found


def test_the_geometry_uses_the_cached_camera_which_agrees_with_kinematics() -> None:
    from kinematics.camera import PinholeCamera

    rng = np.random.default_rng(1)
    T_jit = T.copy()
    T_jit[:3, 3] += rng.normal(0, 0.004, 3)
    cam = PinholeCamera(K, T_jit)
    for uv in rng.uniform(0, 127, (10, 2)):
        assert np.allclose(cam.unproject(uv, -0.04), unproject_to_plane(uv, -0.04, K, T_jit), atol=1e-12)
    xyz = rng.uniform(-0.2, 0.2, (10, 3)) + [0.8, 0, 0]
    assert np.allclose(cam.project_cached(xyz), project(xyz, K, T_jit), atol=1e-9)
    p = cam.unproject(np.array([40.0, 70.0]), 0.0)
    r = expected_radius_px([40.0, 70.0], 0.0, R_BALL, K, T_jit)
    assert r == pytest.approx(K[0, 0] * R_BALL / cam.depth(p), rel=1e-12)


def test_vision_geometry_re_exports_the_split_modules() -> None:
    import vision.geometry
    from vision import ball_fit, bucket_fit

    for name in vision.geometry.__all__:
        module = ball_fit if hasattr(ball_fit, name) else bucket_fit
        assert getattr(vision.geometry, name) is getattr(module, name)
    assert not hasattr(vision.geometry, "FrameCamera")


def test_missing_estimates_are_not_found_and_nan() -> None:
    from vision.ball_fit import BallEstimate
    from vision.bucket_fit import BucketEstimate

    ball, bucket = BallEstimate.missing(), BucketEstimate.missing()
    assert not ball.found and np.isnan(ball.uv_refined).all() and np.isnan(ball.radius_hough)
    assert not bucket.found and np.isnan(bucket.xy_fit).all() and bucket.bbox is None
