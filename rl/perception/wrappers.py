"""Perception as wrappers: one ``VecEnvWrapper`` over a batch of envs, each env in its sensor.

- :class:`Sensor` (one env): what perception gets of each observation, as ``info["sight"]``
  (a :class:`Sight`): the frame rendered at every reset and every ``detect_every``-th step (a
  window around the tracked ball once the tracker asks for one), with the camera the
  detector is told (``calibration``), handed over one frame late with ``latency_frames=1``;
  in oracle mode without estimate noise or latency it only says what the oracle saw
  (:data:`ORACLE_INFO`): the env's observation is the oracle's already;
- :class:`PerceptionVecEnv` (a ``DummyVecEnv`` of sensed envs, in one process): acquisition
  (the sensors' sights), then the estimator (:class:`~rl.perception.core.Perception`: one
  batched source call per step over every env's view, terminal observations included, each
  env's filter and estimate noise), then the observations;
- :class:`PerceivedEnv`: the gym adapter, one env as a batch of one (what
  :func:`gymnasium.make` gives).

:mod:`rl.perception.factory` builds them.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

from armstrike import UserError
from kinematics import window_intrinsics
from rl.env.core import BucketStrikeEnv
from rl.perception.calibration import SceneCalibrator
from rl.perception.config import PerceptionConfig
from rl.perception.core import Job, Perception, View
from rl.perception.native import NativeSensor, native_intrinsics, native_window
from rl.perception.noise import episode_seed

__all__ = ["ORACLE_INFO", "PerceivedEnv", "PerceptionVecEnv", "Sensor", "Sight", "find_sensor", "passive"]

ORACLE_INFO = {"detected": False, "window": False, "ball_found": True, "bucket_found": True}
"""What the oracle saw, in every ``info`` of a :func:`passive` perception: found, from no
frame and no window."""


def passive(config: PerceptionConfig) -> bool:
    """Whether perception leaves the env's observation as it is: oracle mode without estimate
    noise or latency (its sensor only says what the oracle saw)."""
    return config.source == "oracle" and not config.noise.active and not config.latency_frames


class Sight(NamedTuple):
    """What a :class:`Sensor` hands perception of one observation (``info["sight"]``)."""

    view: View | None
    """What perception sees (None: no detection this step)."""
    tip_xyz: np.ndarray
    """``(3,)`` the bat tip, metres, float64 (the observation's own; a terminal observation's
    env has reset by the time its estimate is written)."""
    ball_velocity_xyz: np.ndarray
    """``(3,)`` the simulator's ball velocity, m/s (the oracle's answer)."""
    noise_seed: int | None = None
    """An episode's first sight, with estimate noise: the episode's noise seed, drawn from the
    env's generator at the reset (:func:`~rl.perception.noise.episode_seed`), whether or not
    this reset's observation is perceived (a vector env's thunks reset once unperceived)."""


class Sensor(gym.Wrapper):
    """Put what perception sees of each observation into ``info["sight"]`` (a :class:`Sight`:
    its :class:`~rl.perception.core.View`, or None on a step without a detection), and
    ``info["detected"]`` and ``info["window"]``; where perception is :func:`passive`,
    :data:`ORACLE_INFO` only.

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
        self.passive = passive(config)
        self.noisy = config.noise.active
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

    def _view(self, new_episode: bool, ball: np.ndarray, bucket: np.ndarray) -> View | None:
        """This observation's view, ``ball`` and ``bucket`` the simulator's (the oracle's answer)."""
        base = self.base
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
        if self.passive:
            return info | ORACLE_INFO
        base = self.base
        seed = episode_seed(base.np_random) if new_episode and self.noisy else None
        ball, bucket, velocity = base.truth()  # once a step: the view's truth and the oracle's velocity
        view = self._view(new_episode, ball, bucket)
        sight = Sight(view, base.robot.tip_xyz(), velocity, seed)
        return info | {"sight": sight, "detected": view is not None and view.rgb is not None,
                       "window": view is not None and view.window is not None}

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return obs, self._sense(info, True)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._sense(info, False)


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

    Each env's :class:`Sensor` puts its sight into ``info["sight"]`` (and the first sight of
    an automatically reset env into ``reset_infos``). One source call per step covers all of
    them; the estimates go into the observations, the terminal observations and the
    ``ball_found``/``bucket_found`` flags; each env's filter tells its sensor which window to
    render next.

    Args:
        venv: a ``DummyVecEnv`` of sensed envs (its ``envs`` and ``reset_infos`` are read). A
            done env that it reset itself has a ``terminal_observation``; one it did not (the
            :class:`PerceivedEnv`'s) waits for ``reset``.
        perception: with one filter per env of ``venv``.
    """

    def __init__(self, venv: DummyVecEnv, perception: Perception) -> None:
        super().__init__(venv)
        self.perception = perception
        self.sensors = [find_sensor(env) for env in venv.envs]

    def _fill(self, obs: np.ndarray, jobs: list[tuple[int, int, dict[str, Any], bool]]) -> None:
        """``jobs``: (row of ``obs``, env, the info holding its sight, first of an episode)."""
        batch = []
        for row, env, info, new in jobs:
            sight: Sight = info.pop("sight")
            batch.append(Job(row, env, sight.view, new, sight.tip_xyz, sight.ball_velocity_xyz, sight.noise_seed))
        found = self.perception.apply(obs, batch)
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
        done = [i for i in range(n) if dones[i] and "terminal_observation" in infos[i]]
        # rows 0..n-1: the observations; n + k: the terminal observation of the k-th reset env
        rows = np.concatenate([obs] + [infos[i]["terminal_observation"][None] for i in done])
        jobs: list[tuple[int, int, dict[str, Any], bool]] = []
        for i in range(n):  # a reset env: the episode's last view, then the new episode's first
            if i in done:
                jobs += [(n + done.index(i), i, infos[i], False), (i, i, self.venv.reset_infos[i], True)]
            else:
                jobs.append((i, i, infos[i], False))
        self._fill(rows, jobs)
        obs[:] = rows[:n]
        for k, i in enumerate(done):
            infos[i]["terminal_observation"] = rows[n + k]
        self.reset_infos = self.venv.reset_infos
        return obs, rewards, dones, infos


class _One(DummyVecEnv):
    """A ``DummyVecEnv`` of one env that does not reset it when its episode ends, and keeps
    what its ``step`` returned (the reward as a Python float, ``terminated`` and ``truncated``).
    :class:`PerceivedEnv` hands a reset's seed and options over through SB3 2.x's ``_seeds`` and
    ``_options`` (what ``VecEnv.seed`` and ``set_options`` set): check them on an SB3 upgrade."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__([lambda: env])
        self.last: tuple[float, bool, bool] = (0.0, False, False)

    def step_wait(self) -> Any:
        obs, reward, terminated, truncated, info = self.envs[0].step(self.actions[0])
        self.last = (reward, terminated, truncated)
        self.buf_rews[0], self.buf_dones[0], self.buf_infos[0] = reward, terminated or truncated, info
        self._save_obs(0, obs)
        return self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones), [info]


class PerceivedEnv(gym.Wrapper):
    """One env in its perception, as a batch of one: the env in its :class:`Sensor`, through a
    :class:`PerceptionVecEnv` of that one env (the gym adapter of :func:`gymnasium.make`).

    Args:
        env: a :class:`Sensor` (around the :class:`~rl.env.core.BucketStrikeEnv`).
        perception: for one env.
    """

    def __init__(self, env: Sensor, perception: Perception) -> None:
        super().__init__(env)
        self._one = _One(env)
        self.vec = PerceptionVecEnv(self._one, perception)

    @property
    def perception(self) -> Perception:
        """The env's :class:`~rl.perception.core.Perception` (its filter: ``filters[0]``)."""
        return self.vec.perception

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        self._one._seeds, self._one._options = [seed], [options or {}]
        obs = self.vec.reset()
        return obs[0], self.vec.reset_infos[0]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, _, _, infos = self.vec.step(np.asarray(action)[None])
        reward, terminated, truncated = self._one.last
        return obs[0], reward, terminated, truncated, infos[0]
