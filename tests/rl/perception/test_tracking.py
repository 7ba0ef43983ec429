"""Tracker mode: the detector's frames through vision's BallTracker, in the env and its vector envs."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rl
from rl import BucketStrikeEnv
from rl.env.observation import AIM_LAYOUT
from rl.perception.factory import make_perception
from rl.perception.tracking import tracker_config_for
from rl.vec.factory import make_env
from sim.levels import AIM_SCENE
from sim.randomization import preset
from tests.rl.conftest import colour_detector, perceived, vec_env

TRACKER = "BucketStrikeAim-Tracker-v0"


def _env(**overrides) -> gym.Env:  # noqa: ANN003
    return perceived(TRACKER, colour_detector(), appearance="none", calibration="frame", **overrides)


def test_the_tracker_config_restates_the_levels_world() -> None:
    t = tracker_config_for(AIM_SCENE, (0.023, 0.027))
    assert t.table_top_z == AIM_SCENE.table.top_z and t.table_x_range_m[1] == AIM_SCENE.table.x_max
    assert t.bucket_rim_z == AIM_SCENE.bucket.rim_z and t.radius_range_m == (0.023, 0.027)
    assert t.fps == pytest.approx(60.0)


def test_tracker_mode_follows_a_rolling_ball_and_fills_the_velocity_slots() -> None:
    env = _env()
    try:
        obs, info = env.reset(seed=3)
        truth = env.unwrapped.world.position("ball")
        assert info["ball_found"] and np.linalg.norm(obs[AIM_LAYOUT.ball][:2] - truth[:2]) < 0.01
        assert np.allclose(obs[AIM_LAYOUT.ball_velocity], 0.0, atol=0.05)  # at rest
        for _ in range(5):  # resting frames: the tracker locks and measures the ball's radius
            obs, *_ = env.step(np.zeros(3, np.float32))
        env.unwrapped.world.set_velocity("ball", np.array([0.0, 0.4, 0.0]))  # roll it sideways, away from the arm
        errors = []
        for _ in range(20):
            obs, *_ = env.step(np.zeros(3, np.float32))
            errors.append(np.linalg.norm(obs[AIM_LAYOUT.ball_velocity] - env.unwrapped.world.velocity("ball")))
        assert np.median(errors[-10:]) < 0.08, errors  # m/s: the tracker's velocity, not zero
        assert np.linalg.norm(obs[AIM_LAYOUT.ball][:2] - env.unwrapped.world.position("ball")[:2]) < 0.01
        assert env.perception.filters[0].state.regime == "table"
    finally:
        env.close()


@pytest.mark.parametrize("window_px", [32, 0])
def test_once_locked_only_a_window_around_the_ball_is_rendered(window_px: int) -> None:
    env = _env(window_px=window_px)
    try:
        _, info = env.reset(seed=5)
        windows = [info["window"]]
        env.unwrapped.world.set_velocity("ball", np.array([0.0, -0.5, 0.0]))  # a moving ball, away from the arm
        errors = []
        for _ in range(20):
            obs, _, term, trunc, info = env.step(np.zeros(3, np.float32))
            windows.append(info["window"])
            errors.append(np.linalg.norm(obs[AIM_LAYOUT.ball][:2] - env.unwrapped.world.position("ball")[:2]))
        assert not windows[0]  # the reset's frame is the full one
        if window_px:
            assert sum(windows) >= 17, windows  # the fast path from the frame after the lock on
        else:
            assert not any(windows)
        assert np.median(errors) < 0.004, errors  # metres: the window loses no accuracy
        assert env.perception.filters[0].state.found
    finally:
        env.close()


def test_detector_mode_leaves_the_velocity_slots_zero() -> None:
    env = _env(source="detector")
    try:
        env.reset(seed=3)
        env.unwrapped.world.set_velocity("ball", np.array([0.0, 0.4, 0.0]))
        for _ in range(5):
            obs, *_ = env.step(np.zeros(3, np.float32))
        assert np.all(obs[AIM_LAYOUT.ball_velocity] == 0.0)
    finally:
        env.close()


def test_tracker_mode_runs_in_a_batched_vector_env() -> None:
    venv = vec_env(TRACKER, 2, 0, "dummy", colour_detector(), appearance="none", calibration="frame")
    try:
        obs = venv.reset()
        for _ in range(3):
            obs, *_ = venv.step(np.zeros((2, 3), np.float32))
        assert all(info["window"] for info in venv.step(np.zeros((2, 3), np.float32))[3])  # the fast path
        filters = venv.perception.filters
        assert [type(f).__name__ for f in filters] == ["TrackerFilter"] * 2
        assert all(f.state is not None and f.state.regime == "table" for f in filters)
        assert np.all(np.abs(obs[:, AIM_LAYOUT.ball_velocity]) < 0.05)
    finally:
        venv.close()


def test_rl_bench_times_tracker_mode_on_a_rolling_ball() -> None:
    from rl.evaluation.timing import bench_tracker

    rate, share = bench_tracker(2, "colour", 32, vec="dummy", steps_per_env=10)
    assert rate > 0 and share >= 0.8  # after the first frames, only windows
    assert bench_tracker(2, "colour", 0, vec="dummy", steps_per_env=5)[1] == 0.0


def test_the_tracked_path_of_a_recorded_strike_follows_the_simulators() -> None:
    from rl import Recorder, ScriptedStriker
    from rl.perception.tracking import track_frames

    env = Recorder(BucketStrikeEnv(rl.env_config_for("BucketStrike-Oracle-v0")), frames=True,
                   detector=colour_detector())
    try:
        obs, _ = env.reset(seed=2, options={"ball_y_m": 0.03})
        policy = ScriptedStriker(env.unwrapped.config.robot.action_scale_m, env.unwrapped.scene.physics.control_dt_s)
        done = False
        while not done:
            obs, _, term, trunc, _ = env.step(policy.predict(obs)[0])
            done = term or trunc
        trace = env.trace
        cam = env.unwrapped.camera
        tracked = track_frames(trace["detections"], trace["frames"], cam.K, cam.T_cam_world, env.unwrapped.scene)
    finally:
        env.close()
    truth = np.asarray(trace["ball_xyz"])[-len(tracked):]
    err = np.linalg.norm(np.asarray(tracked)[:, :2] - truth[:, :2], axis=1)
    assert len(tracked) >= 10 and np.nanmedian(err) < 0.01  # metres, mostly on the table


def test_rl_bench_times_the_tracking_step_against_the_same_physics() -> None:
    from rl.evaluation.timing import bench_tracking_step

    ms, share = bench_tracking_step(2, "colour", 32, repeats=1)
    assert 0.0 < ms < 1000.0 and share >= 0.8  # rendering and detecting cost more than not


def test_rl_bench_profile_splits_a_tracker_mode_step_into_its_stages(tmp_path) -> None:
    from rl.evaluation.bench_profile import STAGES, profile_tracking_step

    prof = profile_tracking_step(2, "colour", 32, steps_per_env=6, out=tmp_path)
    stages = prof["stages_ms"]
    assert set(stages) == set(STAGES) and prof["frames"] == 12
    # the colour stand-in has no network; rendering, the filter and the physics all take time
    assert stages["network (input, forward, softmax)"] == 0.0
    assert min(stages["render (TinyRenderer)"], stages["tracker filter"], stages["physics (sim.World.step)"]) > 0
    assert sum(stages.values()) < prof["profiled_ms"] and prof["nested_stages"] == []  # they add up
    assert "compositor.py" in (tmp_path / "profile.txt").read_text()


def test_nested_profile_stages_are_found() -> None:
    import cProfile
    import pstats

    from rl.evaluation import bench_profile

    def _render() -> None:  # named as the render stage's function, here calling the filter's
        update()

    def update() -> None:
        sum(range(1000))

    profiler = cProfile.Profile()
    profiler.runcall(_render)
    stages = dict(bench_profile.STAGES)
    try:
        bench_profile.STAGES.clear()
        bench_profile.STAGES.update({"render": (__file__, "_render"), "filter": (__file__, "update")})
        assert bench_profile.nested_stages(pstats.Stats(profiler)) == [("filter", "render")]
    finally:
        bench_profile.STAGES.clear()
        bench_profile.STAGES.update(stages)


def test_rl_bench_profile_needs_tracker_mode() -> None:
    from armstrike import UserError
    from rl.evaluation.bench import BenchArgs, bench

    with pytest.raises(UserError, match="--tracker"):
        bench(BenchArgs(profile=True))


def test_the_tracker_is_told_the_worlds_ball_radius_whatever_the_looks_radii() -> None:
    looks = replace(preset("full"), ball_radii=(0.023, 0.027))  # datagen's radii; the env keeps its ball
    spec = rl.resolve_spec(TRACKER, colour_detector(), looks=looks)
    env = make_env(spec)
    try:
        r = AIM_SCENE.ball.radius
        assert env.get_wrapper_attr("perception").filters[0].config.radius_range_m == (r, r)  # type: ignore[attr-defined]
    finally:
        env.close()


def test_tracker_mode_uses_the_noise_fitted_to_its_detector() -> None:
    def perception(detector: Any) -> Any:
        spec = rl.resolve_spec(TRACKER, detector)  # reads the detector's tracker_noise
        return make_perception(spec.perception, AIM_SCENE, AIM_LAYOUT, spec.detector)

    detector = colour_detector()
    plain = perception(detector)
    detector.tracker_noise = {"sigma_uv_px": 0.7, "radius_px_scale": 0.98}  # as vision fit-tracker writes
    fitted = perception(detector)
    assert plain.filters[0].config.sigma_uv_px == tracker_config_for(AIM_SCENE).sigma_uv_px
    assert (fitted.filters[0].config.sigma_uv_px, fitted.filters[0].config.radius_px_scale) == (0.7, 0.98)


def test_the_trackers_contacts_come_from_the_levels_world() -> None:
    slippery = replace(AIM_SCENE, ball=replace(AIM_SCENE.ball, lateral_friction=0.3, restitution=0.5))
    cfg = tracker_config_for(slippery)
    assert cfg.slide_decel_mps2 == pytest.approx(0.3 * AIM_SCENE.table.lateral_friction * 9.81)
    assert cfg.rim_restitution == pytest.approx(0.5 * AIM_SCENE.bucket.restitution)
    assert cfg.rim_friction == pytest.approx(0.3 * AIM_SCENE.bucket.lateral_friction)
    assert cfg.bucket_wall_thickness_m == AIM_SCENE.bucket.wall_thickness
