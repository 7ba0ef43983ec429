"""``python -m rl train``: PPO (stable-baselines3) on BucketStrike, into a self-describing run folder.

A run folder holds ``config.json`` (the resolved arguments, env config, PPO
hyperparameters, seed and versions), ``model.zip`` (final policy), ``best_model.zip``
(best evaluation), ``checkpoints/``, ``episodes.csv`` (every training episode's
reward, success and length: Fig. 8), ``evaluations.npz`` and TensorBoard logs in ``tb/``.
Beside each SB3 zip ``X.zip`` lie ``X.safetensors`` and ``X.json``: its policy without pickle
(:mod:`rl.policies.saved`), which ``--init-from``, ``rl evaluate`` and ``rl level-report`` load.

Every option is checked as it is parsed (the dataclasses' ``__post_init__``, which tyro
runs), so a refused value leaves no run folder behind.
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

from armstrike import (
    UserError,
    atomic_path,
    check_at_least,
    check_choice,
    check_finite,
    check_range,
    read_json,
    stderr_is_terminal,
    write_json,
)
from rl.env.config import RewardConfig, Shaping
from rl.policies.saved import (
    check_spaces,
    policy_files,
    policy_state,
    ppo_kwargs,
    read_policy,
    restore_optimizer,
    save_policy,
)
from rl.registry import ENV_IDS, env_config_for
from rl.spec import resolve_spec
from rl.training.callbacks import Checkpoint, EpisodeLog, KeptEval, SavePolicy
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

    def __post_init__(self) -> None:
        check_range("--ppo.learning-rate", self.learning_rate, 0, low_open=True)
        check_at_least("--ppo.n-steps", self.n_steps)
        check_at_least("--ppo.batch-size", self.batch_size, 2, hint="SB3 normalises advantages per minibatch")
        check_at_least("--ppo.n-epochs", self.n_epochs)
        check_range("--ppo.gamma", self.gamma, 0, 1)
        check_range("--ppo.gae-lambda", self.gae_lambda, 0, 1)
        check_range("--ppo.clip-range", self.clip_range, 0, low_open=True)
        check_range("--ppo.vf-coef", self.vf_coef, 0)
        check_range("--ppo.ent-coef", self.ent_coef, 0)
        check_range("--ppo.max-grad-norm", self.max_grad_norm, 0, low_open=True)
        if not self.net_arch:
            raise UserError("--ppo.net-arch: give at least one hidden layer size")
        for width in self.net_arch:
            check_at_least("--ppo.net-arch", width)
        check_finite("--ppo.log-std-init", self.log_std_init)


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
    """Continue the run in this folder from its last checkpoint (its own config is used). The
    checkpoint is SB3's zip (it holds the run's counters too), loaded with SB3's PPO.load,
    which unpickles it and so runs any code inside: resume only runs you wrote."""
    init_from: Path | None = None
    """Start from the final policy of this run folder (for example an oracle-mode run, to
    fine-tune through the detector) instead of a fresh one; --ppo's settings apply from here
    on, its network shape stays. The steps it had are recorded, not counted in
    --total-timesteps. The policy and its optimizer state are read from model.safetensors
    and model.json (nothing unpickled); a model.zip without them needs --allow-pickle."""
    allow_pickle: bool = False
    """--init-from: accept a run whose model.zip has no model.json beside it (not written by
    this rl's train), loaded with SB3's PPO.load, which unpickles it and so runs any code
    inside: only for files you trust."""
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
    """Evaluate every this many env steps (at least --n-envs)."""
    eval_episodes: int = 40
    """Episodes per evaluation."""
    checkpoint_freq: int = 100_000
    """Checkpoint every this many env steps (at least --n-envs)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyperparameters."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self) -> None:
        if self.resume is not None and self.init_from is not None:
            raise UserError("pass --resume RUN (continue a run) or --init-from RUN (start a new one from its "
                            "policy), not both")
        if self.total_timesteps is not None:
            check_at_least("--total-timesteps", self.total_timesteps)
        check_at_least("--n-envs", self.n_envs)
        check_at_least("--seed", self.seed, 0)
        if self.ball_y_range_m is not None:
            check_range("--ball-y-range-m", self.ball_y_range_m, 0)
        if self.ball_x_m is not None:
            check_finite("--ball-x-m", self.ball_x_m)
        check_at_least("--detect-every", self.detect_every)
        check_choice("--latency-frames", self.latency_frames, (0, 1))
        check_at_least("--eval-freq", self.eval_freq, self.n_envs, hint="it counts env steps over all envs")
        check_at_least("--eval-episodes", self.eval_episodes)
        check_at_least("--checkpoint-freq", self.checkpoint_freq, self.n_envs,
                       hint="it counts env steps over all envs")
        if self.ppo.n_steps * self.n_envs < 2:
            raise UserError("--ppo.n-steps x --n-envs must be at least 2 (SB3 normalises a rollout's advantages)")
        if self.env not in ENV_IDS:
            raise UserError(f"env {self.env} is not registered: use one of {', '.join(ENV_IDS)}")
        if env_config_for(self.env).source == "oracle":
            for option, value, default in (("--detector", self.detector, None),
                                           ("--appearance", self.appearance, None),
                                           ("--detect-every", self.detect_every, 1)):
                if value != default:
                    raise UserError(f"{option} does nothing in oracle mode ({self.env}): drop it, or train a "
                                    "-Detector-v0 or -Tracker-v0 id")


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


def _args_from_json(d: dict[str, Any], path: Path) -> TrainArgs:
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
    except UserError as exc:  # a value its __post_init__ refuses
        raise UserError(f"{path}: {exc}: mend it or start a new run") from exc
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
    n = args.n_envs
    return [
        EpisodeLog(out / "episodes.csv", progress_lines=args.progress and not stderr_is_terminal()),
        Checkpoint(max(args.checkpoint_freq // n, 1), str(out / "checkpoints"), name_prefix="ppo"),
        KeptEval(eval_env, n_eval_episodes=args.eval_episodes, eval_freq=max(args.eval_freq // n, 1),
                 log_path=str(out), best_model_save_path=str(out), deterministic=True, verbose=0,
                 callback_on_new_best=SavePolicy(out / "best_model.zip")),
    ]


def _latest_checkpoint(run: Path) -> Path:
    ckpts = sorted((run / "checkpoints").glob("ppo_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
    if (run / "model.zip").exists():
        ckpts.append(run / "model.zip")
    if not ckpts:
        raise UserError(f"{run} has no checkpoint to resume from (checkpoints/ppo_*_steps.zip or model.zip)")
    return max(ckpts, key=lambda p: p.stat().st_mtime)


def _fresh(args: TrainArgs, venv: Any, out: Path, policy_kwargs: dict[str, Any]) -> Any:
    """A new PPO model with --ppo's settings and these ``policy_kwargs``."""
    from stable_baselines3 import PPO

    p = args.ppo
    return PPO(
        "MlpPolicy", venv, learning_rate=p.learning_rate, n_steps=p.n_steps, batch_size=p.batch_size,
        n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
        vf_coef=p.vf_coef, ent_coef=p.ent_coef, max_grad_norm=p.max_grad_norm,
        policy_kwargs=policy_kwargs, tensorboard_log=str(out / "tb"), seed=args.seed, device="cpu", verbose=0,
    )


def _init_policy(args: TrainArgs) -> tuple[Path, tuple[dict[str, Any], dict[str, Any]] | None]:
    """--init-from's model.zip path, and its policy JSON and tensors (None: the zip is to be
    unpickled, which --allow-pickle allowed); checked before the run folder is made."""
    assert args.init_from is not None
    path = args.init_from / "model.zip"
    if policy_files(path)[0].is_file():
        return path, read_policy(path)
    if not path.is_file():
        raise UserError(f"--init-from {args.init_from} has no model.zip: pass a finished `rl train` run folder")
    if not args.allow_pickle:
        raise UserError(f"--init-from {args.init_from}: its model.zip has no model.json beside it (not saved by "
                        "this rl's train): loading it unpickles it, which runs any code inside; pass "
                        "--allow-pickle if you trust the file")
    return path, None


def _model(args: TrainArgs, venv: Any, resume_from: Path | None, init_path: Path | None,
           saved: tuple[dict[str, Any], dict[str, Any]] | None, out: Path) -> tuple[Any, int]:
    """The PPO model: resumed, started from another run's policy (``saved``: its JSON and
    tensors; None: unpickle ``init_path``), or fresh; and the steps the starting policy had
    (``--init-from``; else 0)."""
    from stable_baselines3 import PPO

    p = args.ppo
    if resume_from is not None:
        try:
            model = PPO.load(resume_from, env=venv, device="cpu")
        except (ValueError, KeyError, OSError, RuntimeError) as exc:
            raise UserError(f"cannot resume from {resume_from}: {exc}") from exc
        log.info("resuming %s from %s at %d steps", out, resume_from, model.num_timesteps)
        return model, 0
    if init_path is None:
        return _fresh(args, venv, out, {"net_arch": list(p.net_arch), "log_std_init": p.log_std_init}), 0
    if (p.n_steps * args.n_envs) % p.batch_size:
        log.warning("--ppo.n-steps x --n-envs (%d) is not a multiple of --ppo.batch-size (%d)",
                    p.n_steps * args.n_envs, p.batch_size)
    if saved is not None:  # what PPO.load would do, from the safetensors: weights, Adam state, counters
        meta, tensors = saved
        check_spaces(meta, venv.observation_space, venv.action_space, f"--init-from {args.init_from}")
        model = _fresh(args, venv, out, ppo_kwargs(meta))
        try:
            model.policy.load_state_dict(policy_state(tensors))
            restore_optimizer(model.policy, meta, tensors)
        except (KeyError, ValueError, RuntimeError) as exc:
            raise UserError(f"cannot start from {init_path}: {exc}") from exc
        init_steps, model._n_updates = int(meta["num_timesteps"]), int(meta.get("n_updates", 0))
    else:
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


def train(args: TrainArgs) -> int:
    """Train (or resume) and write the run folder; returns 0."""
    import stable_baselines3
    import torch

    resume_from: Path | None = None
    prev_wall_s = 0.0
    carried: dict[str, Any] = {}
    if args.resume is not None:
        cfg = load_run_config(args.resume)
        carried = {k: cfg[k] for k in ("init_from", "init_timesteps") if k in cfg}
        prev_wall_s = float(check_range(f"{args.resume / 'config.json'}: wall_time_s", cfg.get("wall_time_s", 0.0),
                                        0, hint="mend it or start a new run"))
        own = _args_from_json(cfg, args.resume / "config.json")
        resume_from = _latest_checkpoint(args.resume)
        args = replace(own, out=args.resume, progress=args.progress, vec=args.vec,
                       total_timesteps=args.total_timesteps or own.total_timesteps)
    if args.total_timesteps is None:
        args = replace(args, total_timesteps=DEFAULT_TIMESTEPS)
    overrides = {k: v for k, v in (("ball_y_range_m", args.ball_y_range_m), ("ball_x_m", args.ball_x_m))
                 if v is not None}
    spec = resolve_spec(args.env, args.detector, reward=RewardConfig(shaping=args.shaping),
                        detect_every=args.detect_every, latency_frames=args.latency_frames,
                        appearance=args.appearance, **overrides)
    init_path: Path | None = None
    saved = None
    if args.init_from is not None and resume_from is None:
        init_path, saved = _init_policy(args)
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
        model, init_steps = _model(args, venv, resume_from, init_path, saved, out)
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
    write_json(out / "config.json", resolved | past, indent=2, default=str, allow_nan=False)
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
    save_policy(model, out / "model.zip")
    write_json(out / "config.json", resolved | {"wall_time_s": prev_wall_s + wall, "timesteps": model.num_timesteps},
               indent=2, default=str, allow_nan=False)
    print(f"trained {model.num_timesteps} steps in {wall:.0f} s; run folder {out}/ "
          "(model.zip with model.safetensors and model.json, best_model.*, episodes.csv, tb/)")
    return 0
