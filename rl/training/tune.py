"""``python -m rl tune``: a recipe study with Optuna, as rl-zoo3's ``--optimize`` runs one.

Each trial is an ``rl train`` run (``OUT/trials/NNNN/``, a run folder like any other) of the
recipe the sampler proposes: PPO's hyperparameters, the network, ``n_envs`` and the batch,
normalisation, the reward's shaping and its no-contact charge, and the task's levers (the action's curve near zero,
for fine moves; a curriculum over the ball's start range and the bucket's place, ``--curriculum-steps``). The trial reports its evaluations' success rate as it trains (its value: the mean of the
last two), and Optuna's median pruner stops a trial that falls below the median of earlier trials at the same step.
The sampler is TPE (after ``--n-startup-trials`` random ones).

The study lives in an RDB storage: by default ``sqlite:///OUT/study.db``, or any Optuna URL
(``--storage postgresql://user@host/db``), so that many machines run one study. A worker
writes a heartbeat; a trial whose worker was killed (kill -9 included) is failed once its
heartbeat is stale and run again with the same recipe. Rerunning the command resumes the
study until ``--n-trials`` trials are complete or pruned. ``--n-workers`` processes share
the study on this machine.

At the end (and after each trial) the table of trials is written to ``OUT/trials.csv`` and
``OUT/trials.md``, and the best trial's recipe to ``OUT/best.yml``, in the form of
``rl/hyperparams/ppo.yml`` (``rl train --recipe OUT/best.yml`` trains with it).
"""

from __future__ import annotations

import csv
import io
import logging
import multiprocessing as mp
import os
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from armstrike import (
    UserError,
    atomic_write,
    check_at_least,
    die_with_parent,
    output_lock,
)
from rl.registry import ENV_IDS, env_config_for, perception_config_for
from rl.training.callbacks import TrialReport
from rl.training.config import TrainArgs
from rl.training.recipe import recipe_args
from rl.training.train import train

__all__ = ["TuneArgs", "param_importances", "sample_recipe", "trial_table", "tune", "write_tables"]

log = logging.getLogger(__name__)

NETS = {"small": (64, 64), "medium": (128, 128), "large": (256, 256), "deep": (256, 256, 256)}
"""The networks a trial may choose (policy and value alike)."""


@dataclass(frozen=True)
class TuneArgs:
    """Search PPO's recipe on a level with Optuna (TPE, median pruning, a resumable RDB study)."""

    env: str = "BucketStrikeAim-Oracle-v0"
    """Env id the trials train on (an oracle id: the study is about the learning)."""
    out: Path = Path("runs/tune")
    """Study folder: study.db (the default storage), trials/NNNN/ (each trial's run folder),
    trials.csv, trials.md and best.yml."""
    storage: str | None = None
    """Optuna RDB storage URL (e.g. postgresql://user:pw@host/db, shared by many machines);
    None: sqlite:///OUT/study.db."""
    study_name: str | None = None
    """Study name in the storage; None: armstrike-LEVEL-ppo."""
    n_trials: int = 24
    """Trials to finish (complete or pruned) in the study, earlier runs' included."""
    n_workers: int = 1
    """Worker processes on this machine, each running trials of the one study."""
    trial_timesteps: int = 300_000
    """Env steps per trial (a pruned trial stops earlier)."""
    eval_freq: int = 50_000
    """Evaluate (and report to the pruner) every this many env steps."""
    eval_episodes: int = 50
    """Episodes per evaluation (the level's resets)."""
    n_startup_trials: int = 6
    """Trials drawn at random before TPE models the others."""
    n_warmup_evals: int = 2
    """Evaluations a trial gets before it may be pruned."""
    seed: int = 0
    """Seed of the sampler and of every trial's training."""
    timeout_s: float | None = None
    """Stop starting trials after this many seconds (None: run until --n-trials)."""
    heartbeat_grace_s: int = 90
    """A running trial whose worker sent no heartbeat for this long (a heartbeat every third
    of it, at most every 20 s) is taken for dead: failed, and run again with its recipe."""

    def __post_init__(self) -> None:
        if self.env not in ENV_IDS:
            raise UserError(f"env {self.env} is not registered: use one of {', '.join(ENV_IDS)}")
        if perception_config_for(self.env).source != "oracle":
            raise UserError(f"--env {self.env}: tune on an oracle id (the recipe is about learning; train "
                            "through perception afterwards with the chosen recipe)")
        check_at_least("--n-trials", self.n_trials)
        check_at_least("--n-workers", self.n_workers)
        check_at_least("--trial-timesteps", self.trial_timesteps, 1000)
        check_at_least("--eval-freq", self.eval_freq, 100)
        check_at_least("--eval-episodes", self.eval_episodes)
        check_at_least("--n-startup-trials", self.n_startup_trials, 0)
        check_at_least("--n-warmup-evals", self.n_warmup_evals, 0)
        check_at_least("--seed", self.seed, 0)
        check_at_least("--heartbeat-grace-s", self.heartbeat_grace_s, 3)
        if self.timeout_s is not None and not self.timeout_s > 0:
            raise UserError(f"--timeout-s {self.timeout_s}: give a positive number of seconds")
        if self.storage is not None and "://" not in self.storage:
            raise UserError(f"--storage {self.storage!r}: give an RDB URL such as sqlite:///study.db or "
                            "postgresql://user:password@host/db")

    @property
    def level(self) -> str:
        return env_config_for(self.env).task

    @property
    def name(self) -> str:
        return self.study_name or f"armstrike-{self.level}-ppo"

    @property
    def url(self) -> str:
        return self.storage or f"sqlite:///{(self.out / 'study.db').resolve()}"


CURRICULA = (0.0, 0.25, 0.5)
"""The curriculum's length a trial may draw, as a fraction of its steps (0: none)."""


def sample_recipe(trial: Any, trial_timesteps: int) -> dict[str, Any]:
    """A recipe (the form of ``rl/hyperparams/ppo.yml``) drawn from ``trial``'s suggestions, for
    a trial of ``trial_timesteps`` env steps (the curriculum's length is a fraction of them)."""
    n_envs = trial.suggest_categorical("n_envs", [4, 8, 16, 32])
    curriculum = trial.suggest_categorical("curriculum", list(CURRICULA))
    n_steps = trial.suggest_categorical("n_steps", [64, 128, 256, 512])
    batch = trial.suggest_categorical("batch_size", [128, 256, 512, 1024])
    return {
        "n_envs": n_envs,
        "normalize": trial.suggest_categorical("normalize", ["off", "obs", "obs_reward"]),
        "shaping": trial.suggest_categorical("shaping", ["paper", "line"]),
        "no_contact_final": trial.suggest_categorical("no_contact_final", [False, True]),
        "action_power": trial.suggest_categorical("action_power", [1.0, 1.5, 2.0]),
        "curriculum_steps": int(curriculum * trial_timesteps),
        **({"curriculum_start": trial.suggest_categorical("curriculum_start", [0.1, 0.25, 0.5])} if curriculum else {}),
        "ppo": {
            "learning_rate": trial.suggest_float("learning_rate", 1e-4, 2e-3, log=True),
            "n_steps": n_steps,
            "batch_size": min(batch, n_envs * n_steps),
            "n_epochs": trial.suggest_categorical("n_epochs", [3, 5, 10, 20]),
            "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99]),
            "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
            "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
            "ent_coef": trial.suggest_categorical("ent_coef", [0.0, 1e-4, 1e-3]),
            "net_arch": list(NETS[trial.suggest_categorical("net", list(NETS))]),
            "log_std_init": trial.suggest_float("log_std_init", -2.0, 0.0),
        },
    }


def _objective(args: TuneArgs, trial: Any) -> float:
    import optuna

    recipe = sample_recipe(trial, args.trial_timesteps)
    trial.set_user_attr("recipe", recipe)
    out = args.out / "trials" / f"{trial.number:04d}"
    base = TrainArgs(env=args.env, out=out, seed=args.seed, total_timesteps=args.trial_timesteps,
                     eval_freq=args.eval_freq, eval_episodes=args.eval_episodes, vec="dummy",
                     checkpoint_freq=max(args.trial_timesteps, 1), progress=False, recipe="none")
    run = recipe_args(base, recipe, f"trial {trial.number}")
    run = replace(run, eval_freq=max(run.eval_freq, run.n_envs), checkpoint_freq=max(run.checkpoint_freq, run.n_envs))
    report = TrialReport(trial)
    t0 = time.perf_counter()
    train(run, after_eval=report)
    trial.set_user_attr("wall_s", round(time.perf_counter() - t0, 1))
    trial.set_user_attr("run", str(out))
    if report.pruned:
        raise optuna.TrialPruned()
    if not report.history:
        raise UserError(f"trial {trial.number} made no evaluation: lower --eval-freq below --trial-timesteps")
    return float(np.mean(report.history[-2:]))


def _storage(args: TuneArgs) -> Any:
    import optuna
    from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback
    from sqlalchemy.exc import SQLAlchemyError

    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    try:
        return RDBStorage(args.url, heartbeat_interval=min(20, args.heartbeat_grace_s // 3),
                          grace_period=args.heartbeat_grace_s,
                          heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=2))
    except (ImportError, optuna.exceptions.StorageInternalError, ValueError, SQLAlchemyError) as exc:
        # an unknown dialect (foo://), a database that cannot be opened: one line
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"--storage {args.url}: cannot open it ({reason}): give an Optuna RDB URL such as "
                        "sqlite:///study.db or postgresql://user:password@host/db") from exc


def _study(args: TuneArgs, storage: Any) -> Any:
    import optuna

    sampler = optuna.samplers.TPESampler(n_startup_trials=args.n_startup_trials, seed=args.seed, multivariate=True)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=args.n_startup_trials, n_warmup_steps=args.n_warmup_evals)
    return optuna.create_study(study_name=args.name, storage=storage, sampler=sampler, pruner=pruner,
                               direction="maximize", load_if_exists=True)


def _worker(args: TuneArgs, index: int, parent: int | None) -> None:
    """One worker: trials of the study until it has --n-trials finished ones (or the timeout)."""
    import optuna
    import torch
    from optuna.study import MaxTrialsCallback
    from optuna.trial import TrialState

    if parent is not None:
        die_with_parent(parent=parent)
    torch.set_num_threads(1)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = _storage(args)
    study = _study(args, storage)
    if index:  # each worker its own sampler stream
        study.sampler = optuna.samplers.TPESampler(n_startup_trials=args.n_startup_trials, seed=args.seed + index,
                                                   multivariate=True)
    done = MaxTrialsCallback(args.n_trials, states=(TrialState.COMPLETE, TrialState.PRUNED))

    def after(study: Any, trial: Any) -> None:
        done(study, trial)
        write_tables(study, args.out)

    if _finished(study) >= args.n_trials:
        return
    study.optimize(lambda t: _objective(args, t), n_trials=args.n_trials, timeout=args.timeout_s,
                   callbacks=[after], catch=(), gc_after_trial=True)


def _finished(study: Any) -> int:
    from optuna.trial import TrialState

    return sum(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in study.get_trials(deepcopy=False))


_COLUMNS = ("trial", "state", "success", "timesteps", "wall_s", "n_envs", "normalize", "shaping", "no_contact_final",
            "action_power", "curriculum", "curriculum_start",
            "net", "learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range",
            "ent_coef", "log_std_init")


def trial_table(study: Any) -> list[dict[str, Any]]:
    """One row per trial: its state, final success rate, steps, wall time and recipe, best first."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        p = t.params
        value = t.value if t.value is not None else (max(t.intermediate_values.values())
                                                     if t.intermediate_values else None)
        rows.append({"trial": t.number, "state": t.state.name.lower(),
                     "success": None if value is None else round(float(value), 3),
                     "timesteps": t.user_attrs.get("timesteps"), "wall_s": t.user_attrs.get("wall_s"),
                     **{k: p.get(k) for k in _COLUMNS[5:]}})
    rank = {"complete": 0, "pruned": 1}
    rows.sort(key=lambda r: (rank.get(r["state"], 2), -(r["success"] if r["success"] is not None else -1),
                             r["trial"]))
    return rows


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def write_tables(study: Any, out: Path) -> None:
    """``trials.csv``, ``trials.md`` and (once a trial completed) ``best.yml`` in ``out``."""
    rows = trial_table(study)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(_COLUMNS))
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(out / "trials.csv", buf.getvalue())
    lines = ["| " + " | ".join(_COLUMNS) + " |", "|" + " --- |" * len(_COLUMNS)]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in _COLUMNS) + " |" for r in rows]
    complete = [t for t in study.get_trials(deepcopy=False) if t.state.name == "COMPLETE"]
    importance = param_importances(study) if len(complete) >= 5 else {}
    if importance:
        lines += ["", f"What mattered (Optuna's PED-ANOVA importance for the success, over {len(complete)} complete "
                  "trials): " + ", ".join(f"{k} {v:.2f}" for k, v in importance.items()) + "."]
    atomic_write(out / "trials.md", "\n".join(lines) + "\n")
    if complete:
        best = max(complete, key=lambda t: (t.value, -t.number))
        text = (f"# rl tune's best trial ({best.number}: success {best.value:.3f} at "
                f"{best.user_attrs.get('timesteps')} steps) of study {study.study_name}\n")
        atomic_write(out / "best.yml", text + yaml.safe_dump({_level_of(study): best.user_attrs["recipe"]},
                                                             sort_keys=False))


def param_importances(study: Any) -> dict[str, float]:
    """Each parameter's importance for the value over the complete trials (Optuna's PED-ANOVA,
    which needs no scikit-learn; {} when they do not vary enough to tell)."""
    import optuna

    try:
        return dict(optuna.importance.get_param_importances(
            study, evaluator=optuna.importance.PedAnovaImportanceEvaluator()))
    except (ValueError, RuntimeError, ZeroDivisionError):
        return {}


def _level_of(study: Any) -> str:
    return str(study.user_attrs.get("level", "aim"))


def tune(args: TuneArgs) -> int:
    """Run (or resume) the study; print and write the table of trials; returns 0."""
    try:
        import optuna  # noqa: F401
    except ImportError as exc:
        raise UserError("rl tune needs optuna: pip install optuna (make venv installs it)") from exc
    storage = _storage(args) if args.storage is not None else None  # a --storage that cannot be opened: no folder
    args.out.mkdir(parents=True, exist_ok=True)
    with output_lock(args.out, "rl tune"):
        study = _study(args, storage if storage is not None else _storage(args))
        study.set_user_attr("level", args.level)
        study.set_user_attr("env", args.env)
        before = _finished(study)
        log.info("study %s in %s: %d of %d trials finished; %d worker(s)", args.name, args.url, before,
                 args.n_trials, args.n_workers)
        if args.n_workers == 1:
            _worker(args, 0, None)
        else:
            ctx = mp.get_context("spawn")
            procs = [ctx.Process(target=_worker, args=(args, i, os.getpid()), name=f"tune-{i}")
                     for i in range(args.n_workers)]
            for p in procs:
                p.start()
            try:
                for p in procs:
                    p.join()
            except BaseException:
                for p in procs:
                    p.terminate()
                raise
            failed = [p.name for p in procs if p.exitcode]
            if failed:
                raise UserError(f"worker(s) {', '.join(failed)} failed (see above); rerun the command to resume")
        study = _study(args, _storage(args))
        write_tables(study, args.out)
        print((args.out / "trials.md").read_text(), end="")
        print(f"{_finished(study)} trials finished; table {args.out / 'trials.csv'}, best recipe "
              f"{args.out / 'best.yml'} (rl train --recipe {args.out / 'best.yml'})")
    return 0
