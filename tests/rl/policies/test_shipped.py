"""The policies committed under ``rl/models/``, three seeds of PPO for each of the ``aim``,
``obstacles`` and ``rolling`` levels (and, under ``rl/models/state/``, the stage from the state
that the ones trained through perception started from): small, pickle-free, each recording the
run that trained it within the 3 M-step budget, and still striking on today's level (a change to
the world or the robot that breaks them fails here, as the landing model's geometry test does
for the striker)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rl.evaluation.rollouts import run_episodes
from rl.policies.format import load_policy, read_policy
from rl.spec import resolve_spec
from rl.vec.factory import make_vec_env

MODELS = Path(__file__).parents[3] / "rl" / "models"
LEVELS = {"aim": "BucketStrikeAim", "obstacles": "BucketStrikeObstacles", "rolling": "BucketStrikeRolling"}
SHIPPED = sorted(p for level in LEVELS for p in MODELS.glob(f"{level}_*_s*.json"))
STATE_STAGE = sorted(p for level in LEVELS for p in (MODELS / "state").glob(f"{level}_*_s*.json"))


@pytest.mark.parametrize("level", LEVELS)
def test_three_seeds_of_ppo_are_shipped(level: str) -> None:
    assert [p.name for p in SHIPPED if p.name.startswith(f"{level}_ppo_")] == [f"{level}_ppo_s{s}.json"
                                                                              for s in range(3)]


@pytest.mark.parametrize("path", STATE_STAGE, ids=lambda p: p.stem)
def test_a_policy_through_perception_starts_from_its_state_stage(path: Path) -> None:
    """The state stage kept beside a shipped policy is the one that policy's run started from: its
    steps are the shipped run's ``init_timesteps``, and it learned from the state."""
    shipped = read_policy(MODELS / path.name)[0]["run"]
    stage = read_policy(path)[0]
    assert stage["run"]["env_id"].endswith("-Oracle-v0") and not shipped["env_id"].endswith("-Oracle-v0")
    assert shipped["init_timesteps"] == stage["num_timesteps"] and shipped["seed"] == stage["run"]["seed"]


@pytest.mark.parametrize("path", SHIPPED + STATE_STAGE, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_a_shipped_policy_is_small_pickle_free_and_says_how_it_was_trained(path: Path) -> None:
    meta, tensors = read_policy(path)  # checks the SHA-256 of the weights
    assert path.stat().st_size + path.with_suffix(".safetensors").stat().st_size < 1_000_000
    assert not any(k.startswith("optimizer.") for k in tensors)
    assert not path.with_suffix(".zip").exists()  # nothing to unpickle
    run = meta["run"]
    prefix, source = run["env_id"].removesuffix("-v0").rsplit("-", 1)
    assert prefix == LEVELS[path.stem.split("_")[0]] and run["cpu"] and run["commit"]
    if source != "Oracle":  # trained through perception: which one, down to the detector's weights
        assert run["perception"]["source"] == source.lower() and run["perception"]["calibration"] == "scene"
        assert len(run["detectors"]["detector"]["weights_sha256"]) == 64 and run["init_timesteps"] > 0
    # a checkpoint's export keeps the run's wall time apart (it covers the run's steps, not the checkpoint's)
    assert run["timesteps"] == meta["num_timesteps"] and (run["wall_time_s"] or run["run_wall_time_s"]) > 0
    assert f"_s{run['seed']}" in path.stem and run["args"]["algo"] in path.stem
    assert run.get("init_timesteps", 0) + run["timesteps"] <= 3_000_000  # the budget, fine-tuning included


@pytest.mark.slow
@pytest.mark.parametrize("level", LEVELS)
def test_the_first_shipped_policy_still_strikes(level: str) -> None:
    policy = load_policy(MODELS / f"{level}_ppo_s0.json")
    venv = make_vec_env(resolve_spec(f"{LEVELS[level]}-Oracle-v0"), 2, 77, "dummy")
    try:
        results = run_episodes(venv, policy, 40, seed=77)
    finally:
        venv.close()
    rate = float(np.mean([r.success for r in results]))
    assert rate >= 0.8, f"the shipped policy scores {rate:.0%} on 40 episodes of today's {level} level"
