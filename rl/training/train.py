"""``python -m rl train``: PPO, SAC (stable-baselines3) or TQC (sb3-contrib) on BucketStrike, into
a self-describing run folder, from the level's recipe (:mod:`rl.training.recipe`).

A run folder holds ``config.json`` (the resolved arguments, env config, PPO
hyperparameters, seed and versions), ``model.zip`` (final policy), ``best_model.zip``
(best evaluation), ``checkpoints/``, ``episodes.csv`` (every training episode's
reward, success and length: Fig. 8), ``evaluations.npz`` and TensorBoard logs in ``tb/``.
Beside each SB3 zip ``X.zip`` lie ``X.safetensors`` and ``X.json``: its policy without pickle
(:mod:`rl.policies.format`), which ``--init-from``, ``rl evaluate`` and ``rl level-report`` load.
Each checkpoint (and ``model.zip``, ``best_model.zip``) is written whole or not at all
(:func:`rl.training.callbacks.save_checkpoint`); ``--resume`` goes on from the newest complete one,
with ``episodes.csv``, ``evaluations.npz`` and the TensorBoard events cut back to its step
(:mod:`rl.training.resume`). A full disk is one error line naming the folder and its free space.

Every option is checked as it is parsed (the dataclasses' ``__post_init__``, which tyro
runs), so a refused value leaves no run folder behind; so is ``--out``, first thing: a new run
goes into a new or empty folder, or replaces an earlier run there with ``--overwrite``
(:func:`armstrike.check_new_run`).
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from armstrike import (
    UserError,
    check_new_run,
    check_range,
    clear_run,
    commit,
    cpu_model,
    cut_events,
    disk_full_is_one_line,
    output_lock,
    remove_temporaries,
    stderr_is_terminal,
    write_json,
)
from rl.env.config import RewardConfig
from rl.env.core import action_space
from rl.policies.format import (
    check_spaces,
    policy_algorithm,
    policy_files,
    policy_state,
    ppo_kwargs,
    read_policy,
    restore_normalization,
    restore_optimizer,
)
from rl.spec import detector_weights, resolve_runtimes, resolve_spec
from rl.training.callbacks import (
    Checkpoint,
    Curriculum,
    EpisodeLog,
    KeptEval,
    SaveBest,
    replay_buffer_for,
    save_checkpoint,
)
from rl.training.clone import warm_start
from rl.training.config import DEFAULT_TIMESTEPS, TrainArgs
from rl.training.resume import go_on, latest_checkpoint
from rl.training.run import load_run_config, train_args_from_json
from rl.vec.action_curve import VecActionCurve
from rl.vec.factory import make_vec_env

__all__ = ["train"]

log = logging.getLogger(__name__)


def _callbacks(args: TrainArgs, out: Path, eval_env: Any, after_eval: Any = None,
               on_checkpoint: Any = None) -> list[Any]:
    """The run's callbacks: episodes.csv, checkpoints, evaluations (kept across a resume;
    ``after_eval``: SB3's ``callback_after_eval``, e.g. a tuning trial's pruning;
    ``on_checkpoint(steps)``: after each checkpoint)."""
    n = args.n_envs
    curriculum = [Curriculum(args.curriculum_start, args.curriculum_steps)] if args.curriculum_steps else []
    return [
        *curriculum,
        EpisodeLog(out / "episodes.csv", progress_lines=args.progress and not stderr_is_terminal()),
        Checkpoint(max(args.checkpoint_freq // n, 1), str(out / "checkpoints"), name_prefix=args.algo,
                   action_power=args.action_power, on_save=on_checkpoint),
        KeptEval(eval_env, n_eval_episodes=args.eval_episodes, eval_freq=max(args.eval_freq // n, 1),
                 log_path=str(out), deterministic=True, verbose=0,
                 callback_on_new_best=SaveBest(out / "best_model.zip", args.action_power), callback_after_eval=after_eval),
    ]


def _algo_class(algo: str) -> Any:
    """SB3's class of ``algo`` (TQC's from sb3-contrib)."""
    if algo == "tqc":
        try:
            from sb3_contrib import TQC
        except ImportError as exc:
            raise UserError("--algo tqc needs sb3-contrib: pip install sb3-contrib (make venv installs it)") from exc
        return TQC
    import stable_baselines3

    return {"ppo": stable_baselines3.PPO, "sac": stable_baselines3.SAC}[algo]


def _fresh_off_policy(args: TrainArgs, venv: Any, out: Path) -> Any:
    """A new SAC or TQC model with --sac's settings."""
    s = args.sac
    kwargs: dict[str, Any] = {"net_arch": list(s.net_arch), "log_std_init": s.log_std_init}
    extra: dict[str, Any] = {}
    if args.algo == "tqc":
        kwargs["n_quantiles"] = s.n_quantiles
        extra["top_quantiles_to_drop_per_net"] = s.top_quantiles_to_drop_per_net
    return _algo_class(args.algo)(
        "MlpPolicy", venv, learning_rate=s.learning_rate, buffer_size=s.buffer_size,
        learning_starts=s.learning_starts, batch_size=s.batch_size, tau=s.tau, gamma=s.gamma,
        train_freq=s.train_freq, gradient_steps=s.gradient_steps, ent_coef=s.entropy(), policy_kwargs=kwargs,
        tensorboard_log=str(out / "tb"), seed=args.seed, device="cpu", verbose=0, **extra)


class _Linear:
    """SB3's schedule from ``start`` (progress remaining 1) down to 0 at the run's end."""

    def __init__(self, start: float) -> None:
        self.start = start

    def __call__(self, progress_remaining: float) -> float:
        return self.start * progress_remaining


def _schedule(value: float, kind: str) -> float | _Linear:
    return _Linear(value) if kind == "linear" else value


def _fresh(args: TrainArgs, venv: Any, out: Path, policy_kwargs: dict[str, Any]) -> Any:
    """A new PPO model with --ppo's settings and these ``policy_kwargs``."""
    from stable_baselines3 import PPO

    p = args.ppo
    return PPO(
        "MlpPolicy", venv, learning_rate=_schedule(p.learning_rate, p.lr_schedule), n_steps=p.n_steps, batch_size=p.batch_size,
        n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
        vf_coef=p.vf_coef, ent_coef=p.ent_coef, max_grad_norm=p.max_grad_norm,
        policy_kwargs=policy_kwargs, tensorboard_log=str(out / "tb"), seed=args.seed, device="cpu", verbose=0,
    )


def _init_policy(args: TrainArgs) -> tuple[Path, tuple[dict[str, Any], dict[str, Any]] | None]:
    """--init-from's model.zip path, and its policy JSON and tensors (None: the zip is to be
    unpickled, which --allow-pickle allowed); checked before the run folder is made."""
    assert args.init_from is not None
    suffix = args.init_from.suffix
    path = (args.init_from if suffix == ".zip" else args.init_from.with_suffix(".zip") if suffix == ".json"
            else args.init_from / "model.zip")  # a run folder, a checkpoint or an exported policy's JSON
    if policy_files(path)[0].is_file():
        return path, read_policy(path)
    if not path.is_file():
        raise UserError(f"--init-from {args.init_from} has no model.zip: pass a finished `rl train` run folder "
                        "or one of its checkpoints (RUN/checkpoints/ppo_N_steps.zip)")
    if not args.allow_pickle:
        raise UserError(f"--init-from {args.init_from}: its model.zip has no model.json beside it (not saved by "
                        "this rl's train): loading it unpickles it, which runs any code inside; pass "
                        "--allow-pickle if you trust the file")
    return path, None


def _normalized(args: TrainArgs, venv: Any, eval_env: Any) -> tuple[Any, Any]:
    """``venv`` and ``eval_env`` through the policy's action curve (``--action-power``) and under
    VecNormalize as ``--normalize`` asks (the eval env's statistics are the training's, synced
    at each evaluation; its reward is left raw)."""
    if args.action_power != 1.0:
        venv, eval_env = VecActionCurve(venv, args.action_power), VecActionCurve(eval_env, args.action_power)
    if args.normalize == "off":
        return venv, eval_env
    from stable_baselines3.common.vec_env import VecNormalize

    norm_reward = args.normalize == "obs_reward"
    gamma = args.ppo.gamma if args.algo == "ppo" else args.sac.gamma
    return (VecNormalize(venv, norm_obs=True, norm_reward=norm_reward, gamma=gamma),
            VecNormalize(eval_env, training=False, norm_obs=True, norm_reward=False, gamma=gamma))


def _restore_stats(venv: Any, saved: tuple[dict[str, Any], dict[str, Any]] | None, where: str) -> None:
    """Give ``venv`` (VecNormalize or not) the statistics a saved policy was trained under."""
    from stable_baselines3.common.vec_env import VecNormalize

    has = saved is not None and saved[0].get("obs_normalization") is not None
    if isinstance(venv, VecNormalize):
        if has:
            restore_normalization(venv, *saved)
        else:
            log.warning("%s was trained without normalisation: the statistics start afresh", where)
    elif has:
        raise UserError(f"{where} was trained under normalisation (VecNormalize): pass --normalize "
                        f"{'obs_reward' if saved[0]['obs_normalization']['norm_reward'] else 'obs'}")


def _load_buffer(model: Any, path: Path) -> None:
    """Give a resumed off-policy model the replay buffer saved with its checkpoint (the run's
    own pickle, as the checkpoint's zip is), or say that it starts empty."""
    if not path.is_file():
        log.warning("no replay buffer %s: the resumed %s starts with an empty one", path,
                    type(model).__name__)
        return
    try:
        model.load_replay_buffer(path)
    except (OSError, EOFError, ValueError, AttributeError) as exc:
        raise UserError(f"cannot read the replay buffer {path}: {exc}; delete it to resume with an empty "
                        "one") from exc
    buf = model.replay_buffer
    log.info("replay buffer of %d transitions from %s", buf.size() * buf.n_envs, path)


def _model(args: TrainArgs, venv: Any, resume_from: Path | None, init_path: Path | None,
           saved: tuple[dict[str, Any], dict[str, Any]] | None, out: Path) -> tuple[Any, int]:
    """The model: resumed, started from another run's policy (PPO) (``saved``: its JSON and
    tensors; None: unpickle ``init_path``), or fresh; and the steps the starting policy had
    (``--init-from``; else 0)."""
    from stable_baselines3 import PPO

    p = args.ppo
    if resume_from is not None:
        try:
            # its events into this folder's tb/ (the zip names the one it was trained in, maybe moved since)
            model = _algo_class(args.algo).load(resume_from, env=venv, device="cpu", tensorboard_log=str(out / "tb"))
        except (ValueError, KeyError, OSError, RuntimeError) as exc:
            raise UserError(f"cannot resume from {resume_from}: {exc}") from exc
        log.info("resuming %s from %s at %d steps", out, resume_from, model.num_timesteps)
        cut_events(out / "tb", model.num_timesteps)  # before SB3's writer opens its own file
        if args.algo != "ppo":
            _load_buffer(model, replay_buffer_for(resume_from, args.algo, model.num_timesteps))
        _restore_stats(venv, read_policy(resume_from), str(resume_from))
        return model, 0
    if init_path is None and args.algo != "ppo":
        return _fresh_off_policy(args, venv, out), 0
    if init_path is None:
        return _fresh(args, venv, out, {"net_arch": list(p.net_arch), "log_std_init": p.log_std_init}), 0
    if (p.n_steps * args.n_envs) % p.batch_size:
        log.warning("--ppo.n-steps x --n-envs (%d) is not a multiple of --ppo.batch-size (%d)",
                    p.n_steps * args.n_envs, p.batch_size)
    if saved is not None:  # what PPO.load would do, from the safetensors: weights, Adam state, counters
        meta, tensors = saved
        model = _fresh(args, venv, out, ppo_kwargs(meta))
        try:
            model.policy.load_state_dict(policy_state(tensors))
            if "param_groups" in meta.get("optimizer", {}):
                restore_optimizer(model.policy, meta, tensors)
            else:  # an exported policy (rl export, rl/models/) carries no Adam state
                log.info("%s carries no optimizer state (an exported policy): Adam starts afresh", args.init_from)
        except (KeyError, ValueError, RuntimeError) as exc:
            raise UserError(f"cannot start from {init_path}: {exc}") from exc
        init_steps, model._n_updates = int(meta["num_timesteps"]), int(meta.get("n_updates", 0))
        if isinstance(meta.get("run"), dict):  # exported: the steps its own run had started from
            init_steps += int(meta["run"].get("init_timesteps") or 0)
        _restore_stats(venv, saved, f"--init-from {args.init_from}")
    else:
        try:
            model = PPO.load(init_path, env=venv, device="cpu", tensorboard_log=str(out / "tb"), seed=args.seed,
                             learning_rate=_schedule(p.learning_rate, p.lr_schedule), n_steps=p.n_steps, batch_size=p.batch_size,
                             n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda,
                             clip_range=p.clip_range, vf_coef=p.vf_coef, ent_coef=p.ent_coef,
                             max_grad_norm=p.max_grad_norm)
        except (ValueError, KeyError, OSError, RuntimeError) as exc:
            raise UserError(f"cannot start from {init_path}: {exc}") from exc
        init_steps, model.num_timesteps = int(model.num_timesteps), 0
    model.set_random_seed(args.seed)
    init_steps += _steps_before(init_path)
    log.info("starting %s from the policy of %s (%d steps)", out, init_path, init_steps)
    return model, init_steps


def _steps_before(policy: Path) -> int:
    """The steps the run that saved ``policy`` (its model.zip or a checkpoint) had started from,
    when it was itself started with --init-from: a chain of fine-tunings counts every step."""
    folder = policy.parent.parent if policy.parent.name == "checkpoints" else policy.parent
    if not (folder / "config.json").is_file():
        return 0
    return int(load_run_config(folder).get("init_timesteps") or 0)


def _is_run(folder: Path) -> bool:
    """Whether ``folder`` holds a run of ``rl train`` (a ``config.json`` that reads as one)."""
    try:
        load_run_config(folder)
    except UserError:
        return False
    return True


def _check_out(args: TrainArgs) -> bool:
    """Whether a new run may go into ``--out`` (else one error line) and an earlier run there is
    to be deleted first (``--overwrite``); none of the files the run reads may lie inside it then."""
    inputs = [("--init-from", args.init_from), ("--noise-from", args.noise_from), ("--detector", args.detector),
              ("--native-detector", args.native_detector), ("--window-detector", args.window_detector),
              ("--appearance", args.appearance)]
    return check_new_run(args.out, "rl train", _is_run, overwrite=args.overwrite, inputs=inputs)


def train(args: TrainArgs, after_eval: Any = None) -> int:
    """Train (or resume) and write the run folder; returns 0.

    ``after_eval``: an SB3 callback run after each evaluation (its ``parent`` is the
    ``EvalCallback``; returning False stops the training there, as `rl tune`'s pruning does).
    """
    fresh = args.resume is None
    if fresh:  # before anything is made or measured
        _check_out(args)
    import stable_baselines3
    import torch

    resume_from: Path | None = None
    prev_wall_s = 0.0
    carried: dict[str, Any] = {}
    if args.resume is not None:
        cfg = load_run_config(args.resume)
        carried = {k: cfg[k] for k in ("init_from", "init_timesteps", "warm_start") if k in cfg}
        prev_wall_s = float(check_range(f"{args.resume / 'config.json'}: wall_time_s", cfg.get("wall_time_s", 0.0),
                                        0, hint="mend it or start a new run"))
        own = train_args_from_json(cfg, args.resume / "config.json")
        resume_from = latest_checkpoint(args.resume, own.algo)
        found = policy_algorithm(resume_from)
        if found not in (None, own.algo):  # config.json's algo was edited
            raise UserError(f"{args.resume / 'config.json'}: algo {own.algo!r}, but {resume_from.name} is a "
                            f"{found} model: set algo back to {found!r} (a run keeps its algorithm)")
        args = replace(own, out=args.resume, progress=args.progress, vec=args.vec or own.vec,
                       total_timesteps=args.total_timesteps or own.total_timesteps)
    if args.vec is None:
        args = replace(args, vec="pool")
    if args.total_timesteps is None:
        args = replace(args, total_timesteps=DEFAULT_TIMESTEPS)
    overrides = {k: v for k, v in (("ball_y_range_m", args.ball_y_range_m), ("ball_x_m", args.ball_x_m))
                 if v is not None}
    spec = resolve_spec(args.env, args.detector, reward=RewardConfig(shaping=args.shaping, no_contact_final=args.no_contact_final),
                        noise=args.noise_model(), **overrides, **args.overrides())
    spec = resolve_runtimes(spec)  # measured once here; config.json names what the envs run
    init_path: Path | None = None
    saved = None
    if args.init_from is not None and resume_from is None:
        init_path, saved = _init_policy(args)
        if saved is not None:  # the level's spaces, before the run folder is made
            check_spaces(saved[0], spec.task.layout.space(), action_space(), f"--init-from {args.init_from}")
    out = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create run folder {out}: {exc.strerror}") from exc
    # one process writes a run folder at a time; a full disk is one line
    with output_lock(out), disk_full_is_one_line(out, lambda: go_on(out, args.algo)):
        if fresh and _check_out(args):  # checked again, now that the folder is this process's
            clear_run(out)
        remove_temporaries(out)  # a killed run's, which no one else removes
        torch.set_num_threads(1)
        warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
        venv, eval_env = _normalized(args, make_vec_env(spec, args.n_envs, args.seed, args.vec),
                                     make_vec_env(spec, 1, args.seed + 10_000, "dummy"))
        try:
            model, init_steps = _model(args, venv, resume_from, init_path, saved, out)
        except BaseException:
            venv.close()
            eval_env.close()
            raise
        if args.warm_start != "none" and resume_from is None:
            carried = {"warm_start": warm_start(args, model, venv, spec, out)}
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
            "perception": asdict(spec.perception),
            **({"looks": {"from": spec.looks_from, "config": asdict(spec.looks)}} if spec.looks is not None else {}),
            "seed": args.seed,
            **({"runtimes": {"detector": spec.detector.backend, "native": spec.detector.native_backend},
                "detectors": detector_weights(spec)} if spec.detector is not None and spec.detector.is_checkpoint else {}),
            **({"init_from": str(args.init_from), "init_timesteps": init_steps} if init_path is not None else carried),
            "versions": {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__},
            "cpu": cpu_model(),
            "commit": commit(),
        }
        # Until this session's steps are done, config.json keeps what the run had done before
        # (a run killed now still records its earlier wall time and steps).
        past = {"wall_time_s": prev_wall_s, "timesteps": int(model.num_timesteps)} if resume_from else {}
        write_json(out / "config.json", resolved | past, indent=2, default=str, allow_nan=False)
        remaining = args.total_timesteps - model.num_timesteps
        t0 = time.perf_counter()

        def to_checkpoint(steps: int) -> None:  # a run killed later keeps the time it took to its last one
            write_json(out / "config.json", resolved | {"wall_time_s": prev_wall_s + time.perf_counter() - t0,
                                                        "timesteps": steps}, indent=2, default=str, allow_nan=False)

        callbacks: list[Any] = []
        try:
            if remaining > 0:
                callbacks = _callbacks(args, out, eval_env, after_eval, to_checkpoint)
                for cb in callbacks:
                    if isinstance(cb, Curriculum):
                        cb.prime(venv, model.num_timesteps)
                model.learn(remaining, callback=callbacks, tb_log_name=args.algo,
                            reset_num_timesteps=resume_from is None,
                            progress_bar=args.progress and stderr_is_terminal())
        finally:
            venv.close()
            eval_env.close()
        wall = time.perf_counter() - t0
        # the replay buffer too: a resume past --total-timesteps goes on with its experience
        save_checkpoint(model, out / "model.zip", args.action_power, None if args.algo == "ppo" else
                        replay_buffer_for(out / "model.zip", args.algo, model.num_timesteps))
        seen = None if spec.perception.source == "oracle" else next(  # an oracle env's info also names "detected"
            (cb.perception for cb in callbacks if isinstance(cb, EpisodeLog) and cb.perception["steps"]), None)
        write_json(out / "config.json", resolved | {"wall_time_s": prev_wall_s + wall, "timesteps": model.num_timesteps}
                   | ({"perception_steps": seen} if seen else {}), indent=2, default=str, allow_nan=False)
        done = model.num_timesteps - (args.total_timesteps - remaining)
        shares = (f", {100 * seen['windowed'] / seen['steps']:.0f} % of them windowed and "
                  f"{100 * seen['full_frames'] / seen['steps']:.0f} % full frames" if seen else "")
        print(f"trained {model.num_timesteps} steps in {wall:.0f} s ({done / max(wall, 1e-9):.0f} steps/s on "
              f"{cpu_model()}{shares}); run folder {out}/ "
              "(model.zip with model.safetensors and model.json, best_model.*, episodes.csv, tb/)")
    return 0
