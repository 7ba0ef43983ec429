"""The BucketStrike gymnasium env: a robot, a task and a perception joined (paper 2.2-2.4, 3)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from armstrike import UserError
from kinematics import window_intrinsics
from rl.env.config import EnvConfig
from rl.perception.core import Job, View, perception_for
from rl.env.tasks import Outcome, RolloutHook, Task, task_class
from sim import LightConfig, SceneConfig, World, render, render_window
from sim.looks import LookRandomizer
from sim.randomization import RandomizationConfig
from sim.robot import Robot

__all__ = ["BucketStrikeEnv"]


class BucketStrikeEnv(gym.Env):
    """Strike the ball once so that it ends in the bucket.

    Args:
        config: task name, source, action, reward, roll-out. scene: the world (``sim.SceneConfig``).
        detector: detector mode: a ``DetectorProtocol``, a checkpoint or ``"colour"``; None
            defers perception to :class:`rl.vec.factory.PerceptionVecEnv` (``info["view"]``).
        task: the task class (None: ``TASKS[config.task]``). looks: detector mode's look
            ranges (None: ``config.appearance``, else the detector's own).

    Observation: the task's layout (:mod:`rl.env.observation`). Action: ``(3,)`` in [-1, 1] times
    ``action_scale_m``. ``info``: ``is_success``, ``contact``, ``ik_clamped``, ``ball_found``,
    ``bucket_found``, ``detected``, ``window`` (tracker mode: only a window was rendered),
    ``ball_final_xyz``, ``ball_start_xyz``, ``bucket_xyz`` (rim height), ``steps``, and on
    steps ``fouled`` (the arm touched one of the task's ``fail_contacts``: a failed end). Reset
    options: the level scene's (:class:`sim.levels.PaperScene`, :class:`sim.levels.AimScene`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, config: EnvConfig | None = None, scene: SceneConfig | None = None,
                 detector: Any = None, task: type[Task] | None = None,
                 looks: RandomizationConfig | None = None, render_mode: str | None = None,
                 **overrides: Any) -> None:
        super().__init__()
        self.config = cfg = replace(config or EnvConfig(), **overrides)
        task = task or task_class(cfg.task)
        self.scene, self.render_mode = scene or task.world or SceneConfig(), render_mode
        self.world = World(self.scene)
        self.robot = Robot(self.world, cfg.robot)
        self.task = task(cfg, self.scene)
        self.observation_space = self.task.layout.space()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.base_camera = replace(self.scene.camera, width=cfg.image_size_px, height=cfg.image_size_px)
        self.camera, self.light = self.base_camera, LightConfig()
        self.perception, self.deferred, looks = perception_for(cfg, self.scene, self.task.layout, detector, looks)
        if cfg.latency_frames not in (0, 1):
            raise UserError(f"latency_frames={cfg.latency_frames}: use 0 or 1")
        if cfg.noise.active and self.deferred:
            raise UserError("estimate noise needs the estimate made inside the env: use oracle mode "
                            "or pass the detector to the env")
        self._held_view: View | None = None
        # tracker mode with deferred perception: the window the vector env asks for next
        self.window_box: tuple[int, int, int, int] | None = None
        self._noise_rng: np.random.Generator | None = None
        self._bias = np.zeros((2, 3))
        self.looks = (LookRandomizer(self.world, looks, self.task.solid_distractors)
                      if looks is not None else None)
        self._initial_state = self.world.save_state()  # after the look randomiser's extras
        self.rollout_hooks: list[RolloutHook] = []
        self.steps, self.done, self.contact, self.success = 0, False, False, False

    def render_frame(self) -> np.ndarray:
        """The top-down RGB frame ``(H, W, 3)`` uint8 of the current state."""
        return render(self.world, self.camera, self.light).rgb

    def _observe(self, tip: np.ndarray, new_episode: bool) -> tuple[np.ndarray, dict[str, Any]]:
        cfg, truth, bucket = self.config, self.world.position("ball"), self.task.bucket_xyz
        calib = self.base_camera if cfg.calibration == "nominal" else self.camera  # what the detector is told
        view = None
        if cfg.source == "oracle":
            view = View(truth, bucket)
        elif self.steps % max(cfg.detect_every, 1) == 0:
            box = None if new_episode else (self.window_box if self.deferred
                                            else self.perception.filters[0].window_box())
            if box is None:
                view = View(truth, bucket, self.render_frame(), calib.K, calib.T_cam_world)
            else:  # the tracker's fast path: only the window around the predicted ball
                rgb = render_window(self.world, self.camera, self.light, box).rgb
                view = View(truth, bucket, rgb, window_intrinsics(calib.K, box), calib.T_cam_world, box)
        self.window_box = None  # asked for one frame only
        if cfg.latency_frames and view is not None:  # hand over the previous frame, keep this one
            view, self._held_view = (view if new_episode else self._held_view), view
        info: dict[str, Any] = {"detected": view is not None and view.rgb is not None,
                                "window": view is not None and view.window is not None}
        if self.deferred:  # rl.vec.factory.PerceptionVecEnv fills the estimate in; here only the priors
            est, info["view"] = self.perception.filters[0].last, view
        else:
            est = self.perception.estimate([Job(0, 0, view, new_episode)])[0]
        ball, bucket_est = est.ball_xyz_world, est.bucket_xyz_world
        if self._noise_rng is not None:
            ball, bucket_est = self._noisy(ball, bucket_est)
        velocity = self.world.velocity("ball") if cfg.source == "oracle" else est.ball_velocity_xyz
        obs = self.task.layout.build(ball, tip, bucket_est, self.robot.target_xyz, velocity)
        return obs, info | {"ball_found": est.ball_found, "bucket_found": est.bucket_found}

    def _noisy(self, ball: np.ndarray, bucket: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The estimates plus this episode's bias and this observation's noise (table plane)."""
        n, rng = self.config.noise, self._noise_rng
        assert rng is not None
        sigma = np.array([[n.ball_sigma_m] * 2 + [0.0], [n.bucket_sigma_m] * 2 + [0.0]])
        jitter = rng.normal(size=(2, 3)) * sigma
        return ball + self._bias[0] + jitter[0], bucket + self._bias[1] + jitter[1]

    def _info(self, ik_clamped: bool, final: np.ndarray | None = None) -> dict[str, Any]:
        return {"is_success": self.success, "contact": self.contact, "ik_clamped": ik_clamped,
                "ball_final_xyz": np.array(self.world.position("ball") if final is None else final, float),
                "ball_start_xyz": self.task.draw.ball_xyz.copy(), "bucket_xyz": self.task.bucket_xyz.copy(),
                "steps": self.steps}

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: the arm at its start, the task's scene, the looks (detector mode)."""
        super().reset(seed=seed)
        self.world.restore_state(self._initial_state)
        self.steps, self.done, self.contact, self.success = 0, False, False, False
        self.robot.reset()
        draw = self.task.reset(self.world, self.np_random, options)
        if self.looks is not None:
            self.camera, self.light = self.looks.draw(self.np_random, self.base_camera, draw.ball_xyz,
                                                      self.task.corridor())
        if self.config.noise.active:  # its own stream, from this episode's: drawn only when used
            n = self.config.noise
            self._noise_rng = np.random.default_rng(int(self.np_random.integers(2**63)))
            angles = self._noise_rng.uniform(0.0, 2.0 * np.pi, 2)
            self._bias = np.stack([np.cos(angles), np.sin(angles), np.zeros(2)], axis=1)
            self._bias *= np.array([[n.ball_bias_m], [n.bucket_bias_m]])
        obs, extra = self._observe(self.robot.tip_xyz(), new_episode=True)
        return obs, self._info(False) | extra

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move the commanded tip by ``action * n``, run the physics, score (section 2.4)."""
        if self.done:
            raise RuntimeError("step() after the episode ended: call reset()")
        moved = self.robot.set_action(action)
        self.steps += 1
        stopped = self.robot.run_control_step("ball", also_stop_on=self.task.fail_contacts)
        self.contact = stopped and self.robot.touched == "ball"
        fouled = stopped and not self.contact  # e.g. the bat hit the table: the episode fails
        outcome = self.task.roll_out(self.world, self.rollout_hooks) if self.contact else None
        if fouled:
            outcome = Outcome(ball_final_xyz=self.world.position("ball"), success=False)
        if outcome is not None:  # phase 2: the arm stopped (run_control_step), the ball rolled out
            self.success = outcome.success
        tip = self.robot.tip_xyz()
        reward = (self.task.final_reward(outcome) if outcome is not None else
                  self.task.step_reward(tip, self.world.position("ball"), moved.step_m))
        truncated = not stopped and self.steps >= self.config.max_steps
        self.done = stopped or truncated
        obs, extra = self._observe(tip, new_episode=False)
        final = outcome.ball_final_xyz if outcome is not None else None
        info = self._info(moved.ik_clamped, final) | extra | {"fouled": fouled}
        return obs, float(reward), stopped, truncated, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The top-down frame with ``render_mode="rgb_array"``."""
        return self.render_frame() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.close()
