"""``rl train --curriculum-steps``: the training envs' ranges grow from a fraction of the level's
to all of it in stages, set before the first reset and picked up by a resume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import PPO

from rl.cli import main
from rl.spec import resolve_spec
from rl.training.callbacks import Curriculum
from rl.vec.factory import make_vec_env


def test_the_stages_run_from_the_start_to_the_whole_level() -> None:
    c = Curriculum(0.25, 1000, levels=4)
    assert [c.scale_at(t) for t in (0, 249, 250, 500, 999, 1000, 5000)] == [0.25, 0.25, 0.4375, 0.625, 0.8125,
                                                                              1.0, 1.0]


@pytest.mark.slow
def test_the_curriculum_narrows_the_first_resets_and_ends_on_the_level() -> None:
    venv = make_vec_env(resolve_spec("BucketStrikeAim-Oracle-v0"), 2, 0, "dummy")
    try:
        c = Curriculum(0.1, 128, levels=2)
        c.prime(venv, 0)
        assert venv.get_attr("range_scale") == [0.1, 0.1]
        venv.reset()
        starts = np.array([info["ball_start_xyz"][1] for info in venv.reset_infos])
        assert np.abs(starts).max() <= 0.012 + 1e-12  # a tenth of the aim level's 0.12 m
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, policy_kwargs={"net_arch": [8]},
                    device="cpu", seed=0)
        model.learn(160, callback=c)
        assert venv.get_attr("range_scale") == [1.0, 1.0] and c.scale == 1.0
    finally:
        venv.close()


@pytest.mark.slow
def test_rl_train_records_its_curriculum(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--recipe", "none", "--curriculum-steps", "64",
                 "--curriculum-start", "0.5", "--total-timesteps", "128", "--n-envs", "2", "--vec", "dummy",
                 "--eval-freq", "64", "--eval-episodes", "1", "--ppo.n-steps", "32", "--ppo.batch-size", "32",
                 "--ppo.n-epochs", "1", "--ppo.net-arch", "8", "--no-progress", "--out", str(run)]) == 0
    args = json.loads((run / "config.json").read_text())["args"]
    assert args["curriculum_steps"] == 64 and args["curriculum_start"] == 0.5


@pytest.mark.parametrize(("argv", "needle"), [(["--curriculum-steps", "-1"], "--curriculum-steps -1"),
                                              (["--curriculum-start", "0"], "--curriculum-start 0")])
def test_a_bad_curriculum_gets_one_line(tmp_path: Path, capsys, argv: list[str], needle: str) -> None:  # noqa: ANN001
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", *argv, "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "run").exists()
