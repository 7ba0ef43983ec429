"""Perception as wrappers: a :class:`gymnasium.Wrapper` for one env, a ``VecEnvWrapper`` for many.

- :class:`OracleSight` (one env): the oracle's observation as the env makes it, and what it saw;
- :class:`Sensor` (one env): what perception gets of each observation, as ``info["view"]``:
  the frame rendered at every reset and every ``detect_every``-th step (a window around the
  tracked ball once the tracker asks for one), with the camera the detector is told
  (``calibration``), handed over one frame late with ``latency_frames=1``;
- :class:`PerceptionWrapper` (one env): a sensor whose views go through a
  :class:`~rl.perception.core.Perception` and the estimate noise into the observation;
- :class:`PerceptionVecEnv` (a ``DummyVecEnv`` of sensed envs, in one process): one batched
  source call per step over every env's view, terminal observations included.

:mod:`rl.perception.factory` builds them.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

from armstrike import UserError
from kinematics import window_intrinsics
from rl.env.core import BucketStrikeEnv
from rl.perception.calibration import SceneCalibrator
from rl.perception.config import EstimateNoise, PerceptionConfig
from rl.perception.core import Job, Perception, View
from rl.perception.native import NativeSensor, native_intrinsics, native_window

__all__ = ["ORACLE_INFO", "EstimateNoiser", "OracleSight", "PerceptionVecEnv", "PerceptionWrapper", "Sensor",
           "find_sensor"]

ORACLE_INFO = {"detected": False, "window": False, "ball_found": True, "bucket_found": True}
"""What the oracle saw, in every ``info``: found, from no frame and no window."""


class OracleSight(gym.Wrapper):
    """The oracle's perception where it changes nothing in the observation (no estimate noise, no
    latency): the env's own observation, and :data:`ORACLE_INFO` in each ``info``."""

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return obs, info | ORACLE_INFO

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, info | ORACLE_INFO


class Sensor(gym.Wrapper):
    """Put what perception sees of each observation into ``info["view"]`` (a
    :class:`~rl.perception.core.View`, or None on a step without a detection), and
    ``info["detected"]`` and ``info["window"]``.

    Args:
        env: a :class:`~rl.env.core.BucketStrikeEnv` (or a wrapper around one).
        config: ``source`` (oracle: the truth only, no frame), ``detect_every``, ``calibration``
            (the camera the views carry, fixed at each reset for the episode: "frame" the
            episode's, "nominal" the rig's, "scene" the one fitted to the table's markers in the
            reset's frame, :attr:`fit`) and ``latency_frames`` (0 or 1).

    Raises:
        UserError: ``latency_frames`` is neither 0 nor 1, or calibration "scene" on a level
            without markers.
    """

    def __init__(self, env: gym.Env, config: PerceptionConfig) -> None:
        super().__init__(env)
        if config.latency_frames not in (0, 1):
            raise UserError(f"latency_frames={config.latency_frames}: use 0 or 1")
        self.base: BucketStrikeEnv = env.unwrapped  # type: ignore[assignment]
        self.frames, self.every = config.source != "oracle", max(config.detect_every, 1)
        self.calibration, self.latency = config.calibration, config.latency_frames
        self.calibrator = (SceneCalibrator(self.base.scene) if self.frames and config.calibration == "scene"
                           else None)
        self.fit = None
        """With calibration "scene": this episode's :class:`~vision.calibration.CameraFit`."""
        self._told_camera: tuple[np.ndarray, np.ndarray] | None = None
        self._native_sensor: NativeSensor | None = None
        """With ``sensor_px``: the sensor at native resolution with the told camera, this episode's."""
        self.sensor_px = int(config.sensor_px)
        frame_px = self.base.config.image_size_px
        if self.sensor_px and self.sensor_px <= frame_px:
            raise UserError(f"sensor_px={config.sensor_px}: the native resolution must exceed the "
                            f"acquisition frame's image_size_px={frame_px} (0: no native reads)")
        self._K_native = self.base.camera_at(self.sensor_px).K if self.sensor_px else None
        self.native_window_px = int(config.native_window_px)
        self.next_box: tuple[int, int, int, int] | None = None
        """The window to render for the next observation only (None: the full frame)."""
        self._held: View | None = None

    def _view(self, new_episode: bool) -> View | None:
        base = self.base
        ball, bucket, _ = base.truth()
        view = None
        if not self.frames:
            view = View(ball, bucket)
        elif base.steps % self.every == 0:
            box = None if new_episode else self.next_box
            rgb = base.render_frame() if box is None else None
            K_told, T_told = self._told(new_episode, rgb)  # the camera perception is told
            native = self._native_sensor
            if box is None:
                view = View(ball, bucket, rgb, K_told, T_told, None, native)
            elif native is None:
                view = View(ball, bucket, base.render_frame(box), window_intrinsics(K_told, box), T_told, box)
            else:  # the tracker's window, read at the sensor's native resolution
                nbox = native_window(box, K_told, native, self.native_window_px)
                view = View(ball, bucket, native.read(nbox), window_intrinsics(native.K, nbox), T_told, nbox, native)
        self.next_box = None
        if self.latency and view is not None:  # hand over the previous frame, keep this one
            view, self._held = (view if new_episode else self._held), view
        return view

    def _native(self, K_told: np.ndarray, T_told: np.ndarray) -> NativeSensor:
        """The sensor at native resolution, with the told camera (the acquisition frame's
        ``K_told`` carried over to the native size; the renders are the episode's camera's)."""
        base, px = self.base, self.sensor_px
        K = native_intrinsics(K_told, base.base_camera.K, self._K_native)
        return NativeSensor(K, T_told, px, lambda box: base.render_frame(box, px))

    def _told(self, new_episode: bool, rgb: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """The full frame's ``(K, T_cam_world)`` that perception is told, chosen at each reset (from
        the reset's full frame ``rgb`` with calibration "scene") and kept for the episode."""
        if new_episode or self._told_camera is None:
            base = self.base
            if self.calibrator is not None:
                assert rgb is not None, "an episode's first view is a full frame"
                self.fit = self.calibrator(rgb, base.base_camera)
                self._told_camera = (self.fit.K, self.fit.T_cam_world)
            else:
                told = base.base_camera if self.calibration == "nominal" else base.camera
                self._told_camera = (told.K, told.T_cam_world)
            if self.sensor_px:
                self._native_sensor = self._native(*self._told_camera)
        return self._told_camera

    def _sense(self, info: dict[str, Any], new_episode: bool) -> dict[str, Any]:
        view = self._view(new_episode)
        return info | {"view": view, "detected": view is not None and view.rgb is not None,
                       "window": view is not None and view.window is not None}

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return obs, self._sense(info, True)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._sense(info, False)


class EstimateNoiser:
    """One env's injected estimate error: a per-episode bias and per-observation noise in the
    table plane (:class:`~rl.perception.config.EstimateNoise`), of fixed length and Gaussian, or with
    lengths drawn from the model's quantiles.

    Its generator comes from the env's at each reset (one draw, only when the noise is
    active), so the episodes' other draws are as without it.
    """

    def __init__(self, noise: EstimateNoise) -> None:
        self.noise = noise
        self._rng: np.random.Generator | None = None
        self._bias = np.zeros((2, 3))

    def reset(self, env_rng: np.random.Generator) -> None:
        """A new episode: its own stream from the env's generator, and this episode's bias."""
        n = self.noise
        self._rng = np.random.default_rng(int(env_rng.integers(2**63)))
        angles = self._rng.uniform(0.0, 2.0 * np.pi, 2)
        self._bias = np.stack([np.cos(angles), np.sin(angles), np.zeros(2)], axis=1)
        lengths = [self._length(q) if q else fixed for q, fixed in
                   ((n.ball_bias_quantiles_m, n.ball_bias_m), (n.bucket_bias_quantiles_m, n.bucket_bias_m))]
        self._bias *= np.array(lengths)[:, None]

    def _length(self, quantiles: tuple[float, ...]) -> float:
        """One draw from the inverse CDF given by evenly spaced ``quantiles``."""
        assert self._rng is not None
        return float(np.interp(self._rng.uniform(), np.linspace(0.0, 1.0, len(quantiles)), quantiles))

    def _jitter(self, quantiles: tuple[float, ...], sigma: float) -> np.ndarray:
        """This observation's error on one object, ``(3,)``: a quantile-drawn length in a random
        direction, or Gaussian ``sigma`` on each horizontal axis."""
        assert self._rng is not None
        if not quantiles:
            return np.array([*(self._rng.normal(size=2) * sigma), 0.0])
        angle = self._rng.uniform(0.0, 2.0 * np.pi)
        return self._length(quantiles) * np.array([np.cos(angle), np.sin(angle), 0.0])

    def __call__(self, ball: np.ndarray, bucket: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The estimates (``(3,)`` metres) plus this episode's bias and this observation's noise."""
        n = self.noise
        assert self._rng is not None, "reset() first"
        if not (n.ball_jitter_quantiles_m or n.bucket_jitter_quantiles_m):  # the Gaussian model's own draws
            sigma = np.array([[n.ball_sigma_m] * 2 + [0.0], [n.bucket_sigma_m] * 2 + [0.0]])
            jitter = self._rng.normal(size=(2, 3)) * sigma
        else:
            jitter = np.stack([self._jitter(n.ball_jitter_quantiles_m, n.ball_sigma_m),
                               self._jitter(n.bucket_jitter_quantiles_m, n.bucket_sigma_m)])
        return ball + self._bias[0] + jitter[0], bucket + self._bias[1] + jitter[1]


class PerceptionWrapper(Sensor):
    """One env's perception: each view through ``perception`` (one env, filter 0) and the
    estimate noise into the observation and ``info["ball_found"]``/``info["bucket_found"]``.

    Args:
        env: a :class:`~rl.env.core.BucketStrikeEnv` (or a wrapper around one).
        config: as :class:`Sensor`'s, and ``noise``.
        perception: the source and the filter (tracker mode: it asks for the windows).
    """

    def __init__(self, env: gym.Env, config: PerceptionConfig, perception: Perception) -> None:
        super().__init__(env, config)
        self.perception = perception
        self.noiser = EstimateNoiser(config.noise) if config.noise.active else None

    def _perceive(self, obs: np.ndarray, info: dict[str, Any], new_episode: bool) -> tuple[np.ndarray, dict]:
        info = self._sense(info, new_episode)
        est = self.perception.estimate([Job(0, 0, info.pop("view"), new_episode)])[0]
        ball, bucket = est.ball_xyz_world, est.bucket_xyz_world
        if self.noiser is not None:
            ball, bucket = self.noiser(ball, bucket)
        # the oracle's velocity is the simulator's; a source's, where it estimates one (else zero)
        velocity = self.base.truth()[2] if not self.frames else est.ball_velocity_xyz
        info |= {"ball_found": est.ball_found, "bucket_found": est.bucket_found}
        return self.perception.write_posts(self.base.observation(ball, bucket, velocity), est), info

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        if self.noiser is not None:
            self.noiser.reset(self.base.np_random)
        return self._perceive(obs, info, True)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.next_box = self.perception.filters[0].window_box()
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs, info = self._perceive(obs, info, False)
        return obs, reward, terminated, truncated, info


def find_sensor(env: gym.Env) -> Sensor:
    """The :class:`Sensor` among ``env``'s wrappers.

    Raises:
        ValueError: there is none.
    """
    while not isinstance(env, Sensor):
        if not isinstance(env, gym.Wrapper):
            raise ValueError("no Sensor among the env's wrappers: build the envs with rl.vec.factory.env_thunks")
        env = env.env
    return env


class PerceptionVecEnv(VecEnvWrapper):
    """Fill the observations of sensed envs from one batched :class:`Perception` per step.

    Each env's :class:`Sensor` puts its view into ``info["view"]`` (and the first view of an
    automatically reset env into ``reset_infos``). One source call per step covers all of
    them; the estimates go into the observations, the terminal observations and the
    ``ball_found``/``bucket_found`` flags; each env's filter tells its sensor which window to
    render next.

    Args:
        venv: a ``DummyVecEnv`` of sensed envs (its ``envs`` and ``reset_infos`` are read).
        perception: with one filter per env of ``venv``.
    """

    def __init__(self, venv: DummyVecEnv, perception: Perception) -> None:
        super().__init__(venv)
        self.perception = perception
        self.sensors = [find_sensor(env) for env in venv.envs]

    def _fill(self, obs: np.ndarray, jobs: list[tuple[int, int, dict[str, Any], bool]]) -> None:
        """``jobs``: (row of ``obs``, env, the info holding its view, first of an episode)."""
        found = self.perception.apply(obs, [Job(row, env, info.pop("view", None), new)
                                            for row, env, info, new in jobs])
        for (_, _, info, _), est in zip(jobs, found, strict=True):
            info["ball_found"], info["bucket_found"] = est.ball_found, est.bucket_found

    def step_async(self, actions: np.ndarray) -> None:
        """Tell each env's sensor which window to render (tracker mode's fast path), then step them."""
        for sensor, filt in zip(self.sensors, self.perception.filters, strict=True):
            sensor.next_box = filt.window_box()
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
