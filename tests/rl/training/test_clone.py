"""``rl train --warm-start striker``: behaviour cloning of the scripted striker before PPO."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rl.cli import main
from rl.policies.action_curve import action_curve
from rl.training.clone import _returns, inverse_curve

TINY = ["--ppo.n-steps", "64", "--ppo.batch-size", "64", "--ppo.n-epochs", "1", "--ppo.net-arch", "32", "32",
        "--ppo.learning-rate", "1e-12"]


@pytest.mark.parametrize("power", [1.0, 1.5, 3.0])
def test_the_inverse_curve_undoes_the_action_curve(power: float) -> None:
    a = np.linspace(-1, 1, 41, dtype=np.float32)
    np.testing.assert_allclose(action_curve(inverse_curve(a, power), power), a, atol=1e-6)


def test_returns_are_discounted_within_each_episode() -> None:
    rewards = np.array([[1.0, 0.0], [1.0, 2.0], [1.0, 0.0]])
    dones = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]])  # env 0 ends at t=1, then starts again
    g = _returns(rewards, dones, 0.5)
    np.testing.assert_allclose(g[:, 0], [1.5, 1.0, 1.0])
    np.testing.assert_allclose(g[:, 1], [1.0, 2.0, 0.0])


@pytest.mark.parametrize("extra", [["--algo", "sac"], ["--init-from", "rl/models/aim_ppo_s0.json"]])
def test_a_warm_start_is_for_a_fresh_ppo_run_only(tmp_path: Path, extra: list[str],
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--warm-start", "striker", "--out",
                 str(tmp_path / "run"), *extra]) == 2
    assert "--warm-start striker starts a fresh PPO policy" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def _actions(policy_json: Path, obs: np.ndarray) -> np.ndarray:
    from rl.policies.format import load_policy

    return load_policy(policy_json).predict(obs, deterministic=True)[0]


@pytest.mark.slow
def test_the_cloned_policy_acts_as_the_striker_and_is_the_runs_step_0(tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """The clone's actions are far closer to the striker's than a fresh policy's, on observations
    of episodes it was not fitted on; it is the checkpoint at step 0, and config.json says what
    the warm start cost."""
    from rl.policies.aim_striker import LandingModel
    from rl.registry import scripted_for
    from rl.spec import resolve_spec
    from rl.vec.factory import make_vec_env

    def run(out: Path, *extra: str) -> None:
        assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--out", str(out), "--total-timesteps", "128",
                     "--n-envs", "2", "--vec", "dummy", "--eval-freq", "128", "--eval-episodes", "1",
                     "--no-progress", "--seed", "3", *TINY, *extra]) == 0

    cloned, fresh = tmp_path / "cloned", tmp_path / "fresh"
    run(cloned, "--warm-start", "striker", "--warm-start-episodes", "30", "--warm-start-updates", "1500")
    run(fresh)
    assert "windowed" not in capsys.readouterr().out  # an oracle run sees through no perception
    cfg = json.loads((cloned / "config.json").read_text())
    ws = cfg["warm_start"]
    assert ws["episodes"] == 30 and ws["env_steps"] >= ws["labels"] > 0 and ws["striker_success_rate"] > 0.8
    assert (cloned / "checkpoints" / "ppo_0_steps.json").is_file() and cfg["timesteps"] == 128

    spec = resolve_spec("BucketStrikeAim-Oracle-v0")
    striker = scripted_for(spec.task.name)[0](spec.config.robot.action_scale_m, spec.scene.physics.control_dt_s,
                                              LandingModel.load(), spec.task.layout)
    venv = make_vec_env(spec, 2, 999, "dummy")
    obs, seen = venv.reset(), []
    for _ in range(60):  # the striker's own states, of other episodes than the clone's
        seen.append(obs)
        obs = venv.step(striker.predict(obs)[0])[0]
    venv.close()
    x = np.concatenate(seen)
    target = striker.predict(x)[0]
    err_clone = np.abs(_actions(cloned / "checkpoints" / "ppo_0_steps.json", x) - target).mean()
    err_fresh = np.abs(_actions(fresh / "model.json", x) - target).mean()
    assert err_clone < 0.5 * err_fresh, (err_clone, err_fresh)
