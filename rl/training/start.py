"""How a run of ``rl train`` starts: the table of learners, and a start that is one of
:class:`Fresh`, :class:`Resume` or :class:`InitFrom`.

:data:`LEARNERS` holds each algorithm's SB3 class and the one place its keyword arguments are
written from the run's options. :func:`resolve_start` turns ``--resume`` / ``--init-from`` into
a start and checks it (and ``--out``) before the run folder exists; the start then builds the
model over the run's vector env (:meth:`Fresh.build` and the others: a :class:`Built`), with
what ``config.json`` records of how it started (``--init-from``'s chain and its steps, or the
warm start's report). :class:`Resume` also owns what a resume carries: the replay buffer, the
VecNormalize statistics and the TensorBoard events cut back to its step.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from armstrike import UserError, check_range, cut_events
from rl.policies.format import (
    policy_algorithm,
    policy_files,
    policy_state,
    ppo_kwargs,
    read_policy,
    restore_normalization,
    restore_optimizer,
)
from rl.spec import RunSpec
from rl.training.callbacks import replay_buffer_for
from rl.training.clone import warm_start
from rl.training.config import DEFAULT_TIMESTEPS, TrainArgs
from rl.training.envs import OBS_STD_FLOOR
from rl.training.resume import latest_checkpoint
from rl.training.run import check_out, load_run_config, train_args_from_json

__all__ = ["LEARNERS", "Built", "Fresh", "InitFrom", "Learner", "Resume", "Start", "resolve_start", "restore_stats"]

log = logging.getLogger(__name__)

Saved = tuple[dict[str, Any], dict[str, Any]]
"""A saved policy's JSON and tensors (:func:`rl.policies.format.read_policy`)."""


class _Linear:
    """SB3's schedule from ``start`` (progress remaining 1) down to 0 at the run's end."""

    def __init__(self, start: float) -> None:
        self.start = start

    def __call__(self, progress_remaining: float) -> float:
        return self.start * progress_remaining


def _schedule(value: float, kind: str) -> float | _Linear:
    return _Linear(value) if kind == "linear" else value


def _ppo_class() -> Any:
    from stable_baselines3 import PPO

    return PPO


def _sac_class() -> Any:
    from stable_baselines3 import SAC

    return SAC


def _tqc_class() -> Any:
    try:
        from sb3_contrib import TQC
    except ImportError as exc:
        raise UserError("--algo tqc needs sb3-contrib: pip install sb3-contrib (make venv installs it)") from exc
    return TQC


def _ppo_kwargs(args: TrainArgs) -> dict[str, Any]:
    p = args.ppo
    return {"learning_rate": _schedule(p.learning_rate, p.lr_schedule), "n_steps": p.n_steps,
            "batch_size": p.batch_size, "n_epochs": p.n_epochs, "gamma": p.gamma, "gae_lambda": p.gae_lambda,
            "clip_range": p.clip_range, "vf_coef": p.vf_coef, "ent_coef": p.ent_coef,
            "max_grad_norm": p.max_grad_norm}


def _ppo_policy(args: TrainArgs) -> dict[str, Any]:
    return {"net_arch": list(args.ppo.net_arch), "log_std_init": args.ppo.log_std_init}


def _off_policy_kwargs(args: TrainArgs) -> dict[str, Any]:
    s = args.sac
    return {"learning_rate": s.learning_rate, "buffer_size": s.buffer_size, "learning_starts": s.learning_starts,
            "batch_size": s.batch_size, "tau": s.tau, "gamma": s.gamma, "train_freq": s.train_freq,
            "gradient_steps": s.gradient_steps, "ent_coef": s.entropy(),
            **({"top_quantiles_to_drop_per_net": s.top_quantiles_to_drop_per_net} if args.algo == "tqc" else {})}


def _off_policy_policy(args: TrainArgs) -> dict[str, Any]:
    s = args.sac
    return {"net_arch": list(s.net_arch), "log_std_init": s.log_std_init,
            **({"n_quantiles": s.n_quantiles} if args.algo == "tqc" else {})}


@dataclass(frozen=True)
class Learner:
    """One algorithm of ``rl train``: its SB3 class and its keyword arguments from the options."""

    cls: Callable[[], Any]
    """SB3's class (imported when asked: TQC's needs sb3-contrib)."""
    kwargs: Callable[[TrainArgs], dict[str, Any]]
    """The algorithm's hyperparameters (``--ppo.*`` or ``--sac.*``)."""
    policy_kwargs: Callable[[TrainArgs], dict[str, Any]]
    """A new policy's shape."""

    def new(self, args: TrainArgs, venv: Any, out: Path, policy_kwargs: dict[str, Any] | None = None) -> Any:
        """A new model over ``venv`` (``policy_kwargs``: another policy's shape; None: the options'):
        an MLP over the observation vector, or over a ``Dict`` of the frame and the arm's slots
        (the pixels source: SB3's ``MultiInputPolicy``, a CNN on the frame)."""
        from gymnasium import spaces

        policy = "MultiInputPolicy" if isinstance(venv.observation_space, spaces.Dict) else "MlpPolicy"
        return self.cls()(policy, venv, **self.kwargs(args),
                          policy_kwargs=self.policy_kwargs(args) if policy_kwargs is None else policy_kwargs,
                          tensorboard_log=str(out / "tb"), seed=args.seed, device="cpu", verbose=0)


LEARNERS: dict[str, Learner] = {
    "ppo": Learner(_ppo_class, _ppo_kwargs, _ppo_policy),
    "sac": Learner(_sac_class, _off_policy_kwargs, _off_policy_policy),
    "tqc": Learner(_tqc_class, _off_policy_kwargs, _off_policy_policy),
}
"""The learners ``--algo`` names (PPO, the paper's, first)."""


def restore_stats(venv: Any, saved: Saved | None, where: str) -> None:
    """Give ``venv`` (VecNormalize or not) the statistics a saved policy was trained under."""
    from stable_baselines3.common.vec_env import VecNormalize

    has = saved is not None and saved[0].get("obs_normalization") is not None
    if isinstance(venv, VecNormalize):
        if has:
            restore_normalization(venv, *saved)  # type: ignore[misc]
        else:
            log.warning("%s was trained without normalisation: the statistics start afresh", where)
    elif has:
        raise UserError(f"{where} was trained under normalisation (VecNormalize): pass --normalize "
                        f"{'obs_reward' if saved[0]['obs_normalization']['norm_reward'] else 'obs'}")  # type: ignore[index]


@dataclass(frozen=True)
class Built:
    """What a start built: the model, the options the run goes on with, and what ``config.json``
    records of how it started (``init_from`` and ``init_timesteps``, or ``warm_start``)."""

    model: Any
    args: TrainArgs
    started: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Fresh:
    """A new policy (``--warm-start striker`` clones the striker into it: :mod:`rl.training.clone`)."""

    def build(self, args: TrainArgs, venv: Any, out: Path, spec: RunSpec) -> Built:
        """The model, the striker cloned into it where ``--warm-start`` asks."""
        model = LEARNERS[args.algo].new(args, venv, out)
        if args.warm_start == "none":
            return Built(model, args)
        return Built(model, args, {"warm_start": warm_start(args, model, venv, spec, out)})


@dataclass(frozen=True)
class Resume:
    """Go on with the run in ``run`` from its newest complete checkpoint."""

    run: Path
    checkpoint: Path
    carried: dict[str, Any] = field(default_factory=dict)
    """What the run's config.json records of its start (``init_from``, ``init_timesteps``,
    ``warm_start``), kept in the resumed run's."""
    wall_time_s: float = 0.0
    """The run's wall time so far."""

    def build(self, args: TrainArgs, venv: Any, out: Path, spec: RunSpec) -> Built:
        """The checkpoint's model over ``venv``, its replay buffer and statistics restored, the
        TensorBoard events cut back to its step; how the run had started, carried."""
        try:
            # its events into this folder's tb/ (the zip names the one it was trained in, maybe moved since)
            model = LEARNERS[args.algo].cls().load(self.checkpoint, env=venv, device="cpu",
                                                   tensorboard_log=str(out / "tb"))
        except (ValueError, KeyError, OSError, RuntimeError) as exc:
            raise UserError(f"cannot resume from {self.checkpoint}: {exc}") from exc
        log.info("resuming %s from %s at %d steps", out, self.checkpoint, model.num_timesteps)
        cut_events(out / "tb", model.num_timesteps)  # before SB3's writer opens its own file
        if args.algo != "ppo":
            _load_buffer(model, replay_buffer_for(self.checkpoint, args.algo, model.num_timesteps))
        restore_stats(venv, read_policy(self.checkpoint), str(self.checkpoint))
        return Built(model, args, self.carried)


@dataclass(frozen=True)
class InitFrom:
    """A new PPO run from another run's policy: ``path`` (its zip), ``saved`` (its JSON and
    tensors; None: the zip is to be unpickled, which --allow-pickle allowed)."""

    path: Path
    saved: Saved | None

    def build(self, args: TrainArgs, venv: Any, out: Path, spec: RunSpec) -> Built:
        """The model with the policy's weights (and Adam's state where it carries one), the
        options with the network's shape as loaded, and the steps of its whole chain."""
        p, ppo = args.ppo, LEARNERS["ppo"]
        if (p.n_steps * args.n_envs) % p.batch_size:
            log.warning("--ppo.n-steps x --n-envs (%d) is not a multiple of --ppo.batch-size (%d)",
                        p.n_steps * args.n_envs, p.batch_size)
        if self.saved is not None:  # what PPO.load would do, from the safetensors: weights, Adam state, counters
            meta, tensors = self.saved
            model = ppo.new(args, venv, out, ppo_kwargs(meta))
            try:
                model.policy.load_state_dict(policy_state(meta, tensors))
                if "param_groups" in meta.get("optimizer", {}):
                    restore_optimizer(model.policy, meta, tensors)
                else:  # an exported policy (rl export, rl/models/) carries no Adam state
                    log.info("%s carries no optimizer state (an exported policy): Adam starts afresh", args.init_from)
            except (KeyError, ValueError, RuntimeError) as exc:
                raise UserError(f"cannot start from {self.path}: {exc}") from exc
            init_steps, model._n_updates = int(meta["num_timesteps"]), int(meta.get("n_updates", 0))
            if isinstance(meta.get("run"), dict):  # exported: the steps its own run had started from
                init_steps += int(meta["run"].get("init_timesteps") or 0)
            restore_stats(venv, self.saved, f"--init-from {args.init_from}")
        else:
            try:
                model = ppo.cls().load(self.path, env=venv, device="cpu", tensorboard_log=str(out / "tb"),
                                       seed=args.seed, **ppo.kwargs(args))
            except (ValueError, KeyError, OSError, RuntimeError) as exc:
                raise UserError(f"cannot start from {self.path}: {exc}") from exc
            init_steps, model.num_timesteps = int(model.num_timesteps), 0
        model.set_random_seed(args.seed)
        init_steps += _steps_before(self.path)
        log.info("starting %s from the policy of %s (%d steps)", out, args.init_from, init_steps)
        return Built(model, _as_loaded(args, model), {"init_from": str(args.init_from), "init_timesteps": init_steps})


def _as_loaded(args: TrainArgs, model: Any) -> TrainArgs:
    """``args`` with the network's shape of the loaded ``model`` (config.json says what ran)."""
    kw = model.policy_kwargs
    arch = kw.get("net_arch", list(args.ppo.net_arch))
    if isinstance(arch, list) and tuple(arch) != tuple(args.ppo.net_arch):
        log.warning("--init-from: the network keeps its shape %s (not --ppo.net-arch %s)", arch,
                    list(args.ppo.net_arch))
    return replace(args, ppo=replace(args.ppo, net_arch=tuple(arch) if isinstance(arch, list) else args.ppo.net_arch,
                                     log_std_init=float(kw.get("log_std_init", args.ppo.log_std_init))))


Start = Fresh | Resume | InitFrom


def resolve_start(args: TrainArgs) -> tuple[Start, TrainArgs]:
    """The run's start, checked before the run folder is made, and the options it runs with (a
    resume's own, from its config.json, with this call's --out, --progress, --vec and
    --total-timesteps where given; unset ones at their defaults).

    Raises:
        UserError: a new run's ``--out`` that holds something else (:func:`rl.training.run.check_out`),
            a run folder that is not one, a config.json whose algorithm its checkpoint is not,
            an --init-from without a policy (or one to unpickle without --allow-pickle).
    """
    start, args = _start(args)
    if isinstance(start, Fresh) and args.obs_std_floor is None:  # config.json records the floor a new run uses
        args = replace(args, obs_std_floor=OBS_STD_FLOOR)
    return start, replace(args, vec=args.vec or "pool", total_timesteps=args.total_timesteps or DEFAULT_TIMESTEPS)


def _start(args: TrainArgs) -> tuple[Start, TrainArgs]:
    if args.resume is None:
        check_out(args)  # first, before anything is made or measured
    if args.resume is not None:
        cfg = load_run_config(args.resume)
        carried = {k: cfg[k] for k in ("init_from", "init_timesteps", "warm_start") if k in cfg}
        wall = float(check_range(f"{args.resume / 'config.json'}: wall_time_s", cfg.get("wall_time_s", 0.0),
                                 0, hint="mend it or start a new run"))
        own = train_args_from_json(cfg, args.resume / "config.json")
        checkpoint = latest_checkpoint(args.resume, own.algo)
        found = policy_algorithm(checkpoint)
        if found not in (None, own.algo):  # config.json's algo was edited
            raise UserError(f"{args.resume / 'config.json'}: algo {own.algo!r}, but {checkpoint.name} is a "
                            f"{found} model: set algo back to {found!r} (a run keeps its algorithm)")
        own = replace(own, out=args.resume, progress=args.progress, vec=args.vec or own.vec,
                      total_timesteps=args.total_timesteps or own.total_timesteps)
        return Resume(args.resume, checkpoint, carried, wall), own
    if args.init_from is not None:
        return InitFrom(*_init_policy(args)), args
    return Fresh(), args


def _init_policy(args: TrainArgs) -> tuple[Path, Saved | None]:
    """--init-from's model.zip path, and its policy JSON and tensors (None: the zip is to be
    unpickled, which --allow-pickle allowed)."""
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


def _steps_before(policy: Path) -> int:
    """The steps the run that saved ``policy`` (its model.zip or a checkpoint) had started from,
    when it was itself started with --init-from: a chain of fine-tunings counts every step."""
    folder = policy.parent.parent if policy.parent.name == "checkpoints" else policy.parent
    if not (folder / "config.json").is_file():
        return 0
    return int(load_run_config(folder).get("init_timesteps") or 0)
