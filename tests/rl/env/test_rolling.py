"""The ``rolling`` level: its scene, its ids, a ball lost off the table, the intercept striker and the baselines."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rl
from rl.env.observation import AIM_LAYOUT
from rl.policies.aim_striker import AimStriker, InterceptConfig, InterceptStriker, LandingModel
from rl.policies.baselines import InterceptPusher, NoAimPusher
from rl.registry import scripted_for
from sim.levels import AIM_SCENE, LEVELS, RollingScene, rolling_spin
from tests.rl.env.episodes import play

ROLLING = "BucketStrikeRolling-Oracle-v0"


def test_the_ball_rolls_at_a_drawn_speed_along_a_path_that_stays_in_the_region() -> None:
    level, rng = RollingScene(), np.random.default_rng(0)
    draws = [level.draw(rng, AIM_SCENE) for _ in range(300)]
    v = np.array([d.ball_velocity_xyz for d in draws])
    speed = np.linalg.norm(v[:, :2], axis=1)
    assert np.all(v[:, 2] == 0) and 0.05 <= speed.min() and speed.max() <= 0.30 and speed.max() > 0.25
    for d in draws:
        assert level.in_region(d.ball_xyz) and level.in_region(d.ball_xyz + d.ball_velocity_xyz * level.keep_s)
        np.testing.assert_allclose(d.ball_spin_xyz, rolling_spin(d.ball_velocity_xyz, AIM_SCENE.ball.radius))
    headings = np.arctan2(v[:, 1], v[:, 0])
    assert np.histogram(headings, bins=4, range=(-np.pi, np.pi))[0].min() > 20  # every way, the robot's too
    again = RollingScene().draw(np.random.default_rng(0), AIM_SCENE)  # a seed gives one scene
    np.testing.assert_array_equal(again.ball_velocity_xyz, draws[0].ball_velocity_xyz)
    pinned = level.draw(rng, AIM_SCENE, {"ball_velocity_xyz": (0.5, 0.0, 0.0), "ball_xy": (0.8, 0.0)})
    np.testing.assert_array_equal(pinned.ball_velocity_xyz, [0.5, 0.0, 0.0])  # pinned: not checked
    with pytest.raises(ValueError, match="no rolling path of 9.0 s fits the region"):
        RollingScene(keep_s=9.0, max_draws=20).draw(rng, AIM_SCENE)


def test_the_rolling_spin_keeps_the_contact_point_at_rest() -> None:
    v, r = np.array([0.2, -0.1, 0.0]), 0.025
    contact = v + np.cross(rolling_spin(v, r), [0.0, 0.0, -r])
    np.testing.assert_allclose(contact, 0.0, atol=1e-12)


def test_the_ids_are_oracle_and_tracker_and_the_ball_rolls_without_slipping() -> None:
    assert ROLLING in rl.ENV_IDS and "BucketStrikeRolling-Tracker-v0" in rl.ENV_IDS
    assert "BucketStrikeRolling-Detector-v0" not in rl.ENV_IDS  # the detector alone gives no velocity
    assert LEVELS["rolling"].scene == RollingScene()
    env = gym.make(ROLLING)
    try:
        obs, _ = env.reset(seed=3)
        v0 = env.unwrapped.task.draw.ball_velocity_xyz
        np.testing.assert_allclose(obs[AIM_LAYOUT.ball_velocity], v0, atol=1e-6)  # the observation carries it
        obs, *_ = env.step(np.zeros(3, dtype=np.float32))
        # rolling, not sliding: friction would take a sliding ball to 5/7 of its speed
        assert np.linalg.norm(obs[AIM_LAYOUT.ball_velocity]) > 0.97 * np.linalg.norm(v0)
    finally:
        env.close()


def test_a_ball_that_rolls_off_the_table_before_the_strike_fails_theplay() -> None:
    env = gym.make(ROLLING)
    try:
        env.reset(seed=0, options={"ball_xy": (0.86, 0.0), "ball_velocity_xyz": (0.6, 0.0, 0.0)})
        for _ in range(env.unwrapped.config.max_steps):
            _, reward, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
            if term or trunc:
                break
        assert term and not trunc and not info["contact"] and not info["is_success"]
        assert info["steps"] < 60 and info["ball_final_xyz"][2] < AIM_SCENE.table.top_z
    finally:
        env.close()


def test_the_intercept_striker_acts_as_the_aim_striker_on_a_ball_at_rest() -> None:
    env = gym.make("BucketStrikeAim-Oracle-v0")
    try:
        model = LandingModel.load()
        aim, intercept = AimStriker.for_env(env, model), InterceptStriker.for_env(env, model)
        obs, _ = env.reset(seed=5)
        for _ in range(30):
            obs = obs.copy()
            obs[AIM_LAYOUT.ball_velocity] = 0.0
            a = aim.act(obs)
            np.testing.assert_array_equal(intercept.act(obs), a)
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                break
    finally:
        env.close()
    with pytest.raises(ValueError, match="reads the ball's velocity"):
        InterceptStriker(0.03, 1 / 60, model, rl.env.observation.PAPER_LAYOUT)


@pytest.mark.slow
def test_the_striker_intercepts_the_rolling_ball_and_the_pusher_that_waits_rarely_scores() -> None:
    env = gym.make(ROLLING)
    try:
        assert scripted_for("rolling") == (InterceptStriker, InterceptPusher)
        assert scripted_for("aim") == (AimStriker, None)
        striker = InterceptStriker.for_env(env, LandingModel.load())
        static = AimStriker.for_env(env, LandingModel.load())  # strikes where the ball was
        pusher = NoAimPusher.for_env(env, None, speed_mps=0.8)
        results = {name: [play(env, p, 100 + k)["is_success"] for k in range(20)]
                   for name, p in (("striker", striker), ("static", static), ("pusher", pusher))}
    finally:
        env.close()
    assert np.mean(results["striker"]) >= 0.9
    assert np.mean(results["static"]) <= 0.5 and np.mean(results["pusher"]) <= 0.3


def test_through_the_tracker_the_observation_carries_the_rolling_balls_velocity_from_its_second_frame() -> None:
    env = gym.make("BucketStrikeRolling-Tracker-v0", detector="colour")
    try:
        striker, errors, scored = InterceptStriker.for_env(env, LandingModel.load()), [], []
        for k in range(6):
            obs, _ = env.reset(seed=40 + k)
            for step in range(env.unwrapped.config.max_steps):
                if 1 <= step <= 3:
                    truth = env.unwrapped.truth()[2]
                    errors.append(np.linalg.norm(obs[AIM_LAYOUT.ball_velocity][:2] - truth[:2]))
                obs, _, term, trunc, info = env.step(striker.act(obs))
                if term or trunc:
                    break
            scored.append(info["is_success"])
    finally:
        env.close()
    assert np.median(errors) < 0.05 and max(errors) < 0.12  # held at rest, it would be the ball's speed
    assert np.mean(scored) >= 5 / 6


def test_the_table_barely_slows_the_rolling_ball_and_the_servo_lags_a_moving_target_by_lag_s() -> None:
    env = gym.make(ROLLING)
    try:
        base = env.unwrapped
        env.reset(seed=0, options={"ball_xy": (0.62, 0.0), "ball_velocity_xyz": (0.2, 0.0, 0.0)})
        for _ in range(30):  # 0.5 s, the arm still
            env.step(np.zeros(3, dtype=np.float32))
        assert 0.19 < base.world.velocity("ball")[0] < 0.2  # under 0.02 m/s per second: a straight path
        env.reset(seed=0, options={"ball_xy": (0.62, 0.2)})
        dt, n, v = base.robot.control_dt_s, base.robot.config.action_scale_m, 0.3
        for _ in range(25):
            env.step(np.array([0.0, -v * dt / n, 0.0], dtype=np.float32))
        lag = (base.robot.tip_xyz()[1] - base.robot.target_xyz[1]) / v
    finally:
        env.close()
    assert lag == pytest.approx(InterceptConfig().lag_s, rel=0.1)
