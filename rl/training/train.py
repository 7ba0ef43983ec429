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

from gymnasium import spaces

from armstrike import (
    UserError,
    check_new_run,
    clear_run,
    commit,
    cpu_model,
    disk_full_is_one_line,
    output_lock,
    remove_temporaries,
    stderr_is_terminal,
)
from rl.env.config import RewardConfig
from rl.env.core import action_space
from rl.perception.pixels import ARM_KEY
from rl.policies.format import check_spaces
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
from rl.training.resume import go_on
from rl.training.run import RunFolder, load_run_config
from rl.training.start import Fresh, InitFrom, Resume, resolve_start
from rl.vec.curve import VecActionCurve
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
    keys = {"norm_obs_keys": [ARM_KEY]} if isinstance(venv.observation_space, spaces.Dict) else {}  # not the frame
    return (VecNormalize(venv, norm_obs=True, norm_reward=norm_reward, gamma=gamma, **keys),
            VecNormalize(eval_env, training=False, norm_obs=True, norm_reward=False, gamma=gamma, **keys))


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
              ("--looks", args.appearance)]
    return check_new_run(args.out, "rl train", _is_run, overwrite=args.overwrite, inputs=inputs)


def train(args: TrainArgs, after_eval: Any = None) -> int:
    """Train (or resume) and write the run folder; returns 0.

    ``after_eval``: an SB3 callback run after each evaluation (its ``parent`` is the
    ``EvalCallback``; returning False stops the training there, as `rl tune`'s pruning does).
    """
    code = commit()  # the code this process runs: read now, before a long warm start or a commit made meanwhile
    fresh = args.resume is None
    if fresh:  # before anything is made or measured
        _check_out(args)
    import stable_baselines3
    import torch

    start, args = resolve_start(args)
    resume = start if isinstance(start, Resume) else None
    prev_wall_s = resume.wall_time_s if resume is not None else 0.0
    if args.vec is None:
        args = replace(args, vec="pool")
    if args.total_timesteps is None:
        args = replace(args, total_timesteps=DEFAULT_TIMESTEPS)
    overrides = {k: v for k, v in (("ball_y_range_m", args.ball_y_range_m), ("ball_x_m", args.ball_x_m))
                 if v is not None}
    spec = resolve_spec(args.env, args.detector, reward=RewardConfig(shaping=args.shaping, no_contact_final=args.no_contact_final),
                        noise=args.noise_model(), **overrides, **args.overrides())
    spec = resolve_runtimes(spec)  # measured once here; config.json names what the envs run
    if isinstance(start, InitFrom) and start.saved is not None:  # the level's spaces, before the run folder is made
        check_spaces(start.saved[0], spec.observation_space, action_space(), f"--init-from {args.init_from}")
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
            model, init_steps = start.build(args, venv, out)
        except BaseException:
            venv.close()
            eval_env.close()
            raise
        carried = resume.carried if resume is not None else {}
        if args.warm_start != "none" and isinstance(start, Fresh):
            carried = {"warm_start": warm_start(args, model, venv, spec, out)}
        if isinstance(start, InitFrom):  # the network is the loaded one: say so in config.json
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
            **({"init_from": str(args.init_from), "init_timesteps": init_steps} if isinstance(start, InitFrom)
               else carried),
            "versions": {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__},
            "cpu": cpu_model(),
            "commit": code,
        }
        # Until this session's steps are done, config.json keeps what the run had done before
        # (a run killed now still records its earlier wall time and steps).
        folder = RunFolder(out)
        folder.start(resolved, *((prev_wall_s, model.num_timesteps) if resume is not None else ()))
        remaining = args.total_timesteps - model.num_timesteps
        t0 = time.perf_counter()

        def to_checkpoint(steps: int) -> None:  # a run killed later keeps the time it took to its last one
            folder.checkpoint(prev_wall_s + time.perf_counter() - t0, steps)

        callbacks: list[Any] = []
        try:
            if remaining > 0:
                callbacks = _callbacks(args, out, eval_env, after_eval, to_checkpoint)
                for cb in callbacks:
                    if isinstance(cb, Curriculum):
                        cb.prime(venv, model.num_timesteps)
                model.learn(remaining, callback=callbacks, tb_log_name=args.algo,
                            reset_num_timesteps=resume is None,
                            progress_bar=args.progress and stderr_is_terminal())
        finally:
            venv.close()
            eval_env.close()
        wall = time.perf_counter() - t0
        # the replay buffer too: a resume past --total-timesteps goes on with its experience
        save_checkpoint(model, out / "model.zip", args.action_power, None if args.algo == "ppo" else
                        replay_buffer_for(out / "model.zip", args.algo, model.num_timesteps))
        seen = None if not spec.perception.perceives else next(  # an oracle env's info also names "detected"
            (cb.perception for cb in callbacks if isinstance(cb, EpisodeLog) and cb.perception["steps"]), None)
        folder.checkpoint(prev_wall_s + wall, model.num_timesteps, **({"perception_steps": seen} if seen else {}))
        done = model.num_timesteps - (args.total_timesteps - remaining)
        shares = (f", {100 * seen['windowed'] / seen['steps']:.0f} % of them windowed and "
                  f"{100 * seen['full_frames'] / seen['steps']:.0f} % full frames" if seen else "")
        print(f"trained {model.num_timesteps} steps in {wall:.0f} s ({done / max(wall, 1e-9):.0f} steps/s on "
              f"{cpu_model()}{shares}); run folder {out}/ "
              "(model.zip with model.safetensors and model.json, best_model.*, episodes.csv, tb/)")
    return 0
