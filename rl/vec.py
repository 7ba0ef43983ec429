"""Vectorised BucketStrike envs for training, seeded from one SeedSequence.

Oracle mode: SB3's SubprocVecEnv (one process per env) or DummyVecEnv of monitored
envs. Detector mode: the envs render and defer detection to
:class:`rl.vec_detect.BatchedDetectionVecEnv`, which detects all their frames in one
batch per step; with ``vec="subproc"`` the envs are split over one
:class:`rl.vec_workers.WorkerVecEnv` process per core, each with its own chunk of
envs and its own one-thread detector, with ``"dummy"`` all run in this process.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import replace
from functools import partial
from typing import Literal

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from rl.config import EnvConfig
from rl.env import BucketStrikeEnv
from rl.perception import load_detector, nominal_priors
from rl.vec_detect import BatchedDetectionVecEnv
from rl.vec_workers import WorkerVecEnv, chunk_sizes
from sim import SceneConfig
from vision.types import DetectorProtocol

__all__ = ["VecKind", "child_seeds", "make_vec_env", "usable_cores"]

VecKind = Literal["subproc", "dummy"]
"""Which SB3 vector env runs the workers."""


def child_seeds(seed: int, n: int) -> list[int]:
    """``n`` independent 32-bit seeds drawn from ``SeedSequence(seed)``."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def _env_factory(config: EnvConfig, seed: int, threads: int = 1) -> Callable[[], gym.Env]:
    def make() -> gym.Env:
        import torch

        torch.set_num_threads(threads)
        env = Monitor(BucketStrikeEnv(config), info_keywords=("is_success",))
        env.reset(seed=seed)  # seeds the env's generator; later resets continue it
        return env

    return make


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS tells, else the CPU count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _detecting_envs(config: EnvConfig, seeds: list[int], detector: DetectorProtocol | str) -> VecEnv:
    """Envs of ``seeds`` in this process, their frames detected in one batch per step."""
    scene = SceneConfig()
    camera = replace(scene.camera, width=config.image_size_px, height=config.image_size_px)
    if isinstance(detector, str):
        detector = load_detector(detector, camera.K, camera.T_cam_world, scene.ball_start_xyz[2],
                                 scene.bucket.rim_z)
    venv = DummyVecEnv([_env_factory(config, s) for s in seeds])
    return BatchedDetectionVecEnv(venv, detector, camera, *nominal_priors(scene))


def make_vec_env(
    config: EnvConfig,
    n_envs: int,
    seed: int,
    vec: VecKind = "subproc",
    detector: DetectorProtocol | str | None = None,
    n_workers: int | None = None,
) -> VecEnv:
    """Build ``n_envs`` seeded envs; in detector mode with the batched detector.

    Args:
        config: the task; ``config.source`` picks oracle or detector mode.
        n_envs: number of envs.
        seed: root seed; env i gets the i-th child of ``SeedSequence(seed)``.
        vec: ``"subproc"``: worker processes (oracle mode: one per env; detector mode:
            ``n_workers``, each with a chunk of the envs and its own detector);
            ``"dummy"``: all in this process.
        detector: detector mode only: an object (it must pickle with ``vec="subproc"``),
            a checkpoint path or ``"colour"``.
        n_workers: detector mode with ``vec="subproc"``: processes; None: one per usable core.
    """
    seeds = child_seeds(seed, n_envs)
    if config.source != "detector":
        fns = [_env_factory(config, s) for s in seeds]
        return SubprocVecEnv(fns, start_method="forkserver") if vec == "subproc" else DummyVecEnv(fns)
    if detector is None:
        raise ValueError("detector mode needs a detector (an object, a checkpoint or 'colour')")
    if vec == "dummy":
        return _detecting_envs(config, seeds, detector)
    sizes = chunk_sizes(n_envs, n_workers if n_workers is not None else usable_cores())
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    return WorkerVecEnv([partial(_detecting_envs, config, seeds[a:b], detector)
                         for a, b in zip(starts[:-1], starts[1:], strict=True)])
