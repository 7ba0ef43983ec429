"""Vectorised BucketStrike envs for training, seeded from one SeedSequence.

Oracle mode: SB3's SubprocVecEnv (or DummyVecEnv) of monitored envs. Detector mode:
the same with deferred detection, wrapped in :class:`rl.vec_detect.BatchedDetectionVecEnv`
so that one batched detector call serves every env per step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Literal

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from rl.config import EnvConfig
from rl.env import BucketStrikeEnv
from rl.perception import load_detector, nominal_priors
from rl.vec_detect import BatchedDetectionVecEnv
from sim import SceneConfig
from vision.types import DetectorProtocol

__all__ = ["VecKind", "child_seeds", "make_vec_env"]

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


def make_vec_env(
    config: EnvConfig,
    n_envs: int,
    seed: int,
    vec: VecKind = "subproc",
    detector: DetectorProtocol | str | None = None,
) -> VecEnv:
    """Build ``n_envs`` seeded envs; in detector mode wrap them in the batched detector.

    Args:
        config: the task; ``config.source`` picks oracle or detector mode.
        n_envs: number of envs (worker processes with ``vec="subproc"``).
        seed: root seed; env i gets the i-th child of ``SeedSequence(seed)``.
        vec: ``"subproc"`` (one process per env) or ``"dummy"`` (all in this process).
        detector: detector mode only: an object, a checkpoint path or ``"colour"``.
    """
    scene = SceneConfig()
    camera = replace(scene.camera, width=config.image_size_px, height=config.image_size_px)
    k = scene.bucket
    if config.source == "detector":
        if detector is None:
            raise ValueError("detector mode needs a detector (an object, a checkpoint or 'colour')")
        if isinstance(detector, str):
            detector = load_detector(detector, camera.K, camera.T_cam_world, scene.ball_start_xyz[2],
                                     k.rim_z)
    fns = [_env_factory(config, s) for s in child_seeds(seed, n_envs)]
    venv: VecEnv = SubprocVecEnv(fns, start_method="forkserver") if vec == "subproc" else DummyVecEnv(fns)
    if config.source != "detector":
        return venv
    assert detector is not None and not isinstance(detector, str)
    return BatchedDetectionVecEnv(venv, detector, camera, *nominal_priors(scene))
