"""Fake detectors for rl's tests (rl must work with any DetectorProtocol)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecEnv

from rl.perception.colour_detector import COLOUR_PRESET, ColourDetector
from rl.spec import resolve_spec
from rl.vec.factory import make_env, make_vec_env
from sim import SceneConfig
from vision.types import Detection


def colour_detector() -> ColourDetector:
    """The colour-threshold detector for the default 128 px camera."""
    scene = SceneConfig()
    return ColourDetector(scene.camera.K, scene.camera.T_cam_world, scene.ball_start_xyz[2],
                          scene.bucket.rim_z)


class BlindToBall:
    """Finds the bucket (by colour) but never the ball: every frame is a ball miss."""

    randomization = {"preset": COLOUR_PRESET}  # the looks the colour thresholds need

    def __init__(self) -> None:
        self.inner = colour_detector()
        self.calls = 0

    def detect(self, rgb, K=None, T_cam_world=None) -> Detection:  # noqa: ANN001
        self.calls += 1
        det = self.inner.detect(rgb, K, T_cam_world)
        return replace(det, ball_found=False, ball_uv_px=np.full(2, np.nan),
                       ball_xyz_world=np.full(3, np.nan))

    def detect_batch(self, rgbs, K=None, T_cam_world=None) -> list[Detection]:  # noqa: ANN001
        return [self.detect(r, *cams) for r, cams in zip(rgbs, _per_frame(len(rgbs), K, T_cam_world), strict=True)]


def _per_frame(n, K, T):  # noqa: ANN001, ANN202
    """Per-frame (K, T) from a shared or a batched camera, as DetectorProtocol allows."""
    Ks = [None] * n if K is None else list(np.broadcast_to(K, (n, 3, 3)))
    Ts = [None] * n if T is None else list(np.broadcast_to(T, (n, 4, 4)))
    return list(zip(Ks, Ts, strict=True))


class CountingDetector:
    """The colour detector, counting ``detect_batch`` calls and frames."""

    randomization = {"preset": COLOUR_PRESET}

    def __init__(self) -> None:
        self.inner = colour_detector()
        self.batch_calls = 0
        self.frames = 0

    def detect(self, rgb, K=None, T_cam_world=None) -> Detection:  # noqa: ANN001
        self.frames += 1
        return self.inner.detect(rgb, K, T_cam_world)

    def detect_batch(self, rgbs, K=None, T_cam_world=None) -> list[Detection]:  # noqa: ANN001
        self.batch_calls += 1
        return [self.detect(r, *cams) for r, cams in zip(rgbs, _per_frame(len(rgbs), K, T_cam_world), strict=True)]


@pytest.fixture
def detector() -> ColourDetector:
    return colour_detector()


def perceived(env: Any, detector: Any = None, **kwargs: Any) -> gym.Env:
    """One env with its perception, as ``gymnasium.make(id, detector=...)`` builds it: ``env``
    an id or an EnvConfig, ``kwargs`` those of :func:`rl.spec.resolve_spec`."""
    return make_env(resolve_spec(env, detector, **kwargs))


def vec_env(env: Any, n_envs: int, seed: int, vec: str = "dummy", detector: Any = None, n_workers: int | None = None,
            **kwargs: Any) -> VecEnv:
    """``rl.vec.factory.make_vec_env`` of the spec that ``env``, ``detector`` and ``kwargs`` resolve to."""
    return make_vec_env(resolve_spec(env, detector, **kwargs), n_envs, seed, vec, n_workers)  # type: ignore[arg-type]
