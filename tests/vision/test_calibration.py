"""The calibrator on synthetic frames: discs drawn where a known camera sees them (no sim)."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from kinematics import CameraConfig, project, unproject_to_plane
from vision.calibration import calibrate

NOMINAL = CameraConfig(eye_xyz=(0.85, 0.0, 1.0), target_xyz=(0.85, 0.0, 0.0), fov_deg=34.0, width=256, height=256)
TRUE = dataclasses.replace(NOMINAL, eye_xyz=(0.853, -0.003, 1.004), target_xyz=(0.845, 0.005, -0.004), fov_deg=34.3)
TOP_Z, RADIUS_M = -0.023, 0.015
MARKERS = np.array([[x, y, TOP_Z] for x in (0.58, 0.65, 0.72, 0.79, 0.86) for y in (0.265, -0.265)]
                   + [[0.865, 0.18, TOP_Z], [0.865, -0.18, TOP_Z], [0.58, 0.19, TOP_Z], [0.58, -0.19, TOP_Z]])


def frame(camera: CameraConfig, hide: tuple[int, ...] = (), moved: dict[int, tuple[float, float]] | None = None,
          ) -> np.ndarray:
    """A grey table, a white square and a dark disc (anti-aliased, sub-pixel) at each marker."""
    rgb = np.full((camera.height, camera.width, 3), 90, np.uint8)
    uv = project(MARKERS, camera.K, camera.T_cam_world)
    r = camera.K[0, 0] * RADIUS_M / 1.023
    s = 16  # cv2's sub-pixel shift: coordinates in 1/16 px
    for i, (u, v) in enumerate(uv):
        if i in hide:
            continue
        du, dv = (moved or {}).get(i, (0.0, 0.0))
        half = 1.6 * r
        cv2.rectangle(rgb, (round((u - half) * s), round((v - half) * s)), (round((u + half) * s), round((v + half) * s)),
                      (250, 250, 250), -1, cv2.LINE_AA, 4)
        cv2.circle(rgb, (round((u + du) * s), round((v + dv) * s)), round(r * s), (15, 15, 15), -1, cv2.LINE_AA, 4)
    return rgb


def table_error_mm(K: np.ndarray, T: np.ndarray) -> float:
    gx, gy = np.meshgrid(np.linspace(0.56, 0.88, 7), np.linspace(-0.29, 0.29, 7))
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, TOP_Z)])
    back = unproject_to_plane(project(pts, TRUE.K, TRUE.T_cam_world), TOP_Z, K, T)
    return float(np.linalg.norm(back - pts, axis=1).max() * 1e3)


def fit(rgb: np.ndarray):  # noqa: ANN201
    return calibrate([(rgb, (0, 0, rgb.shape[1], rgb.shape[0]))], NOMINAL.K, NOMINAL.T_cam_world, MARKERS, RADIUS_M)


def test_the_camera_is_recovered_from_the_markers() -> None:
    assert table_error_mm(NOMINAL.K, NOMINAL.T_cam_world) > 5.0  # what the jitter costs uncalibrated
    result = fit(frame(TRUE))
    assert result.calibrated and result.used.all() and result.rms_px < 0.2
    assert table_error_mm(result.K, result.T_cam_world) < 0.5
    assert abs(result.focal_px / TRUE.K[0, 0] - 1.0) < 0.01
    np.testing.assert_array_equal(result.K[:2, 2], NOMINAL.K[:2, 2])  # the principal point stays nominal


def test_windows_of_the_frame_give_the_same_camera() -> None:
    rgb = frame(TRUE)
    windows = [(rgb[:, :128], (0, 0, 128, 256)), (rgb[:, 128:], (128, 0, 128, 256))]  # each holds its markers whole
    result = calibrate(windows, NOMINAL.K, NOMINAL.T_cam_world, MARKERS, RADIUS_M)
    whole = fit(rgb)
    np.testing.assert_allclose(result.T_cam_world, whole.T_cam_world, atol=1e-9)


def test_hidden_markers_are_left_out_and_a_moved_one_is_rejected() -> None:
    result = fit(frame(TRUE, hide=(0, 5, 11), moved={3: (1.2, 0.0)}))
    assert list(np.flatnonzero(~result.found)) == [0, 5, 11]
    assert result.calibrated and not result.used[3] and result.used.sum() == 10
    assert table_error_mm(result.K, result.T_cam_world) < 0.7


def test_too_few_markers_fall_back_to_the_nominal_camera_flagged() -> None:
    result = fit(frame(TRUE, hide=tuple(range(9))))
    assert not result.calibrated and result.found.sum() == 5 and not result.used.any()
    np.testing.assert_array_equal(result.T_cam_world, NOMINAL.T_cam_world)
    np.testing.assert_array_equal(result.K, NOMINAL.K)
    blank = fit(np.full((256, 256, 3), 128, np.uint8))
    assert not blank.calibrated and not blank.found.any()


def test_bad_input_is_refused_in_one_line() -> None:
    with pytest.raises(ValueError, match="no markers"):
        calibrate([], NOMINAL.K, NOMINAL.T_cam_world, np.zeros((0, 3)), RADIUS_M)
    with pytest.raises(ValueError, match="pass \\(h, w, 3\\) RGB"):
        calibrate([(np.zeros((10, 10)), (0, 0, 10, 10))], NOMINAL.K, NOMINAL.T_cam_world, MARKERS, RADIUS_M)
