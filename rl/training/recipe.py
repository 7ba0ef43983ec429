"""Training recipes: ``rl train``'s defaults per level and algorithm, kept as rl-zoo3 keeps its
``hyperparams/ppo.yml``.

``rl/hyperparams/<algo>.yml`` maps a level's name (``paper``, ``aim``) to the options of
:class:`rl.training.config.TrainArgs` that differ from their dataclass defaults, the
algorithm's own under ``ppo:`` (``ppo.yml``) or ``sac:`` (``sac.yml``, ``tqc.yml``)::

    aim:
      n_envs: 16
      normalize: obs_reward
      ppo:
        learning_rate: 0.0003

``python -m rl train --env ENV`` starts from the recipe of ENV's level (``--recipe LEVEL``: another
level's, e.g. ``--recipe aim`` on the paper level); any option given on the command line
overrides it, and ``config.json`` records what the run used.
``python -m rl tune`` writes the recipe of its best trial in the same form (``best.yml``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from armstrike import UserError
from rl.perception.config import EstimateNoise
from rl.registry import ENV_IDS, env_config_for
from rl.training.config import OffPolicyConfig, PPOConfig, TrainArgs

__all__ = ["RECIPE_DIR", "read_recipes", "recipe_args", "recipe_for", "train_defaults"]

RECIPE_DIR = Path(__file__).parents[1] / "hyperparams"
"""The committed recipes, one YAML file per algorithm."""
_FIXED = ("env", "algo", "detector", "out", "resume", "init_from", "allow_pickle", "seed", "progress", "recipe",
          "ppo", "sac")
"""TrainArgs fields a recipe does not set (what a run is, not how it trains)."""


def read_recipes(path: Path) -> dict[str, dict[str, Any]]:
    """A recipe file: level -> options (one error line if it is missing or not such a mapping)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise UserError(f"cannot read recipe file {path}: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise UserError(f"{path}: not valid YAML{where} ({problem})") from exc
    if data is None:
        return {}
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise UserError(f"{path}: a recipe file maps each level's name to its options")
    return data


def recipe_for(level: str, algo: str = "ppo", path: Path | None = None) -> dict[str, Any]:
    """The recipe of ``level`` in ``path`` (default: ``rl/hyperparams/<algo>.yml``); {} if none."""
    path = RECIPE_DIR / f"{algo}.yml" if path is None else Path(path)
    if not path.exists() and path.parent == RECIPE_DIR:
        return {}
    return dict(read_recipes(path).get(level, {}))


def recipe_args(base: TrainArgs, recipe: dict[str, Any], where: str) -> TrainArgs:
    """``base`` with a recipe's options put in (each checked as the command line's are); the
    algorithm's hyperparameters sit under ``ppo`` (``base.algo`` "ppo") or ``sac`` (SAC, TQC).

    Raises:
        UserError: an option TrainArgs does not have, one a recipe may not set, or a refused value.
    """
    own, cls = ("ppo", PPOConfig) if base.algo == "ppo" else ("sac", OffPolicyConfig)
    fields = {f.name for f in dataclasses.fields(TrainArgs)}
    algo_fields = {f.name for f in dataclasses.fields(cls)}
    top = {k: v for k, v in recipe.items() if k != own}
    hyper = recipe.get(own) or {}
    for key in top:
        if key not in fields or key in _FIXED:
            raise UserError(f"{where}: {key!r} is not an option a recipe sets (it sets: "
                            f"{', '.join(sorted(fields - set(_FIXED)))} and {own})")
    if not isinstance(hyper, dict):
        raise UserError(f"{where}: {own} must map {base.algo.upper()}'s hyperparameters to values")
    for key in hyper:
        if key not in algo_fields:
            raise UserError(f"{where}: {own}.{key} is not a {base.algo.upper()} hyperparameter of rl train "
                            f"({', '.join(sorted(algo_fields))})")
    if "net_arch" in hyper:
        hyper = hyper | {"net_arch": tuple(hyper["net_arch"])}
    if isinstance(top.get("noise"), dict):
        try:
            top["noise"] = EstimateNoise(**top["noise"])
        except TypeError as exc:
            raise UserError(f"{where}: noise: {exc}") from None
    try:
        return dataclasses.replace(base, **top, **{own: dataclasses.replace(getattr(base, own), **hyper)})
    except (UserError, TypeError) as exc:
        raise UserError(f"{where}: {exc}") from None


def _option(args: Sequence[str], name: str) -> str | None:
    """The value of ``--name V`` or ``--name=V`` in ``args`` (the last one); None if absent."""
    found = None
    for i, arg in enumerate(args):
        if arg == name and i + 1 < len(args):
            found = args[i + 1]
        elif arg.startswith(name + "="):
            found = arg.split("=", 1)[1]
    return found


def train_defaults(args: Sequence[str]) -> TrainArgs:
    """``rl train``'s defaults for these arguments: the recipe of the ``--env``'s level for the
    ``--algo`` (``--recipe LEVEL``: that level's entry in the committed file instead;
    ``--recipe FILE`` names another file; ``--recipe none``: the dataclass defaults alone)."""
    env = _option(args, "--env") or TrainArgs.env
    algo = _option(args, "--algo") or TrainArgs.algo
    if algo not in ("ppo", "sac", "tqc"):
        return TrainArgs()  # the parser says what is wrong with --algo
    base = TrainArgs(env=env, algo=algo) if env in ENV_IDS else TrainArgs(algo=algo)  # type: ignore[arg-type]
    choice = _option(args, "--recipe")
    if choice == "none" or env not in ENV_IDS:
        return dataclasses.replace(base, recipe=choice) if choice == "none" else base
    level = env_config_for(env).task
    committed = RECIPE_DIR / f"{algo}.yml"
    levels = read_recipes(committed) if committed.exists() else {}
    if choice is not None and choice in levels:
        path, level = None, choice  # another level's committed recipe
    else:
        path = None if choice is None else Path(choice)
        if path is not None and not path.exists():
            raise UserError(f"--recipe {choice}: no such file, and no level of that name in {committed}: give a "
                            f"recipe file, a level's name ({', '.join(levels) or 'none there'}) or none")
    recipe = recipe_for(level, algo, path)
    where = f"{path or RECIPE_DIR / f'{algo}.yml'}, level {level}"
    return recipe_args(dataclasses.replace(base, recipe=choice), recipe, where)
