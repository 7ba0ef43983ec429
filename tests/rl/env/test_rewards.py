"""The paper's two-phase reward and the aiming term, as pure functions."""

from __future__ import annotations

import numpy as np
import pytest

from rl.env.config import EnvConfig, RewardConfig
from rl.env.core import BucketStrikeEnv
from rl.env.rewards import aim_distance, phase1_reward, phase2_reward, strike_direction

BALL = np.array([0.8, 0.05, 0.0])
BUCKET = np.array([0.97, 0.0, -0.04])


def test_phase1_penalty_grows_with_distance_and_step_size() -> None:
    cfg = RewardConfig()
    near = phase1_reward(BALL - [0.05, 0, 0], BALL, BUCKET, 0.01, cfg)
    far = phase1_reward(BALL - [0.30, 0, 0], BALL, BUCKET, 0.01, cfg)
    big_step = phase1_reward(BALL - [0.05, 0, 0], BALL, BUCKET, 0.03, cfg)
    assert far < near < 0.0 and big_step < near
    assert near == pytest.approx(-0.1 * 0.05 - 0.1 * 0.01)


def test_phase2_falls_with_the_final_distance_and_pays_the_bonus() -> None:
    cfg = RewardConfig()
    inside = phase2_reward(BUCKET + [0.01, 0, -0.05], BUCKET, True, cfg)
    near_miss = phase2_reward(BUCKET + [0.08, 0, -0.2], BUCKET, False, cfg)
    far_miss = phase2_reward(BUCKET + [0.5, 0.2, -0.2], BUCKET, False, cfg)
    assert inside > near_miss > far_miss
    assert inside == pytest.approx(10.0 - 0.1)


def test_aim_distance_is_zero_on_the_line_behind_the_ball_and_only_counts_with_line_shaping() -> None:
    d = strike_direction(BALL, BUCKET)
    assert np.linalg.norm(d) == pytest.approx(1.0) and d[2] == 0.0
    assert aim_distance(BALL - 0.07 * d, BALL, BUCKET) == pytest.approx(0.0, abs=1e-12)
    side = BALL - 0.07 * d + np.array([-d[1], d[0], 0.0]) * 0.02
    assert aim_distance(side, BALL, BUCKET) == pytest.approx(0.02)
    assert aim_distance(BALL + 0.05 * d, BALL, BUCKET) == pytest.approx(0.05)  # in front of the ball
    paper, aim = RewardConfig(), RewardConfig(shaping="line")
    assert phase1_reward(side, BALL, BUCKET, 0.0, aim) < phase1_reward(side, BALL, BUCKET, 0.0, paper)
    on_line = BALL - 0.07 * d
    assert phase1_reward(on_line, BALL, BUCKET, 0.0, aim) == pytest.approx(
        phase1_reward(on_line, BALL, BUCKET, 0.0, paper))


def test_no_contact_final_charges_a_never_struck_ball_its_miss() -> None:
    rewards = {}
    for flag in (False, True):
        env = BucketStrikeEnv(EnvConfig(task="aim", max_steps=3, reward=RewardConfig(no_contact_final=flag)))
        try:
            env.reset(seed=4)
            for _ in range(3):
                _, r, terminated, truncated, info = env.step(np.zeros(3, np.float32))
            assert truncated and not terminated and not info["contact"]
            miss = float(np.linalg.norm(info["ball_final_xyz"][:2] - info["bucket_xyz"][:2]))
            rewards[flag] = (r, miss)
        finally:
            env.close()
    (plain, miss), (charged, _) = rewards[False], rewards[True]
    assert charged == pytest.approx(plain - RewardConfig().final_dist_weight * miss)
    assert miss > 0.1
