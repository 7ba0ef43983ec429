"""The level report's learners: each run's policy with what it recorded about its training, its
row (:func:`rl.training.run.learner`: its algorithm and how it started), and its learning curve."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from armstrike import UserError
from rl.evaluation.rollouts import Policy
from rl.policies.format import policy_for
from rl.training.run import (
    learner,
    learning_curve,
    load_run_config,
    recorded_perception,
    run_folder,
)

__all__ = ["FROM_PIXELS", "learning_curves", "load_run_policy", "unique_label"]

FROM_PIXELS = " from pixels"
"""The from-pixels runs' learning group suffix."""


def load_run_policy(run: Path, best: bool, allow_pickle: bool) -> tuple[Policy, dict[str, Any]]:
    """A run folder's policy (model.zip, or best_model.zip with ``best``), or one checkpoint
    of a run (``RUN/checkpoints/ppo_N_steps.zip``, for a run still training), read from the
    safetensors and JSON beside the zip (``allow_pickle``: else the zip, unpickled); with what
    the run recorded about its training (``learner``: its row)."""
    run, folder = Path(run), run_folder(run)
    path = run if run.suffix in (".zip", ".json") else run / ("best_model.zip" if best else "model.zip")
    if not path.is_file() and not path.with_suffix(".json").is_file():
        raise UserError(f"{path} is missing: let the run finish, pass --best, or pass one of its "
                        "checkpoints (RUN/checkpoints/ppo_N_steps.zip)")
    cfg = load_run_config(folder)
    model = policy_for(path, allow_pickle)
    info = {k: cfg.get(k) for k in ("env_id", "wall_time_s", "seed", "init_from", "init_timesteps", "cpu", "commit")}
    info["algo"], info["learner"] = cfg.get("args", {}).get("algo", "ppo"), learner(cfg)
    info |= {"run": str(path), "timesteps": int(model.num_timesteps), "env_config": cfg.get("env_config", {}),
             "perception": recorded_perception(cfg), "shaping": cfg.get("args", {}).get("shaping")}
    if path.parent.name == "checkpoints":
        info["wall_time_s"] = None  # config.json's wall time is the run's when it last stopped
    return model, info


def unique_label(label: str, taken: Any) -> str:
    """``label``, or with `` (2)``, `` (3)``, ... where ``taken`` holds it (two runs of one learner
    and seed: two checkpoints of a run)."""
    n, out = 1, label
    while out in taken:
        n += 1
        out = f"{label} ({n})"
    return out


def learning_curves(kinds: Sequence[tuple[str, Sequence[dict[str, Any]]]]
                    ) -> tuple[dict[str, Any], dict[str, list[str]]]:
    """Each run's success through training (training episodes and evaluations), and the runs of
    each learning group: ``kinds`` pairs a suffix (``""``: the runs' own learners; else the algorithm
    and the suffix: the Fig. 9 training, :data:`FROM_PIXELS`) with the runs' infos
    (:func:`load_run_policy`'s)."""
    curves: dict[str, Any] = {}
    groups: dict[str, list[str]] = {}
    for kind, infos in kinds:
        for info in infos:
            folder = run_folder(Path(info["run"]))
            group = (info["learner"] if not kind else info["algo"]) + kind
            seed = info.get("seed")
            name = unique_label(f"{group} seed {seed}" if seed is not None else str(folder), curves)
            curves[name] = learning_curve(folder)
            groups.setdefault(group, []).append(name)
    return curves, groups
