"""Calibration from the scene: the Sensor fits each episode's camera to the table's markers."""

from __future__ import annotations

from dataclasses import asdict

import gymnasium as gym
import numpy as np
import pytest

import rl
from armstrike import UserError
from kinematics import project, unproject_to_plane
from rl import EnvConfig
from rl.perception.calibration import SceneCalibrator
from rl.perception.config import configs_from_dict
from rl.perception.wrappers import find_sensor
from sim.randomization import PRESETS
from tests.rl.conftest import colour_detector, perceived

AIM = "BucketStrikeAim-Detector-v0"


def table_error_mm(K: np.ndarray, T: np.ndarray, truth) -> float:  # noqa: ANN001
    """The worst point of the visible table seen by ``truth`` and read back through ``(K, T)``."""
    gx, gy = np.meshgrid(np.linspace(0.56, 0.88, 7), np.linspace(-0.29, 0.29, 7))
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, -0.025)])
    back = unproject_to_plane(project(pts, truth.K, truth.T_cam_world), -0.025, K, T)
    return float(np.linalg.norm(back - pts, axis=1).max() * 1e3)


class Recording:
    """The colour stand-in, recording the camera each batch is told."""

    def __init__(self) -> None:
        self.inner, self.told = colour_detector(), []

    def detect_batch(self, rgbs, Ks, Ts):  # noqa: ANN001, ANN201
        self.told.append((np.array(Ks[0]), np.array(Ts[0])))
        return self.inner.detect_batch(rgbs, Ks, Ts)


def test_scene_is_the_aim_levels_default_and_tells_the_fitted_camera() -> None:
    assert rl.perception_config_for(AIM).calibration == "scene"
    assert rl.perception_config_for("BucketStrikeAim-Tracker-v0").calibration == "scene"
    detector = Recording()
    env = perceived(AIM, detector, looks=PRESETS["full"])
    try:
        sensor, base = find_sensor(env), env.unwrapped
        for seed in (1, 2):
            env.reset(seed=seed)
            fit = sensor.fit
            assert fit is not None and fit.calibrated and fit.used.sum() >= 10
            K, T = detector.told[-1]
            np.testing.assert_array_equal(K, fit.K)
            np.testing.assert_array_equal(T, fit.T_cam_world)
            assert table_error_mm(K, T, base.camera) < 1.5
            assert table_error_mm(base.base_camera.K, base.base_camera.T_cam_world, base.camera) > 3.0
            env.step(np.zeros(3, np.float32))
            np.testing.assert_array_equal(detector.told[-1][1], T)  # kept for the episode
    finally:
        env.close()


def test_covered_markers_are_left_out() -> None:
    env = perceived(AIM, colour_detector(), looks=PRESETS["full"])
    try:
        env.reset(seed=3)
        base = env.unwrapped
        calibrator = SceneCalibrator(base.scene)
        xyz = base.scene.marker_xyz_world
        for i in (0, 2, 4):  # dark blocks over three markers of one row
            base.world.add_box(f"cover{i}", (0.03, 0.03, 0.01), xyz[i] + [0.0, 0.0, 0.01], (0.1, 0.1, 0.3, 1.0))
        fit = calibrator(base.render_frame(), base.base_camera)
        assert not fit.found[[0, 2, 4]].any() and fit.calibrated and fit.used.sum() >= 8
        assert table_error_mm(fit.K, fit.T_cam_world, base.camera) < 2.0
    finally:
        env.close()


def test_gym_make_with_the_colour_stand_in_calibrates_and_finds_the_ball() -> None:
    env = gym.make(AIM, detector="colour")
    try:
        obs, info = env.reset(seed=0)
        assert find_sensor(env).fit.calibrated and info["ball_found"]
        assert np.linalg.norm(obs[:3] - env.unwrapped.truth()[0]) < 0.003
        for _ in range(3):
            env.step(np.zeros(3, np.float32))
    finally:
        env.close()


def test_scene_on_a_level_without_markers_is_refused_in_one_line() -> None:
    with pytest.raises(UserError, match="needs calibration markers"):
        perceived(EnvConfig(), colour_detector(), source="detector", calibration="scene")


def test_old_run_configs_with_nominal_still_load() -> None:
    old = asdict(rl.env_config_for(AIM)) | {"calibration": "nominal"}  # one env_config held perception's fields
    assert configs_from_dict(old)[1].calibration == "nominal"
