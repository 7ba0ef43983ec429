"""``rl train --algo sac|tqc``: the off-policy rows' runs, their actors saved without pickle and
acting as SB3's own models do, a resume, and one-line refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rl.cli import main
from rl.policies.format import load_policy, read_policy


def _train(out: Path, algo: str, *extra: str) -> int:
    return main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--algo", algo, "--total-timesteps", "200",
                 "--n-envs", "2", "--vec", "dummy", "--eval-freq", "100", "--eval-episodes", "1",
                 "--checkpoint-freq", "100", "--sac.learning-starts", "50", "--sac.net-arch", "16", "16",
                 "--no-progress", "--out", str(out), *extra])


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["sac", "tqc"])
def test_an_off_policy_run_saves_an_actor_that_acts_as_the_model(algo: str, tmp_path: Path, caplog) -> None:  # noqa: ANN001
    run = tmp_path / algo
    assert _train(run, algo, "--normalize", "obs") == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["args"]["algo"] == algo and cfg["cpu"] and cfg["commit"]
    meta, tensors = read_policy(run / "model.zip")
    assert meta["algorithm"] == algo.upper() and meta["parts"] == "actor"
    assert all(k.startswith(("policy.actor.", "obs_rms.", "ret_rms.")) for k in tensors)
    assert (run / "checkpoints" / f"{algo}_200_steps.json").is_file()
    saved = load_policy(run / "model.zip")
    if algo == "sac":
        from stable_baselines3 import SAC as cls
    else:
        from sb3_contrib import TQC as cls
    model = cls.load(run / "model.zip", device="cpu")  # the test's own file: unpickling is fine here
    obs = np.random.default_rng(0).uniform(-0.5, 0.5, (6, 21)).astype(np.float32)
    np.testing.assert_allclose(saved.predict(obs, deterministic=True)[0],
                               model.predict(saved.normalizer(obs), deterministic=True)[0], atol=1e-5)
    # the replay buffer is checkpointed (the latest only) and a resume goes on with it
    # (the final one too: the run's 200 steps are also its last checkpoint's)
    assert [p.name for p in (run / "checkpoints").glob("*.pkl")] == [f"{algo}_replay_buffer_200_steps.pkl"]
    with caplog.at_level("INFO", logger="rl.training"):
        assert main(["train", "--resume", str(run), "--total-timesteps", "300", "--vec", "dummy",
                     "--no-progress"]) == 0
    assert "replay buffer of 200 transitions" in caplog.text
    assert json.loads((run / "config.json").read_text())["timesteps"] == 300
    assert [p.name for p in (run / "checkpoints").glob("*.pkl")] == [f"{algo}_replay_buffer_300_steps.pkl"]


def test_init_from_is_for_ppo_runs(tmp_path: Path, capsys) -> None:
    assert _train(tmp_path / "x", "sac", "--init-from", str(tmp_path)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--algo sac trains from scratch" in err[0], err
    assert not (tmp_path / "x").exists()
