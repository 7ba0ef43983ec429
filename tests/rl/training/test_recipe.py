"""Recipes (``rl/hyperparams/ppo.yml``): ``rl train``'s defaults per level, overridden by the
command line; bad recipe files get one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from armstrike import UserError
from rl.cli import main
from rl.registry import ENV_IDS, env_config_for
from rl.training.config import TrainArgs
from rl.training.recipe import RECIPE_DIR, read_recipes, recipe_args, recipe_for, train_defaults


def test_the_command_line_overrides_the_recipe_file(tmp_path: Path) -> None:
    recipe = tmp_path / "r.yml"
    recipe.write_text("aim:\n  n_envs: 12\n  normalize: obs\n  ppo:\n    n_steps: 96\n    net_arch: [32, 32]\n")
    args = train_defaults(["--env", "BucketStrikeAim-Oracle-v0", "--recipe", str(recipe)])
    assert (args.n_envs, args.normalize, args.ppo.n_steps, args.ppo.net_arch) == (12, "obs", 96, (32, 32))
    assert args.ppo.batch_size == TrainArgs().ppo.batch_size  # not in the recipe: the dataclass default
    # the paper level has no entry in this file: the dataclass defaults
    assert train_defaults(["--env=BucketStrike-Oracle-v0", "--recipe", str(recipe)]).n_envs == TrainArgs().n_envs
    assert train_defaults(["--env", "BucketStrikeAim-Oracle-v0", "--recipe", "none"]) == TrainArgs(
        env="BucketStrikeAim-Oracle-v0", recipe="none")


def test_another_levels_name_takes_its_committed_recipe() -> None:
    aim = train_defaults(["--env", "BucketStrikeAim-Oracle-v0"])
    paper = train_defaults(["--env", "BucketStrike-Oracle-v0", "--recipe", "aim", "--n-envs", "4"])
    assert paper.env == "BucketStrike-Oracle-v0" and paper.recipe == "aim"
    assert (paper.n_envs, paper.normalize, paper.shaping, paper.ppo) == (aim.n_envs, aim.normalize, aim.shaping,
                                                                         aim.ppo)
    assert paper.ppo != train_defaults(["--env", "BucketStrike-Oracle-v0"]).ppo
    with pytest.raises(UserError, match="--recipe nosuchlevel: no such file, and no level of that name"):
        train_defaults(["--env", "BucketStrike-Oracle-v0", "--recipe", "nosuchlevel"])


def test_rl_train_records_the_recipe_and_the_overrides(tmp_path: Path) -> None:
    import json

    recipe = tmp_path / "r.yml"
    recipe.write_text("aim:\n  n_envs: 3\n  normalize: obs_reward\n  ppo:\n    n_steps: 32\n    batch_size: 32\n"
                      "    n_epochs: 1\n    net_arch: [8]\n")
    run = tmp_path / "run"
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--recipe", str(recipe), "--n-envs", "2",
                 "--total-timesteps", "64", "--vec", "dummy", "--eval-freq", "64", "--eval-episodes", "1",
                 "--no-progress", "--out", str(run)]) == 0
    a = json.loads((run / "config.json").read_text())["args"]
    assert (a["n_envs"], a["normalize"], a["ppo"]["n_steps"], a["ppo"]["net_arch"]) == (2, "obs_reward", 32, [8])


@pytest.mark.parametrize(("text", "expected"), [
    ("aim:\n  seed: 3\n", "'seed' is not an option a recipe sets"),
    ("aim:\n  ppo:\n    lr: 0.1\n", "ppo.lr is not a PPO hyperparameter"),
    ("aim:\n  n_envs: 0\n", "--n-envs"),
    ("aim: [1, 2]\n", "maps each level's name to its options"),
    ("aim:\n  n_envs: [1\n", "not valid YAML"),
])
def test_a_bad_recipe_file_is_one_line(tmp_path: Path, text: str, expected: str, capsys) -> None:
    recipe = tmp_path / "bad.yml"
    recipe.write_text(text)
    with pytest.raises(UserError, match=expected.replace("[", r"\[")):
        train_defaults(["--env", "BucketStrikeAim-Oracle-v0", "--recipe", str(recipe)])
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--recipe", str(recipe),
                 "--out", str(tmp_path / "never")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(recipe) in err[0], err
    assert not (tmp_path / "never").exists()


def test_every_committed_recipe_builds_its_levels_train_args() -> None:
    assert sorted(p.stem for p in RECIPE_DIR.glob("*.yml")) == ["ppo", "sac", "tqc"]
    for algo in ("ppo", "sac", "tqc"):
        recipes = read_recipes(RECIPE_DIR / f"{algo}.yml")
        for env in ENV_IDS:
            level = env_config_for(env).task
            if algo != "ppo" and env.endswith("-Pixels-v0"):  # PPO alone trains from pixels
                with pytest.raises(UserError, match="from pixels"):
                    train_defaults(["--env", env, "--algo", algo])
                continue
            args = train_defaults(["--env", env, "--algo", algo])
            expected = recipe_args(TrainArgs(env=env, algo=algo), recipes.get(level, {}), level)
            assert args == expected, (algo, env)
        for level in recipes:
            assert recipe_for(level, algo) == recipes[level]
