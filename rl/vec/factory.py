"""Vector envs for training, evaluation and benchmarks: one factory, one batched perception.

:func:`make_vec_env` builds seeded BucketStrike envs:

- oracle mode: SB3's :class:`SubprocVecEnv` (one process per env) or :class:`DummyVecEnv`;
- detector mode, ``vec="pool"`` (the default, the fastest measured by ``rl bench``):
  :class:`rl.vec.chunked_subproc.ChunkedSubprocVecEnv`, one process per core, each stepping a
  chunk of envs and detecting their frames in one batch (:class:`PerceptionVecEnv` with
  its own one-thread detector); the main process only runs the policy;
- detector mode, ``vec="subproc"``: SB3's :class:`SubprocVecEnv`, one env per process,
  each with its own one-thread detector (detecting one frame at a time);
- ``vec="dummy"``: every env in this process, one batched detection per step.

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
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecEnvWrapper

from rl.vec.chunked_subproc import ChunkedSubprocVecEnv, chunk_sizes
from rl.env.config import EnvConfig
from rl.env.core import BucketStrikeEnv
from rl.perception.core import Job, Perception, frame_perception, load_detector, resolve_looks
from rl.env.tasks import Task, task_class
from sim import SceneConfig
from sim.randomization import RandomizationConfig

__all__ = ["EpisodeSchedule", "PerceptionVecEnv", "VecKind", "child_seeds", "make_vec_env", "usable_cores"]

VecKind = Literal["pool", "subproc", "dummy"]
"""How the envs are spread over processes (see the module docstring)."""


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


def _env_factory(config: EnvConfig, seed: int, task: type[Task], looks: RandomizationConfig | None,
                 detector: Any = None, threads: int = 1) -> Callable[[], gym.Env]:
    def make() -> gym.Env:
        import torch

        torch.set_num_threads(threads)
        env = BucketStrikeEnv(config, detector=detector, task=task, looks=looks)
        env = Monitor(EpisodeSchedule(env), info_keywords=("is_success",))
        env.reset(seed=seed)  # seeds the env's generator; later resets continue it
        return env

    return make


class PerceptionVecEnv(VecEnvWrapper):
    """Fill the observations of deferring envs from one batched :class:`Perception` per step.

    The envs run with ``detector=None``: each observation's frame arrives in
    ``info["view"]`` (and the first frame of an automatically reset env in
    ``reset_infos``). One source call per step covers all of them; the estimates go into
    the observations, the terminal observations and the ``ball_found``/``bucket_found`` flags.

    Args:
        venv: SB3's DummyVecEnv of deferring envs (its ``reset_infos`` are read).
        perception: with one filter per env of ``venv``.
    """

    def __init__(self, venv: VecEnv, perception: Perception) -> None:
        super().__init__(venv)
        self.perception = perception

    def _fill(self, obs: np.ndarray, jobs: list[tuple[int, int, dict[str, Any], bool]]) -> None:
        """``jobs``: (row of ``obs``, env, the info holding its view, first of an episode)."""
        found = self.perception.apply(obs, [Job(row, env, info.pop("view", None), new)
                                            for row, env, info, new in jobs])
        for (_, _, info, _), est in zip(jobs, found, strict=True):
            info["ball_found"], info["bucket_found"] = est.ball_found, est.bucket_found

    def step_async(self, actions: np.ndarray) -> None:
        """Tell each env which window to render (tracker mode's fast path), then step them."""
        for env, filt in zip(self.venv.envs, self.perception.filters, strict=True):  # type: ignore[attr-defined]
            env.unwrapped.window_box = filt.window_box()
        self.venv.step_async(actions)

    def reset(self) -> np.ndarray:
        """Reset every env and perceive the first frames."""
        obs = self.venv.reset()
        infos = self.venv.reset_infos
        self._fill(obs, [(i, i, infos[i], True) for i in range(self.num_envs)])
        self.reset_infos = infos
        return obs

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Step every env; one source call over the frames of all of them."""
        obs, rewards, dones, infos = self.venv.step_wait()
        n = self.num_envs
        done = [i for i in range(n) if dones[i]]
        # rows 0..n-1: the observations; n + k: the terminal observation of the k-th done env
        rows = np.concatenate([obs] + [infos[i]["terminal_observation"][None] for i in done])
        jobs: list[tuple[int, int, dict[str, Any], bool]] = []
        for i in range(n):  # a done env: the episode's last view, then the new episode's first
            if dones[i]:
                jobs += [(n + done.index(i), i, infos[i], False), (i, i, self.venv.reset_infos[i], True)]
            else:
                jobs.append((i, i, infos[i], False))
        self._fill(rows, jobs)
        obs[:] = rows[:n]
        for k, i in enumerate(done):
            infos[i]["terminal_observation"] = rows[n + k]
        self.reset_infos = self.venv.reset_infos
        return obs, rewards, dones, infos


class _FreshInfoDummyVecEnv(DummyVecEnv):
    """SB3's DummyVecEnv, its infos copied shallowly: each env's ``step`` makes a new info dict,
    and a deferring env's holds its view (the frame), which the deep copy copied every step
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


def _perceiving_envs(config: EnvConfig, seeds: list[int], task: type[Task], looks: RandomizationConfig,
                     detector: Any) -> VecEnv:
    """Deferring envs of ``seeds`` in this process, perceived in one batch per step."""
    if isinstance(detector, str):
        detector = load_detector(detector, SceneConfig(), config.image_size_px, backend=config.detector_backend,
                                 window=config.window_detector)
    venv = _FreshInfoDummyVecEnv([_env_factory(config, s, task, looks) for s in seeds])
    scene = task.world or SceneConfig()
    return PerceptionVecEnv(venv, frame_perception(config, scene, task.layout, detector, looks, len(seeds)))


def make_vec_env(config: EnvConfig, n_envs: int, seed: int, vec: VecKind = "pool", detector: Any = None,
                 n_workers: int | None = None, task: type[Task] | None = None,
                 looks: RandomizationConfig | None = None) -> VecEnv:
    """Build ``n_envs`` seeded envs; in detector mode, perceived in batches.

    Args:
        config: the env; ``config.source`` picks oracle or detector mode.
        n_envs: number of envs.
        seed: root seed; env i gets the i-th child of ``SeedSequence(seed)``.
        vec: how to spread them over processes (see the module docstring); oracle mode
            treats "pool" as "subproc".
        detector: detector mode only: an object (it must pickle for "pool" and
            "subproc"), a checkpoint path or ``"colour"``.
        n_workers: ``vec="pool"``: processes; None: one per usable core.
        task: the task class; None: ``rl.env.tasks.TASKS[config.task]``.
        looks: detector mode's look ranges; None: from ``config.appearance`` or the
            detector's checkpoint (:func:`rl.perception.core.resolve_looks`).
    """
    seeds = child_seeds(seed, n_envs)
    task = task or task_class(config.task)
    if config.source == "oracle":
        fns = [_env_factory(config, s, task, None) for s in seeds]
        return _FreshInfoDummyVecEnv(fns) if vec == "dummy" else SubprocVecEnv(fns, start_method="forkserver")
    if detector is None:
        raise ValueError("detector mode needs a detector (an object, a checkpoint or 'colour')")
    if looks is None and isinstance(detector, str) and config.appearance is None:  # its own, read here
        looks, _ = resolve_looks(None, load_detector(detector, SceneConfig(), config.image_size_px,
                                                     device="cpu"))
    elif looks is None:
        looks, _ = resolve_looks(config.appearance, None if isinstance(detector, str) else detector)
    if vec == "dummy":
        return _perceiving_envs(config, seeds, task, looks, detector)
    if vec == "subproc":
        return SubprocVecEnv([_env_factory(config, s, task, looks, detector) for s in seeds],
                             start_method="forkserver")
    sizes = chunk_sizes(n_envs, n_workers if n_workers is not None else usable_cores())
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    return ChunkedSubprocVecEnv([partial(_perceiving_envs, config, seeds[a:b], task, looks, detector)
                                 for a, b in zip(starts[:-1], starts[1:], strict=True)])
