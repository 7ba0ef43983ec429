"""``python -m rl train``: PPO (stable-baselines3) on BucketStrike, into a self-describing run folder.

A run folder holds ``config.json`` (the resolved arguments, env config, PPO
hyperparameters, seed and versions), ``model.zip`` (final policy), ``best_model.zip``
(best evaluation), ``checkpoints/``, ``episodes.csv`` (every training episode's
reward, success and length: Fig. 8), ``evaluations.npz`` and TensorBoard logs in ``tb/``.
"""

from __future__ import annotations

import csv
import logging
import time
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import UserError, atomic_path, read_json, stderr_is_terminal, write_json
from rl.env.config import RewardConfig, Shaping
from rl.spec import resolve_spec
from rl.training.callbacks import EpisodeLog, KeptEval
from rl.vec.factory import VecKind, make_vec_env

__all__ = ["PPOConfig", "TrainArgs", "learning_curve", "load_run_config", "train"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (eq. 9-12: clipped surrogate, value loss c1, entropy bonus c2)."""

    learning_rate: float = 3.0e-4
    """Adam step size."""
    n_steps: int = 512
    """Steps per env between two updates."""
    batch_size: int = 256
    """Minibatch size."""
    n_epochs: int = 10
    """Passes over each rollout."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_range: float = 0.2
    """epsilon of eq. 10."""
    vf_coef: float = 0.5
    """c1 of eq. 9."""
    ent_coef: float = 0.0
    """c2 of eq. 12."""
    max_grad_norm: float = 0.5
    """Gradient clipping."""
    net_arch: tuple[int, ...] = (128, 128)
    """Hidden layer sizes of the policy and the value networks."""
    log_std_init: float = -0.5
    """Initial log standard deviation of the Gaussian policy."""


@dataclass(frozen=True)
class TrainArgs:
    """Train PPO on a BucketStrike env and write a run folder."""

    env: str = "BucketStrike-Oracle-v0"
    """Env id (one of rl.ENV_IDS)."""
    detector: str | None = None
    """Detector for detector-mode envs: a vision checkpoint or "colour" (the built-in stand-in)."""
    total_timesteps: int | None = None
    """Environment steps to train for, in all (a resumed run's earlier steps included); None:
    400,000, or with --resume the run's own total."""
    n_envs: int = 2
    """Parallel envs."""
    vec: VecKind = "pool"
    """Worker processes: "pool" (oracle mode: one per env; detector mode: one per core, each
    with a chunk of the envs and its own detector, the fastest), "subproc" (one env and one
    detector per process) or "dummy" (all in this process; for tests)."""
    seed: int = 0
    """Root seed (envs, policy initialisation)."""
    out: Path = Path("runs/ppo")
    """Run folder to create."""
    resume: Path | None = None
    """Continue the run in this folder from its last checkpoint (its own config is used)."""
    init_from: Path | None = None
    """Start from the final policy of this run folder (for example an oracle-mode run, to
    fine-tune through the detector) instead of a fresh one; --ppo's settings apply from here
    on, its network shape stays. The steps it had are recorded, not counted in
    --total-timesteps."""
    ball_y_range_m: float | None = None
    """Override the env's ball start half-range y, metres (None: the env id's)."""
    ball_x_m: float | None = None
    """Pin the ball's start x, metres (the aim level's Fig. 9 training: 0.8 with
    --ball-y-range-m 0.005; None: the level's own)."""
    shaping: Shaping = "paper"
    """Reward form: "paper" (section 2.4) or "line" (plus the aiming-line term; it was called
    "aim" before the aim level)."""
    detect_every: int = 1
    """Detector mode: detect at every reset and every k-th step (1: every step, the paper's)."""
    latency_frames: int = 0
    """Perception latency: 1 gives each observation the estimate from the previous frame."""
    appearance: str | None = None
    """Detector mode's look at reset: a preset of sim.randomization ("none", "light", "full":
    textures, light, camera pose and FOV, distractors) or a JSON config file; None: the
    detector's own training-set config (from its checkpoint; "none" for --detector colour)."""
    eval_freq: int = 25_000
    """Evaluate every this many env steps."""
    eval_episodes: int = 40
    """Episodes per evaluation."""
    checkpoint_freq: int = 100_000
    """Checkpoint every this many env steps."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyperparameters."""
    progress: bool = True
    """Show a progress bar."""


DEFAULT_TIMESTEPS = 400_000
"""``--total-timesteps`` of a new run when none is given."""


def load_run_config(run: Path) -> dict[str, Any]:
    """The ``config.json`` of a run folder, as a dict (a missing or corrupt file: one error line)."""
    path = Path(run) / "config.json"
    if not path.is_file():
        raise UserError(f"{run} is not a run folder (no config.json): pass a folder made by `python -m rl train`")
    cfg = read_json(path, invalid_hint="the run's settings are lost: start a new run")
    if not isinstance(cfg, dict) or "args" not in cfg or "env_config" not in cfg:
        raise UserError(f"{path}: not an `rl train` config (no args/env_config): start a new run")
    return cfg


def _args_from_json(d: dict[str, Any]) -> TrainArgs:
    try:
        a = dict(d["args"])
        a["ppo"] = PPOConfig(**{k: tuple(v) if k == "net_arch" else v for k, v in a["ppo"].items()})
        a["out"] = Path(a["out"])
        a["resume"] = None
        if a.get("init_from") is not None:
            a["init_from"] = Path(a["init_from"])
        if a.get("shaping") == "aim":  # renamed: "aim" names the level now
            a["shaping"] = "line"
        if a.get("appearance") == "jitter":  # retired: the detector's own looks
            a["appearance"] = None
        return TrainArgs(**a)
    except (TypeError, KeyError, AttributeError) as exc:
        raise UserError(f"the run's config.json does not fit this rl ({exc}): start a new run") from exc


def learning_curve(run: Path, bin_steps: int = 50_000) -> dict[str, Any]:
    """A run's success through training, from its ``episodes.csv``: the training episodes'
    success rate per ``bin_steps`` env steps, and the evaluations' (``evaluations.npz``).

    A resume from an earlier checkpoint than where the run had logged to drops the dead
    branch: rows logged after the step it resumed at, before the resume.

    Returns:
        ``{"steps": bin centres, "train_success": rates, "eval_steps": ..., "eval_success": ...,
        "last_step": the last episode's step}``.
    """
    rows: list[tuple[int, int]] = []
    path = Path(run) / "episodes.csv"
    if path.is_file():
        with path.open() as f:
            for r in csv.DictReader(f):
                t = int(r["timestep"])
                while rows and rows[-1][0] > t:  # a resume went back: forget what it undid
                    rows.pop()
                rows.append((t, int(r["success"])))
    curve: dict[str, Any] = {"steps": [], "train_success": [], "eval_steps": [], "eval_success": [],
                             "last_step": rows[-1][0] if rows else 0}
    if rows:
        t, s = np.array(rows).T
        bins = t // bin_steps
        for b in np.unique(bins):
            curve["steps"].append(float((b + 0.5) * bin_steps))
            curve["train_success"].append(float(s[bins == b].mean()))
    npz = Path(run) / "evaluations.npz"
    if npz.is_file():
        with np.load(npz) as ev:
            if "successes" in ev.files:
                curve["eval_steps"] = [float(x) for x in ev["timesteps"]]
                curve["eval_success"] = [float(x) for x in ev["successes"].mean(axis=1)]
    return curve


def _callbacks(args: TrainArgs, out: Path, eval_env: Any) -> list[Any]:
    """The run's callbacks: episodes.csv, checkpoints, evaluations (kept across a resume)."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    n = args.n_envs
    return [
        EpisodeLog(out / "episodes.csv", progress_lines=args.progress and not stderr_is_terminal()),
        CheckpointCallback(max(args.checkpoint_freq // n, 1), str(out / "checkpoints"), name_prefix="ppo"),
        KeptEval(eval_env, n_eval_episodes=args.eval_episodes, eval_freq=max(args.eval_freq // n, 1),
                 log_path=str(out), best_model_save_path=str(out), deterministic=True, verbose=0),
    ]


def _latest_checkpoint(run: Path) -> Path:
    ckpts = sorted((run / "checkpoints").glob("ppo_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
    if (run / "model.zip").exists():
        ckpts.append(run / "model.zip")
    if not ckpts:
        raise UserError(f"{run} has no checkpoint to resume from (checkpoints/ppo_*_steps.zip or model.zip)")
    return max(ckpts, key=lambda p: p.stat().st_mtime)


def _model(args: TrainArgs, venv: Any, resume_from: Path | None, init_path: Path | None,
           out: Path) -> tuple[Any, int]:
    """The PPO model: resumed, started from another run's policy, or fresh; and the steps the
    starting policy had (``--init-from``; else 0)."""
    from stable_baselines3 import PPO

    p = args.ppo
    if resume_from is not None:
        try:
            model = PPO.load(resume_from, env=venv, device="cpu")
        except (ValueError, KeyError, OSError, RuntimeError) as exc:
            raise UserError(f"cannot resume from {resume_from}: {exc}") from exc
        log.info("resuming %s from %s at %d steps", out, resume_from, model.num_timesteps)
        return model, 0
    if init_path is not None:
        if (p.n_steps * args.n_envs) % p.batch_size:
            log.warning("--ppo.n-steps x --n-envs (%d) is not a multiple of --ppo.batch-size (%d)",
                        p.n_steps * args.n_envs, p.batch_size)
        try:
            model = PPO.load(init_path, env=venv, device="cpu", tensorboard_log=str(out / "tb"), seed=args.seed,
                             learning_rate=p.learning_rate, n_steps=p.n_steps, batch_size=p.batch_size,
                             n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda,
                             clip_range=p.clip_range, vf_coef=p.vf_coef, ent_coef=p.ent_coef,
                             max_grad_norm=p.max_grad_norm)
        except (ValueError, KeyError, OSError, RuntimeError) as exc:
            raise UserError(f"cannot start from {init_path}: {exc}") from exc
        init_steps, model.num_timesteps = int(model.num_timesteps), 0
        model.set_random_seed(args.seed)
        log.info("starting %s from the policy of %s (%d steps)", out, init_path, init_steps)
        return model, init_steps
    model = PPO(
        "MlpPolicy", venv, learning_rate=p.learning_rate, n_steps=p.n_steps, batch_size=p.batch_size,
        n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
        vf_coef=p.vf_coef, ent_coef=p.ent_coef, max_grad_norm=p.max_grad_norm,
        policy_kwargs={"net_arch": list(p.net_arch), "log_std_init": p.log_std_init},
        tensorboard_log=str(out / "tb"), seed=args.seed, device="cpu", verbose=0,
    )
    return model, 0


def train(args: TrainArgs) -> int:
    """Train (or resume) and write the run folder; returns 0."""
    import stable_baselines3
    import torch

    resume_from: Path | None = None
    prev_wall_s = 0.0
    carried: dict[str, Any] = {}
    if args.resume is not None and args.init_from is not None:
        raise UserError("pass --resume RUN (continue a run) or --init-from RUN (start a new one from its "
                        "policy), not both")
    if args.resume is not None:
        cfg = load_run_config(args.resume)
        carried = {k: cfg[k] for k in ("init_from", "init_timesteps") if k in cfg}
        prev_wall_s = float(cfg.get("wall_time_s", 0.0))
        resume_from = _latest_checkpoint(args.resume)
        own = _args_from_json(cfg)
        args = replace(own, out=args.resume, progress=args.progress, vec=args.vec,
                       total_timesteps=args.total_timesteps or own.total_timesteps)
    if args.total_timesteps is None:
        args = replace(args, total_timesteps=DEFAULT_TIMESTEPS)
    overrides = {k: v for k, v in (("ball_y_range_m", args.ball_y_range_m), ("ball_x_m", args.ball_x_m))
                 if v is not None}
    spec = resolve_spec(args.env, args.detector, reward=RewardConfig(shaping=args.shaping),
                        detect_every=args.detect_every, latency_frames=args.latency_frames,
                        appearance=args.appearance, **overrides)
    if args.n_envs < 1 or args.total_timesteps < 1:
        raise UserError("--n-envs and --total-timesteps must be at least 1")
    init_path: Path | None = None
    if args.init_from is not None and resume_from is None:
        init_path = args.init_from / "model.zip"
        if not init_path.is_file():
            raise UserError(f"--init-from {args.init_from} has no model.zip: pass a finished `rl train` run folder")
    out = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create run folder {out}: {exc.strerror}") from exc

    torch.set_num_threads(1)
    warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
    venv = make_vec_env(spec, args.n_envs, args.seed, args.vec)
    eval_env = make_vec_env(spec, 1, args.seed + 10_000, "dummy")
    try:
        model, init_steps = _model(args, venv, resume_from, init_path, out)
    except BaseException:
        venv.close()
        eval_env.close()
        raise
    if init_path is not None:  # the network is the loaded one: say so in config.json
        kw = model.policy_kwargs
        arch = kw.get("net_arch", list(args.ppo.net_arch))
        if isinstance(arch, list) and tuple(arch) != tuple(args.ppo.net_arch):
            log.warning("--init-from: the network keeps its shape %s (not --ppo.net-arch %s)", arch,
                        list(args.ppo.net_arch))
        args = replace(args, ppo=replace(args.ppo, net_arch=tuple(arch) if isinstance(arch, list) else
                                         args.ppo.net_arch,
                                         log_std_init=float(kw.get("log_std_init", args.ppo.log_std_init))))
    resolved = {
        "args": asdict(args),
        "env_id": args.env,
        "env_config": asdict(spec.config),
        **({"looks": {"from": spec.looks_from, "config": asdict(spec.looks)}} if spec.looks is not None else {}),
        "seed": args.seed,
        **({"init_from": str(args.init_from), "init_timesteps": init_steps} if init_path is not None else carried),
        "versions": {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__},
    }
    # Until this session's steps are done, config.json keeps what the run had done before
    # (a run killed now still records its earlier wall time and steps).
    past = {"wall_time_s": prev_wall_s, "timesteps": int(model.num_timesteps)} if resume_from else {}
    write_json(out / "config.json", resolved | past, indent=2, default=str)
    remaining = args.total_timesteps - model.num_timesteps
    t0 = time.perf_counter()
    try:
        if remaining > 0:
            model.learn(remaining, callback=_callbacks(args, out, eval_env), tb_log_name="ppo",
                        reset_num_timesteps=resume_from is None,
                        progress_bar=args.progress and stderr_is_terminal())
    finally:
        venv.close()
        eval_env.close()
    wall = time.perf_counter() - t0
    with atomic_path(out / "model.zip") as tmp:
        model.save(tmp)
    write_json(out / "config.json", resolved | {"wall_time_s": prev_wall_s + wall, "timesteps": model.num_timesteps},
               indent=2, default=str)
    print(f"trained {model.num_timesteps} steps in {wall:.0f} s; run folder {out}/ "
          "(model.zip, best_model.zip, episodes.csv, tb/)")
    return 0
