"""Building envs from a :class:`~rl.spec.RunSpec`: env thunks, then a vector env over them.

As SB3's ``make_vec_env`` (with the perception factory's wrappers in the part of its
``wrapper_class``, :func:`rl.perception.factory.wrappers_for`): :func:`env_thunks` gives one
seeded thunk per env (the env, its perception as a batch of one or its sensor,
:class:`EpisodeSchedule`, ``Monitor``), then :func:`make_vec_env` puts them in a vector env:

- oracle mode: SB3's :class:`SubprocVecEnv` (one process per env) or :class:`DummyVecEnv`;
- detector and tracker modes, ``vec="pool"`` (the default, the fastest measured by ``rl
  bench``): :class:`rl.vec.chunked_subproc.ChunkedSubprocVecEnv`, one process per core, each
  stepping a chunk of sensed envs and detecting their frames in one batch
  (:func:`rl.perception.factory.perceive_vec` in the worker, with its own one-thread
  detector); the main process only runs the policy;
- ``vec="subproc"``: SB3's :class:`SubprocVecEnv`, one env per process, each with its own
  one-thread detector (a batch of one, :class:`~rl.perception.wrappers.PerceivedEnv`);
- ``vec="dummy"``: every env in this process, one batched detection per step.

:func:`make_env` builds one env (what :func:`gymnasium.make` gives, through
:func:`make_registered`).

Evaluation uses the same envs with an :class:`EpisodeSchedule` per env: env ``i`` plays
episodes ``i, i + n, i + 2n, ...``, each with its own seed, so that every policy meets the
same starts (paired evaluation) whichever vector env runs them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from armstrike import available_memory_mib, check_at_least
from rl.env.core import BucketStrikeEnv
from rl.perception.factory import EnvWrapper, VecWrapper, wrappers_for
from rl.spec import DetectorArg, RunSpec, resolve_spec
from rl.vec.chunked_subproc import ChunkedSubprocVecEnv, chunk_sizes

__all__ = ["ENV_MEMORY_MIB", "MAX_N_ENVS", "EpisodeSchedule", "VecKind", "check_n_envs", "child_seeds", "env_thunks",
           "make_env", "make_registered", "make_vec_env", "usable_cores"]

VecKind = Literal["pool", "subproc", "dummy"]
"""How the envs are spread over processes (see the module docstring)."""


MAX_N_ENVS = 1000
"""The most envs one command makes: PyBullet holds at most 1024 worlds in one process, and
``--vec dummy`` puts every env there (beside an eval env)."""
ENV_MEMORY_MIB = 40
"""Memory one env takes at least, MiB (its PyBullet world and env: 35 MiB measured in one
process, oracle mode, 6 of them the simple broadphase's proxy slots: :class:`sim.World`);
``--n-envs`` is bounded by the memory available over this too."""


def check_n_envs(n_envs: int, option: str = "--n-envs") -> int:
    """``n_envs`` if it is a count from 1 to :data:`MAX_N_ENVS` that fits this machine's free
    memory at :data:`ENV_MEMORY_MIB` an env, else one :class:`~armstrike.UserError` line naming
    the bound (100000 envs in one process crashed PyBullet, leaving a run folder and its lock)."""
    check_at_least(option, n_envs)
    free = available_memory_mib()
    high = MAX_N_ENVS if free is None else max(1, min(MAX_N_ENVS, free // ENV_MEMORY_MIB))
    memory = "" if free is None else f", and {ENV_MEMORY_MIB} MiB of memory each ({free} MiB available here)"
    return check_at_least(option, n_envs, high=high, hint=f"a command makes at most {MAX_N_ENVS} envs{memory}")


def child_seeds(seed: int, n: int) -> list[int]:
    """``n`` independent 32-bit seeds drawn from ``SeedSequence(seed)``."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS tells, else the CPU count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class EpisodeSchedule(gym.Wrapper):
    """Give each reset without a seed the next ``(seed, options)`` of a list.

    Set it with ``env_method("schedule", seeds, options)`` (works across processes). After
    the list runs out, resets draw as the env's generator continues (those episodes are
    the vector env's extra steps, not counted by :func:`rl.evaluation.rollouts.run_episodes`).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._queue: list[tuple[int, dict[str, Any] | None]] = []

    def schedule(self, seeds: Sequence[int], options: dict[str, Any] | None = None) -> None:
        """The seeds of the next episodes, all with the same reset ``options``."""
        self._queue = [(int(s), options) for s in seeds]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        if seed is None and options is None and self._queue:
            seed, options = self._queue.pop(0)
        return self.env.reset(seed=seed, options=options)


class _FreshInfoDummyVecEnv(DummyVecEnv):
    """SB3's DummyVecEnv, its infos copied shallowly: each env's ``step`` makes a new info dict,
    and a sensed env's holds its view (the frame), which the deep copy copied every step
    for :class:`PerceptionVecEnv` to drop (about 5 % of a tracker-mode step with 32 px windows,
    under cProfile). ``step_wait`` is SB3 2.9.2's but for the copy: check it against SB3's on
    an upgrade."""

    def step_wait(self) -> Any:
        for i in range(self.num_envs):
            obs, self.buf_rews[i], terminated, truncated, self.buf_infos[i] = self.envs[i].step(self.actions[i])
            self.buf_dones[i] = terminated or truncated
            self.buf_infos[i]["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[i]:
                self.buf_infos[i]["terminal_observation"] = obs
                obs, self.reset_infos[i] = self.envs[i].reset()
            self._save_obs(i, obs)
        return (self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones),
                [dict(info) for info in self.buf_infos])


def make_env(spec: RunSpec, render_mode: str | None = None, batched: bool = False) -> gym.Env:
    """One env of ``spec``: the :class:`~rl.env.core.BucketStrikeEnv` in its perception (a batch
    of one), or with ``batched`` in its :class:`~rl.perception.wrappers.Sensor` only (for a
    batched perception of its vector env); :func:`rl.perception.factory.wrappers_for` says which."""
    wrap, _ = wrappers_for(spec.perception, spec.detector, batched)
    return wrap(BucketStrikeEnv(spec.config, task=spec.task, looks=spec.looks, render_mode=render_mode))


def make_registered(env_id: str, detector: DetectorArg = None, render_mode: str | None = None,
                    **overrides: Any) -> gym.Env:
    """The entry point of every registered id: ``gymnasium.make(env_id, detector=..., **overrides)``.

    Args:
        env_id: the id (set by :func:`rl.registry.register_task`).
        detector: perceiving ids: a vision checkpoint folder, ``"colour"`` or a detector object.
        render_mode: None or "rgb_array".
        overrides: :class:`~rl.env.config.EnvConfig` and :class:`~rl.perception.config.PerceptionConfig` fields.

    Raises:
        UserError: a perceiving id without a detector (``BucketStrikeAim-Detector-v0 needs
            detector=: ...``), or what :func:`rl.spec.resolve_spec` raises.
    """
    return make_env(resolve_spec(env_id, detector, **overrides), render_mode)


def env_thunks(spec: RunSpec, seeds: Sequence[int], wrapper: EnvWrapper,
               threads: int = 1) -> list[Callable[[], gym.Env]]:
    """One thunk per seed, as SB3's ``make_vec_env`` makes them: the env of ``spec`` in
    ``wrapper`` (its perception, :func:`rl.perception.factory.wrappers_for`), then
    :class:`EpisodeSchedule` and ``Monitor``, reset once with the seed (later resets continue
    the env's generator). ``threads``: torch's, in the process that calls the thunk."""
    def make(seed: int) -> gym.Env:
        import torch

        torch.set_num_threads(threads)
        env = wrapper(BucketStrikeEnv(spec.config, task=spec.task, looks=spec.looks))
        env = Monitor(EpisodeSchedule(env), info_keywords=("is_success",))
        env.reset(seed=seed)
        return env

    return [partial(make, int(s)) for s in seeds]


def _chunk(fns: Sequence[Callable[[], gym.Env]], wrap: VecWrapper) -> VecEnv:
    """The envs of ``fns`` in this process, in ``wrap`` (a batched perception)."""
    return wrap(_FreshInfoDummyVecEnv(list(fns)))


def make_vec_env(spec: RunSpec, n_envs: int, seed: int, vec: VecKind = "pool",
                 n_workers: int | None = None) -> VecEnv:
    """Build ``n_envs`` seeded envs of ``spec``; in detector and tracker modes, perceived in batches.

    Args:
        spec: the run's spec (:func:`rl.spec.resolve_spec`).
        n_envs: number of envs.
        seed: root seed; env i gets the i-th child of ``SeedSequence(seed)``.
        vec: how to spread them over processes (see the module docstring); oracle mode
            treats "pool" as "subproc".
        n_workers: ``vec="pool"``: processes; None: one per usable core.

    The spec's runtimes were named by :func:`rl.spec.resolve_spec`, in this process: every
    worker runs the same.
    """
    wrap_env, wrap_vec = wrappers_for(spec.perception, spec.detector, batched=vec != "subproc")
    fns = env_thunks(spec, child_seeds(seed, n_envs), wrap_env)
    if wrap_vec is None:  # oracle mode, or one perception per env
        return _FreshInfoDummyVecEnv(fns) if vec == "dummy" else SubprocVecEnv(fns, start_method="forkserver")
    if vec == "dummy":
        return _chunk(fns, wrap_vec)
    sizes = chunk_sizes(n_envs, n_workers if n_workers is not None else usable_cores())
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    return ChunkedSubprocVecEnv([partial(_chunk, fns[a:b], wrap_vec) for a, b in zip(starts[:-1], starts[1:], strict=True)])
