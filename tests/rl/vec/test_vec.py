"""Perception through its VecEnvWrapper (rl.perception.wrappers.PerceptionVecEnv), batched and as a batch of one."""

from __future__ import annotations

import numpy as np
import pytest

from rl import EnvConfig
from rl.env.observation import PAPER_LAYOUT
from rl.perception.config import EstimateNoise
from rl.vec.factory import child_seeds
from tests.rl.conftest import BlindToBall, CountingDetector, perceived, vec_env

BALL = PAPER_LAYOUT.ball


def test_one_batched_detect_per_step_fills_observations_and_terminal_observations() -> None:
    det = CountingDetector()
    venv = vec_env(EnvConfig(max_steps=6), 2, seed=0, vec="dummy", detector=det, source="detector")
    try:
        obs = venv.reset()
        assert det.batch_calls == 1 and det.frames == 2
        worlds = venv.env_method("get_wrapper_attr", "world")
        for i in range(2):
            assert np.linalg.norm(obs[i][BALL] - worlds[i].position("ball")) < 0.005
        saw_done = False
        for step in range(8):
            before = [w.position("ball") for w in worlds]
            obs, _, dones, infos = venv.step(np.zeros((2, 3), np.float32))
            assert det.batch_calls == 2 + step
            assert all("view" not in i for i in infos) and all(i["ball_found"] for i in infos)
            if dones.any():
                saw_done = True
                i = int(np.argmax(dones))
                term = infos[i]["terminal_observation"]
                # the terminal frame shows the old episode's ball, obs the new episode's
                assert np.linalg.norm(term[BALL] - before[i]) < 0.005
                assert np.linalg.norm(obs[i][BALL] - worlds[i].position("ball")) < 0.005
                assert det.frames == 2 + 2 * (step + 1) + int(dones.sum())
        assert saw_done
    finally:
        venv.close()


def test_a_blind_detector_keeps_the_prior_and_flags_the_miss() -> None:
    venv = vec_env(EnvConfig(), 2, seed=1, vec="dummy", detector=BlindToBall(), source="detector")
    try:
        obs = venv.reset()
        obs, _, _, infos = venv.step(np.ones((2, 3), np.float32))
        assert not any(i["ball_found"] for i in infos) and all(i["bucket_found"] for i in infos)
        np.testing.assert_allclose(obs[:, BALL], [[0.8, 0.0, 0.0]] * 2, atol=1e-6)
    finally:
        venv.close()


def test_detect_every_k_steps_detects_less_and_keeps_the_estimate() -> None:
    det = CountingDetector()
    venv = vec_env(EnvConfig(max_steps=50), 2, seed=2, vec="dummy", detector=det, source="detector", detect_every=4)
    try:
        venv.reset()
        worlds = venv.env_method("get_wrapper_attr", "world")
        for _ in range(8):
            obs, _, dones, infos = venv.step(np.zeros((2, 3), np.float32))
            assert not dones.any()
            for i in range(2):
                assert np.linalg.norm(obs[i][BALL] - worlds[i].position("ball")) < 0.005
        assert det.frames == 2 + 2 * 2  # the resets, then steps 4 and 8
    finally:
        venv.close()


@pytest.mark.parametrize(("source", "kwargs"), [
    ("detector", dict(noise=EstimateNoise(ball_sigma_m=0.01, bucket_bias_m=0.004), latency_frames=1)),
    ("tracker", dict(detect_every=2)),
    ("oracle", dict(noise=EstimateNoise(ball_bias_m=0.01))),
])
def test_one_env_is_a_batch_of_one(source: str, kwargs: dict) -> None:
    """gymnasium.make's env (a batch of one) and env i of a batched vector env see the same:
    observations, terminal observations, rewards and flags, bit for bit, the estimate noise
    and the episodes' resets included."""
    env_id = "BucketStrikeAim-Oracle-v0" if source == "oracle" else f"BucketStrikeAim-{source.title()}-v0"
    detector = None if source == "oracle" else "colour"
    venv = vec_env(env_id, 2, seed=4, vec="dummy", detector=detector, max_steps=5, **kwargs)
    singles = [perceived(env_id, detector, max_steps=5, **kwargs) for _ in range(2)]
    rng = np.random.default_rng(0)
    try:
        obs = venv.reset()
        for i, (env, seed) in enumerate(zip(singles, child_seeds(4, 2), strict=True)):
            env.reset(seed=seed)  # as the vector env's thunks do; its reset continues the generator
            np.testing.assert_array_equal(env.reset()[0], obs[i])
        for _ in range(12):
            actions = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
            obs, rewards, dones, infos = venv.step(actions)
            for i, env in enumerate(singles):
                o, r, terminated, truncated, info = env.step(actions[i])
                assert np.float32(r) == rewards[i] and (terminated or truncated) == dones[i]
                assert info["ball_found"] == infos[i]["ball_found"] and "sight" not in info
                if dones[i]:
                    np.testing.assert_array_equal(o, infos[i]["terminal_observation"])
                    o, _ = env.reset()
                np.testing.assert_array_equal(o, obs[i])
    finally:
        venv.close()
        for env in singles:
            env.close()
