"""Batched evaluation episodes and the Wilson interval."""

from __future__ import annotations

import pytest

from rl import BucketStrikeEnv, ScriptedStriker
from rl.evaluate import summarise
from rl.rollouts import run_episodes, wilson_interval


def test_wilson_interval_matches_known_values() -> None:
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(300, 300)
    assert hi == 1.0 and lo == pytest.approx(0.98736, abs=1e-4)
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_run_episodes_is_paired_and_counts_every_episode() -> None:
    envs = [BucketStrikeEnv() for _ in range(3)]
    striker = ScriptedStriker(envs[0].config.action_scale_m, 4 / 240)
    a = run_episodes(envs, striker, 7, seed=5, options={"ball_y_range_m": 0.1})
    b = run_episodes(envs[:2], striker, 7, seed=5, options={"ball_y_range_m": 0.1})
    for e in envs:
        e.close()
    assert len(a) == len(b) == 7
    assert sorted(r.ball_start_y_m for r in a) == sorted(r.ball_start_y_m for r in b)
    s = summarise(a)
    assert s["episodes"] == 7 and s["success_rate"] == 1.0 and s["contact_rate"] == 1.0
    assert s["ci_low"] < 1.0 == s["ci_high"]


def test_batched_detection_gives_the_same_episodes_as_in_process_detection() -> None:
    from rl import EnvConfig
    from tests.rl.conftest import CountingDetector, colour_detector

    cfg = EnvConfig(source="detector")
    striker = ScriptedStriker(cfg.action_scale_m, 4 / 240)
    in_process = [BucketStrikeEnv(cfg, detector=colour_detector()) for _ in range(2)]
    deferred = [BucketStrikeEnv(cfg) for _ in range(2)]
    det = CountingDetector()
    a = run_episodes(in_process, striker, 4, seed=9, options={"ball_y_range_m": 0.1})
    b = run_episodes(deferred, striker, 4, seed=9, options={"ball_y_range_m": 0.1}, detector=det)
    for e in in_process + deferred:
        e.close()
    key = sorted((r.ball_start_y_m, r.steps, r.success, r.reward) for r in a)
    assert key == sorted((r.ball_start_y_m, r.steps, r.success, r.reward) for r in b)
    assert det.frames > 4 * 10 and det.batch_calls < det.frames
