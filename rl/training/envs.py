"""The vector envs a run of ``rl train`` learns and is evaluated in: ``--n-envs`` seeded envs of
its spec and one eval env, through the policy's action curve and VecNormalize as the options ask."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from gymnasium import spaces

from rl.perception.pixels import ARM_KEY
from rl.spec import RunSpec
from rl.training.config import TrainArgs
from rl.vec.curve import VecActionCurve
from rl.vec.factory import make_vec_env

__all__ = ["OBS_STD_FLOOR", "SB3_EPSILON", "evaluates", "norm_epsilon", "training_envs"]

OBS_STD_FLOOR = 0.01
"""A new run's ``--obs-std-floor`` (metres, m/s)."""
SB3_EPSILON = 1e-8
"""VecNormalize's own epsilon (``--obs-std-floor 0``, and every policy saved before the option)."""


def norm_epsilon(args: TrainArgs, saved: Any = None) -> float:
    """VecNormalize's epsilon for this run: ``--obs-std-floor`` squared where given, else that of
    ``saved`` (a resume's checkpoint, an --init-from policy: its JSON and tensors) where it was
    normalised, else :data:`OBS_STD_FLOOR` squared."""
    if args.obs_std_floor is not None:
        return max(args.obs_std_floor ** 2, SB3_EPSILON)
    norm = saved[0].get("obs_normalization") if saved is not None else None
    return float(norm["epsilon"]) if norm else OBS_STD_FLOOR ** 2


def evaluates(args: TrainArgs, remaining: int) -> bool:
    """Whether an evaluation falls within the ``remaining`` env steps of this session: SB3 steps
    its ``--n-envs`` envs in whole rollouts (PPO: ``--ppo.n-steps`` each; SAC and TQC:
    ``--sac.train-freq``), and the evaluation callback fires every ``--eval-freq`` //
    ``--n-envs`` of those calls."""
    n = args.n_envs
    if remaining <= 0:
        return False
    per_call = args.ppo.n_steps if args.algo == "ppo" else max(int(args.sac.train_freq), 1)
    calls = -(-remaining // (per_call * n)) * per_call
    return max(args.eval_freq // n, 1) <= calls


@contextmanager
def training_envs(args: TrainArgs, spec: RunSpec, epsilon: float = OBS_STD_FLOOR ** 2,
                  evaluate: bool = True) -> Iterator[tuple[Any, Any]]:
    """The training envs (``--n-envs`` of them, seeded from ``--seed``, spread as ``--vec`` says)
    and the eval env (one, seeded from ``--seed`` + 10000; None where no evaluation falls in the
    run, ``evaluate`` false: :func:`evaluates`), through the action curve (``--action-power``)
    and under VecNormalize as ``--normalize`` asks: the eval env's statistics are the
    training's, synced at each evaluation, and its reward is left raw; both with ``epsilon``
    (:func:`norm_epsilon`). On the pixels source only the arm's slots are normalised, not the
    frame. Both are closed when the block ends."""
    envs = _built_envs(args, spec, epsilon, evaluate)
    try:
        yield envs
    finally:
        for env in envs:
            if env is not None:
                env.close()


def _built_envs(args: TrainArgs, spec: RunSpec, epsilon: float, evaluate: bool) -> tuple[Any, Any]:
    """:func:`training_envs`'s pair, built."""
    venv = make_vec_env(spec, args.n_envs, args.seed, args.vec)
    eval_env = make_vec_env(spec, 1, args.seed + 10_000, "dummy") if evaluate else None
    if args.action_power != 1.0:
        venv = VecActionCurve(venv, args.action_power)
        eval_env = VecActionCurve(eval_env, args.action_power) if eval_env is not None else None
    if args.normalize == "off":
        return venv, eval_env
    from stable_baselines3.common.vec_env import VecNormalize

    norm_reward = args.normalize == "obs_reward"
    gamma = args.ppo.gamma if args.algo == "ppo" else args.sac.gamma
    keys = {"norm_obs_keys": [ARM_KEY]} if isinstance(venv.observation_space, spaces.Dict) else {}
    venv = VecNormalize(venv, norm_obs=True, norm_reward=norm_reward, gamma=gamma, epsilon=epsilon, **keys)
    if eval_env is not None:
        eval_env = VecNormalize(eval_env, training=False, norm_obs=True, norm_reward=False, gamma=gamma,
                                epsilon=epsilon, **keys)
    return venv, eval_env
