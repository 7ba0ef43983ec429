"""The BucketStrike env: checkers, seeding, action/IK, contact and success, detector misses."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rl
from rl import ENV_IDS, BucketStrikeEnv, EnvConfig, ScriptedStriker
from rl.env.observation import PAPER_LAYOUT
from rl.policies.aim_striker import LandingModel
from rl.registry import scripted_for
from sim.robot import RobotConfig
from tests.rl.conftest import colour_detector

BALL, TIP, BUCKET, OBS_DIM = PAPER_LAYOUT.ball, PAPER_LAYOUT.tip, PAPER_LAYOUT.bucket, PAPER_LAYOUT.size


def _make(env_id: str) -> gym.Env:
    kwargs = {"detector": colour_detector()} if "Oracle" not in env_id else {}
    return gym.make(env_id, **kwargs)


def test_env_ids_are_registered_on_import() -> None:
    assert ENV_IDS[:4] == ["BucketStrike-Oracle-v0", "BucketStrike-Detector-v0", "BucketStrikePaper-Oracle-v0",
                           "BucketStrikePaper-Detector-v0"]
    assert set(ENV_IDS) <= set(gym.registry)
    assert rl.perception_config_for("BucketStrike-Detector-v0").source == "detector"
    assert rl.env_config_for("BucketStrikePaper-Oracle-v0").ball_y_range_m == 0.005


def _rollout(env_id: str, seed: int, n: int = 40) -> np.ndarray:
    env = _make(env_id)
    rng = np.random.default_rng(seed)
    out = []
    try:
        obs, _ = env.reset(seed=seed)
        out.append(obs)
        for _ in range(n):
            obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
            out.append(np.append(obs, r))
            if term or trunc:
                obs, _ = env.reset()
                out.append(obs)
    finally:
        env.close()
    return np.concatenate(out)


@pytest.mark.parametrize("env_id", ["BucketStrike-Oracle-v0", "BucketStrike-Detector-v0"])
def test_seeded_episodes_replay_identically(env_id: str) -> None:
    a, b = _rollout(env_id, 7), _rollout(env_id, 7)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _rollout(env_id, 8))


def _striker_episode(env: gym.Env, level: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Every observation and reward of the level's scripted striker's episode from ``seed``."""
    policy = (ScriptedStriker.for_env(env) if level == "paper" else
              scripted_for(level)[0].for_env(env, LandingModel.load()))
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for _ in range(env.unwrapped.config.max_steps):
        obs, reward, term, trunc, _ = env.step(policy.predict(obs)[0])
        observations.append(obs)
        rewards.append(reward)
        if term or trunc:
            break
    return np.array(observations), np.array(rewards)


@pytest.mark.parametrize(("env_id", "level"), [("BucketStrike-Oracle-v0", "paper"), ("BucketStrikeAim-Oracle-v0", "aim"),
                                               ("BucketStrikeRolling-Oracle-v0", "rolling"),
                                               ("BucketStrikeObstacles-Oracle-v0", "obstacles")])
def test_an_episode_depends_on_its_seed_and_not_on_the_episodes_the_env_ran_before(env_id: str, level: str) -> None:
    # Seeds 7 and 8 of aim and 8 of rolling came out otherwise after other episodes (rewards
    # about 1e-14 apart, positions more), while Bullet's broadphase kept stale pairs.
    seeds = [6, 7, 8]
    alone = {}
    for seed in seeds:
        with gym.make(env_id) as env:
            alone[seed] = _striker_episode(env, level, seed)
    with gym.make(env_id) as env:
        for seed in [*seeds, *reversed(seeds)]:  # each after the others, 8 after itself
            observations, rewards = _striker_episode(env, level, seed)
            np.testing.assert_array_equal(observations, alone[seed][0], err_msg=f"seed {seed}")
            np.testing.assert_array_equal(rewards, alone[seed][1], err_msg=f"seed {seed}")


def _frames(env: BucketStrikeEnv, seed: int, px: int) -> list[bytes]:
    """The frames of a striker-and-random episode from ``seed`` at ``px`` px, as a perceiving env draws them."""
    obs, _ = env.reset(seed=seed)
    striker, rng, frames = ScriptedStriker.for_env(env), np.random.default_rng(seed), []
    for t in range(env.config.max_steps):
        frames.append(env.render_frame(px=px).tobytes())
        obs, _, term, trunc, _ = env.step(striker.act(obs) if t % 2 else rng.uniform(-1, 1, 3).astype(np.float32))
        if term or trunc:
            break
    return frames


@pytest.mark.slow
def test_a_perceiving_envs_frames_depend_on_the_seed_and_not_on_what_it_drew_before() -> None:
    # TinyRenderer normalises a shape's normals each time it draws it, which put a one-level
    # trace of earlier shards in datasets; the env draws the static scene once an episode and
    # the arm and ball each frame, with the looks of each reset
    from rl.registry import env_config_for, task_for
    from sim.randomization import load_randomization

    def make() -> BucketStrikeEnv:
        return BucketStrikeEnv(env_config_for("BucketStrikeAim-Oracle-v0"), task=task_for("BucketStrikeAim-Oracle-v0"),
                               looks=load_randomization("full"))

    seeds = list(range(500, 512))
    env = make()
    after = {seed: _frames(env, seed, 96) for seed in seeds}
    env.close()
    for seed in seeds[-3:]:
        fresh = make()
        assert _frames(fresh, seed, 96) == after[seed], f"seed {seed}"
        fresh.close()


def test_reset_draws_the_ball_start_in_the_requested_range() -> None:
    env = BucketStrikeEnv()
    ys = [env.reset(seed=s, options={"ball_y_range_m": 0.02})[1]["ball_start_xyz"][1] for s in range(30)]
    assert max(np.abs(ys)) <= 0.02 and np.std(ys) > 0.003
    obs, info = env.reset(seed=0, options={"ball_y_m": 0.07})
    np.testing.assert_allclose(obs[BALL], [0.8, 0.07, 0.0], atol=1e-6)
    np.testing.assert_allclose(env.world.position("ball"), [0.8, 0.07, 0.0], atol=1e-9)
    np.testing.assert_allclose(obs[TIP], env.scene.start_tip_xyz, atol=1e-4)
    assert obs.shape == (OBS_DIM,)
    env.close()


def test_bucket_jitter_moves_the_bucket_and_the_observation_follows() -> None:
    env = BucketStrikeEnv(EnvConfig(bucket_jitter_m=0.03))
    obs, _ = env.reset(seed=3)
    moved = env.world.position("bucket")
    assert np.linalg.norm(moved[:2] - np.array([0.97, 0.0])) > 1e-4
    np.testing.assert_allclose(obs[BUCKET][:2], moved[:2], atol=1e-6)
    env.close()


def test_action_moves_the_commanded_tip_by_at_most_n_per_axis() -> None:
    env = BucketStrikeEnv()
    env.reset(seed=0)
    start = env.robot.target_xyz.copy()
    env.step(np.array([5.0, -5.0, 0.5], dtype=np.float32))  # clipped to [-1, 1]
    n = env.robot.config.action_scale_m
    np.testing.assert_allclose(env.robot.target_xyz - start, [n, -n, 0.5 * n], atol=1e-12)
    env.close()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_action_is_refused_and_the_episode_goes_on_unchanged(bad: float) -> None:
    env = gym.make("BucketStrikeAim-Oracle-v0")
    try:
        obs, _ = env.reset(seed=0)
        base = env.unwrapped
        target, steps = base.robot.target_xyz.copy(), base.steps
        with pytest.raises(ValueError, match=r"^action \[.*\] is not finite: give 3 finite numbers in \[-1, 1\]"):
            env.step(np.array([bad, 0.0, 0.0], dtype=np.float32))
        assert np.array_equal(base.robot.target_xyz, target) and base.steps == steps
        assert np.array_equal(base.observation(*base.truth()), obs)  # nothing moved
        obs, reward, *_ = env.step(np.array([0.5, 0.0, 0.0], dtype=np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    finally:
        env.close()


def test_an_unreachable_target_is_clamped_and_flagged_never_nan() -> None:
    env = BucketStrikeEnv(EnvConfig(robot=RobotConfig(workspace_max_xyz=(2.0, 0.25, 0.3))), ball_y_range_m=0.0)
    env.reset(seed=0, options={"ball_y_m": 0.2})  # the ball out of the bat's way
    flags = []
    for _ in range(60):
        obs, _, term, trunc, info = env.step(np.array([1.0, -1.0, 1.0], dtype=np.float32))
        flags.append(info["ik_clamped"])
        assert np.all(np.isfinite(obs))
        if term or trunc:
            break
    assert not flags[0] and any(flags)
    env.close()


def _drive_to(env: BucketStrikeEnv, goal: np.ndarray, steps: int) -> dict:
    info: dict = {}
    for _ in range(steps):
        a = np.clip((goal - env.robot.target_xyz) / env.robot.config.action_scale_m, -1, 1)
        _, _, term, trunc, info = env.step(a.astype(np.float32))
        assert not (term or trunc)
    return info


@pytest.mark.slow
def test_a_hand_made_strike_makes_contact_and_lands_in_the_bucket() -> None:
    env = BucketStrikeEnv()
    env.reset(seed=0, options={"ball_y_m": 0.0})
    info = _drive_to(env, np.array([0.74, 0.0, 0.0]), 30)
    assert not info["contact"] and not info["is_success"]
    for _ in range(40):  # push through the ball at 0.6 m/s
        _, r, term, trunc, info = env.step(np.array([0.6 / 60 / env.robot.config.action_scale_m, 0, 0], np.float32))
        if term or trunc:
            break
    assert term and info["contact"] and info["is_success"]
    assert r > 5.0  # the success bonus minus a small final distance
    final = info["ball_final_xyz"]
    assert abs(final[0] - 0.97) < 0.06 and final[2] < env.scene.bucket.rim_z
    with pytest.raises(RuntimeError):
        env.step(np.zeros(3, np.float32))
    env.close()


def test_aim_matters_a_straight_strike_from_the_side_misses_the_bucket() -> None:
    env = BucketStrikeEnv()
    env.reset(seed=0, options={"ball_y_m": 0.1})
    _drive_to(env, np.array([0.74, 0.1, 0.0]), 30)
    for _ in range(40):  # along +x, not towards the bucket
        _, r, term, _, info = env.step(np.array([0.33, 0, 0], np.float32))
        if term:
            break
    assert term and info["contact"] and not info["is_success"]
    assert abs(info["ball_final_xyz"][1] - 0.1) < 0.02 and r < 0.0
    env.close()


def test_a_soft_touch_leaves_the_ball_on_the_table_and_scores_low() -> None:
    env = BucketStrikeEnv()
    env.reset(seed=0, options={"ball_y_m": 0.0})
    _drive_to(env, np.array([0.76, 0.0, 0.0]), 30)
    for _ in range(40):
        _, r, term, _, info = env.step(np.array([0.05, 0, 0], np.float32))  # 1.5 mm per step
        if term:
            break
    assert term and info["contact"] and not info["is_success"]
    assert info["ball_final_xyz"][2] > env.scene.table.top_z  # still on the table
    assert r < -0.5
    env.close()


def test_an_episode_without_contact_is_truncated_at_max_steps() -> None:
    env = BucketStrikeEnv(EnvConfig(max_steps=12))
    env.reset(seed=0)
    for _ in range(12):
        _, r, term, trunc, info = env.step(np.zeros(3, np.float32))
        assert r < 0.0 and not term
    assert trunc and info["steps"] == 12 and not info["contact"]
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("y", [0.0, 0.1, -0.1])
def test_the_scripted_striker_succeeds(y: float) -> None:
    env = BucketStrikeEnv()
    striker = ScriptedStriker.for_env(env)
    obs, _ = env.reset(seed=1, options={"ball_y_m": y})
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(striker.act(obs))
        done = term or trunc
    assert info["is_success"] and info["contact"] and info["steps"] < 40
    env.close()


@pytest.mark.slow
def test_settling_in_the_bucket_gives_the_same_outcome_as_the_early_stop() -> None:
    outcomes = []
    for settle in (False, True):
        env = BucketStrikeEnv(EnvConfig(rollout=rl.RolloutConfig(settle_in_bucket=settle)))
        striker = ScriptedStriker.for_env(env)
        res = []
        for y in (0.0, 0.05, -0.1):
            obs, _ = env.reset(seed=2, options={"ball_y_m": y})
            done = False
            while not done:
                obs, _, term, trunc, info = env.step(striker.act(obs))
                done = term or trunc
            res.append(info["is_success"])
        outcomes.append(res)
        env.close()
    assert outcomes[0] == outcomes[1] == [True, True, True]
