"""Detector mode at speed: the envs render, this VecEnv wrapper detects all frames in one batch.

The envs run with ``detector=None`` (deferred detection): each step's ``info["rgb"]``
carries the frame of the returned observation, and the reset infos carry the first
frame of each new episode. The wrapper runs ``detector.detect_batch`` once per step
over all of them, keeps each env's last estimate across misses
(:class:`rl.perception.PerceptionFilter`) and writes the ball and bucket into the
observations, the terminal observations and the ``ball_found``/``bucket_found`` flags.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from kinematics import CameraConfig
from rl.observation import with_perception
from rl.perception import PerceptionFilter
from vision.types import DetectorProtocol

__all__ = ["BatchedDetectionVecEnv"]


class BatchedDetectionVecEnv(VecEnvWrapper):
    """Fill the perception part of the observations from one batched detector call per step.

    Args:
        venv: the vectorised envs (``BucketStrikeEnv`` in detector mode, ``detector=None``);
            must be SB3's DummyVecEnv or SubprocVecEnv itself (its ``reset_infos`` are read).
        detector: anything with ``detect_batch``.
        camera: the camera the envs render with (its ``K`` and ``T_cam_world``).
        ball_prior_xyz: ``(3,)`` ball estimate before the first detection, metres.
        bucket_prior_xyz: ``(3,)`` bucket estimate before the first detection, metres.
    """

    def __init__(
        self,
        venv: VecEnv,
        detector: DetectorProtocol,
        camera: CameraConfig,
        ball_prior_xyz: np.ndarray,
        bucket_prior_xyz: np.ndarray,
    ) -> None:
        super().__init__(venv)
        self.detector = detector
        self.K, self.T_cam_world = camera.K, camera.T_cam_world
        self.filters = [PerceptionFilter(ball_prior_xyz, bucket_prior_xyz) for _ in range(venv.num_envs)]

    def _detect(self, frames: list[dict[str, Any]]) -> list[Any]:
        """Detect a batch of frames popped from infos (``rgb`` and, if the env's camera
        is jittered per episode, its ``K`` and ``T_cam_world``)."""
        if not frames:
            return []
        rgbs = np.stack([f["rgb"] for f in frames])
        Ks = np.stack([f.get("K", self.K) for f in frames])
        Ts = np.stack([f.get("T_cam_world", self.T_cam_world) for f in frames])
        return list(self.detector.detect_batch(rgbs, Ks, Ts))

    @staticmethod
    def _pop_frame(info: dict[str, Any]) -> dict[str, Any] | None:
        if "rgb" not in info:
            return None
        frame = {"rgb": info.pop("rgb")}
        for key in ("K", "T_cam_world"):
            if key in info:
                frame[key] = info.pop(key)
        return frame

    def reset(self) -> np.ndarray:
        """Reset every env and detect the first frames."""
        obs = self.venv.reset()
        reset_infos = self.venv.reset_infos
        frames = [self._pop_frame(reset_infos[i]) for i in range(self.num_envs)]
        for f in self.filters:
            f.reset()
        for i, det in enumerate(self._detect(frames)):
            p = self.filters[i].update(det)
            obs[i] = with_perception(obs[i], p.ball_xyz_world, p.bucket_xyz_world)
            reset_infos[i]["ball_found"], reset_infos[i]["bucket_found"] = p.ball_found, p.bucket_found
        return obs

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Step every env; one ``detect_batch`` over the frames of all of them."""
        obs, rewards, dones, infos = self.venv.step_wait()
        reset_infos = self.venv.reset_infos
        # (env, kind): kind 0 is the frame of obs[i] or of its terminal observation, kind 1
        # the first frame after the automatic reset of a finished env, kind 2 no frame.
        jobs: list[tuple[int, int]] = []
        frames: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            frame = self._pop_frame(infos[i])
            if frame is not None:
                jobs.append((i, 0))
                frames.append(frame)
            else:  # not a detection step (EnvConfig.detect_every): keep the last estimate
                jobs.append((i, 2))
            if dones[i]:
                jobs.append((i, 1))
                frames.append(self._pop_frame(reset_infos[i]))
        dets = iter(self._detect(frames))
        for i, kind in jobs:
            if kind in (0, 2):
                p = self.filters[i].update(next(dets)) if kind == 0 else self.filters[i].last
                infos[i]["ball_found"], infos[i]["bucket_found"] = p.ball_found, p.bucket_found
                if dones[i]:
                    term = infos[i]["terminal_observation"]
                    infos[i]["terminal_observation"] = with_perception(term, p.ball_xyz_world,
                                                                       p.bucket_xyz_world)
                else:
                    obs[i] = with_perception(obs[i], p.ball_xyz_world, p.bucket_xyz_world)
            else:
                self.filters[i].reset()
                p = self.filters[i].update(next(dets))
                obs[i] = with_perception(obs[i], p.ball_xyz_world, p.bucket_xyz_world)
        return obs, rewards, dones, infos
