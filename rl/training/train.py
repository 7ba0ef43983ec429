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
(:func:`rl.training.run.check_out`).

:func:`train` reads top-down: the start (:mod:`rl.training.start`), the spec, the run folder
(:class:`rl.training.run.RunFolder`), the vector envs (:mod:`rl.training.envs`), the model,
the callbacks, learning, and the final policy.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

from armstrike import commit, cpu_model, stderr_is_terminal
from rl.env.config import RewardConfig
from rl.env.core import action_space
from rl.policies.format import check_spaces, read_policy
from rl.spec import RunSpec, resolve_spec
from rl.training.callbacks import EpisodeLog, replay_buffer_for, run_callbacks, save_checkpoint
from rl.training.config import TrainArgs
from rl.training.envs import evaluates, norm_epsilon, training_envs
from rl.training.run import RunFolder, run_config
from rl.training.start import InitFrom, Resume, resolve_start

__all__ = ["train"]


def _spec(args: TrainArgs) -> RunSpec:
    """The run's spec from its options, its runtimes measured and named once (config.json names
    what the envs run)."""
    overrides = {k: v for k, v in (("ball_y_range_m", args.ball_y_range_m), ("ball_x_m", args.ball_x_m))
                 if v is not None}
    reward = RewardConfig(shaping=args.shaping, no_contact_final=args.no_contact_final)
    noise = args.noise_model()
    return resolve_spec(args.env, args.detector, reward=reward, noise=noise, **overrides, **args.overrides())


def train(args: TrainArgs, after_eval: Any = None) -> int:
    """Train (or resume) and write the run folder; returns 0.

    ``after_eval``: an SB3 callback run after each evaluation (its ``parent`` is the
    ``EvalCallback``; returning False stops the training there, as `rl tune`'s pruning does).
    """
    code = commit()  # the code this process runs: read now, before a long warm start or a commit made meanwhile
    start, args = resolve_start(args)  # a new run's --out is checked first, before anything is made or measured
    import stable_baselines3
    import torch

    spec = _spec(args)
    if isinstance(start, InitFrom) and start.saved is not None:  # the level's spaces, before the run folder is made
        check_spaces(start.saved[0], spec.observation_space, action_space(), f"--init-from {args.init_from}")
    resume = start if isinstance(start, Resume) else None
    prev_wall_s = resume.wall_time_s if resume is not None else 0.0
    with RunFolder.open(args, new=resume is None) as folder:
        out = folder.path
        torch.set_num_threads(1)
        warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
        saved = start.saved if isinstance(start, InitFrom) else read_policy(start.checkpoint) if resume else None
        done_before = int(saved[0].get("num_timesteps", 0)) if resume is not None and saved is not None else 0
        with training_envs(args, spec, norm_epsilon(args, saved),
                           evaluates(args, args.total_timesteps - done_before)) as (venv, eval_env):
            built = start.build(args, venv, out, spec)
            model, args = built.model, built.args
            versions = {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__}
            # Until this session's steps are done, config.json keeps what the run had done before
            # (a run killed now still records its earlier wall time and steps).
            folder.start(run_config(args, spec, built.started, versions, code),
                         *((prev_wall_s, model.num_timesteps) if resume is not None else ()))
            remaining = args.total_timesteps - model.num_timesteps
            t0 = time.perf_counter()

            def to_checkpoint(steps: int) -> None:  # a run killed later keeps the time it took to its last one
                folder.checkpoint(prev_wall_s + time.perf_counter() - t0, steps)

            callbacks: list[Any] = []
            if remaining > 0:
                callbacks = run_callbacks(args, out, venv, eval_env, model.num_timesteps, after_eval, to_checkpoint)
                model.learn(remaining, callback=callbacks, tb_log_name=args.algo,
                            reset_num_timesteps=resume is None,
                            progress_bar=args.progress and stderr_is_terminal())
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
          f"(model.zip with model.safetensors and model.json, {'best_model.*, ' if (out / 'best_model.zip').is_file() else ''}"
          "episodes.csv, tb/)")
    return 0
