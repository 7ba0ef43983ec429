"""Batched evaluation episodes and the Wilson interval."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from rl import BucketStrikeEnv, EnvConfig, ScriptedStriker
from rl.evaluation.evaluate import summarise
from rl.evaluation.rollouts import run_episodes, wilson_interval
from rl.perception.config import PerceptionConfig
from rl.policies.aim_striker import AimStriker, LandingModel
from tests.rl.conftest import CountingDetector, colour_detector, vec_env


def test_wilson_interval_matches_known_values() -> None:
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(300, 300)
    assert hi == 1.0 and lo == pytest.approx(0.98736, abs=1e-4)
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def _striker() -> ScriptedStriker:
    env = BucketStrikeEnv()
    striker = ScriptedStriker.for_env(env)
    env.close()
    return striker


@pytest.mark.slow
def test_run_episodes_is_paired_and_counts_every_episode() -> None:
    striker = _striker()
    runs = []
    for n_envs in (3, 2):
        venv = vec_env(EnvConfig(), n_envs, seed=0, vec="dummy")
        runs.append(run_episodes(venv, striker, 7, seed=5, options={"ball_y_range_m": 0.1}))
        venv.close()
    a, b = runs
    assert len(a) == len(b) == 7
    assert [r.ball_start_y_m for r in a] == [r.ball_start_y_m for r in b]  # episode j, same start
    assert len({r.ball_start_y_m for r in a}) == 7
    s = summarise(a)
    assert s["episodes"] == 7 and s["success_rate"] == 1.0 and s["contact_rate"] == 1.0
    assert s["ci_low"] < 1.0 == s["ci_high"]


def test_every_episode_of_an_evaluation_is_the_same_whatever_the_number_of_envs() -> None:
    # With one env episode 4 followed episodes 0-3, with two it followed 0 and 2; it ended
    # 2e-17 m apart while Bullet's broadphase kept stale pairs.
    with gym.make("BucketStrikeAim-Oracle-v0") as env:
        striker = AimStriker.for_env(env, LandingModel.load())
    runs = []
    for n_envs in (1, 2):
        venv = vec_env("BucketStrikeAim-Oracle-v0", n_envs, seed=0, vec="dummy")
        runs.append(run_episodes(venv, striker, 5, seed=0))
        venv.close()
    assert runs[0] == runs[1]  # every field, floats to the bit


@pytest.mark.slow
def test_batched_detection_gives_the_same_episodes_as_one_env_per_process() -> None:
    striker = _striker()
    cfg, seeing = EnvConfig(), PerceptionConfig(source="detector")
    det = CountingDetector()
    batched = vec_env(cfg, 2, seed=0, vec="dummy", detector=det, perception=seeing)
    a = run_episodes(batched, striker, 4, seed=9, options={"ball_y_range_m": 0.1})
    batched.close()
    one_each = vec_env(cfg, 2, seed=0, vec="subproc", detector=colour_detector(), perception=seeing)
    b = run_episodes(one_each, striker, 4, seed=9, options={"ball_y_range_m": 0.1})
    one_each.close()
    assert [(r.ball_start_y_m, r.steps, r.success) for r in a] == [(r.ball_start_y_m, r.steps, r.success) for r in b]
    # DummyVecEnv keeps rewards as float32, SubprocVecEnv as float64
    np.testing.assert_allclose([r.reward for r in a], [r.reward for r in b], rtol=1e-6)
    assert det.frames > 4 * 10 and det.batch_calls < det.frames


def test_a_failed_episode_says_how_it_failed() -> None:
    from rl.evaluation.rollouts import EpisodeResult

    def ended(xy, **kw) -> EpisodeResult:  # noqa: ANN001, ANN003
        base = {"success": False, "contact": True, "reward": 0.0, "steps": 30, "ball_start_y_m": 0.0,
                "ball_final_xyz": (*xy, -0.2), "detector_misses": 0, "ball_start_xyz": (0.7, 0.0, 0.0),
                "bucket_xyz": (1.0, 0.0, -0.08)} | kw
        return EpisodeResult(**base)

    assert ended((0.93, 0.01)).failure(0.05) == "short"
    assert ended((1.20, -0.02)).failure(0.05) == "long"
    assert ended((1.01, 0.12)).failure(0.05) == "wide"
    assert ended((1.0, 0.0), success=True).failure(0.05) is None
    assert ended((0.7, 0.0), contact=False).failure(0.05) == "no contact"
    assert ended((0.7, 0.0), contact=False, fouled=True).failure(0.05) == "fouled"
