"""The BucketStrike gymnasium env: a world, a robot and a task joined (paper 2.2-2.4, 3).

The env builds no perception: its observation is the oracle's (the simulator's ball, the
task's bucket). Perception (:mod:`rl.perception`) is a wrapper that reads :meth:`truth`
and :meth:`render_frame` and rewrites the estimates through :meth:`observation`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from kinematics import CameraConfig
from rl.env.config import EnvConfig
from rl.env.tasks import Outcome, RolloutHook, Task, task_class
from sim import LightConfig, SceneConfig, WindowRenderer, World
from sim.levels import range_scale
from sim.looks import LookRandomizer
from sim.randomization import RandomizationConfig
from sim.robot import Robot

__all__ = ["BucketStrikeEnv", "action_space"]


def action_space() -> spaces.Box:
    """The ``Box(-1, 1, (3,), float32)`` action space of every level: the commanded tip's
    Δxyz in units of ``action_scale_m``."""
    return spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)


class BucketStrikeEnv(gym.Env):
    """Strike the ball once so that it ends in the bucket.

    Args:
        config: task name, action, reward, roll-out (``config.source`` is for the perception
            wrapper: the env itself always observes the simulator). scene: the world
            (``sim.SceneConfig``; None: the task's).
        task: the task class (None: ``TASKS[config.task]``).
        looks: the look ranges drawn at every reset (detector and tracker modes; resolved by
            :func:`rl.spec.resolve_spec`); None: the nominal look.

    Observation: the task's layout (:mod:`rl.env.observation`). Action: ``(3,)`` in [-1, 1] times
    ``action_scale_m`` (a finite value outside [-1, 1] is clipped; a NaN or infinite one raises
    ``ValueError`` in :meth:`step`, before anything moves, as the robot refuses it:
    :meth:`sim.robot.Robot.set_action`). ``info``: ``is_success``, ``contact``, ``ik_clamped`` (what perception
    saw, ``ball_found``, ``bucket_found``, ``detected`` and ``window``, is its wrapper's:
    :mod:`rl.perception.wrappers`), ``ball_final_xyz``, ``ball_start_xyz``, ``bucket_xyz``
    (rim height), ``steps``, and on steps ``fouled`` (the arm touched one of the task's
    ``fail_contacts``: a failed end; a ball the task has lost before the strike, such as a
    rolling ball off the table, ends it as a failure too). Reset options: the level scene's
    (:class:`sim.levels.PaperScene`, :class:`sim.levels.AimScene`, :class:`sim.levels.RollingScene`);
    :meth:`set_range_scale` narrows every later reset's ranges (a curriculum).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, config: EnvConfig | None = None, scene: SceneConfig | None = None,
                 task: type[Task] | None = None, looks: RandomizationConfig | None = None,
                 render_mode: str | None = None, **overrides: Any) -> None:
        super().__init__()
        self.config = cfg = replace(config or EnvConfig(), **overrides)
        task = task or task_class(cfg.task)
        self.scene, self.render_mode = scene or task.world or SceneConfig(), render_mode
        self.world = World(self.scene)
        self.robot = Robot(self.world, cfg.robot)
        self.task = task(cfg, self.scene)
        self.observation_space = self.task.layout.space()
        self.action_space = action_space()
        self.base_camera = replace(self.scene.camera, width=cfg.image_size_px, height=cfg.image_size_px)
        """The rig's nominal camera (what a perception with ``calibration="nominal"`` is told)."""
        self.camera, self.light = self.base_camera, LightConfig()
        self._sized: tuple[tuple[CameraConfig, int], CameraConfig] | None = None
        self.looks = (LookRandomizer(self.world, looks, self.task.solid_distractors)
                      if looks is not None else None)
        self._initial_state = self.world.save_state()  # after the look randomiser's extras
        self.renderer = WindowRenderer(self.world)
        """Draws the static scene once per episode and camera, the ball and arm at each frame."""
        self.rollout_hooks: list[RolloutHook] = []
        self.steps, self.done, self.contact, self.success = 0, False, False, False
        self.range_scale = 1.0
        """Every reset's ranges at this fraction of the level's (a training curriculum sets it
        through :meth:`set_range_scale`); 1: the level."""

    def render_frame(self, box: tuple[int, int, int, int] | None = None, px: int | None = None) -> np.ndarray:
        """The top-down RGB frame ``(H, W, 3)`` uint8 of the current state through this episode's
        camera, or only its window ``box = (u0, v0, w, h)`` (``(h, w, 3)``, pixel for pixel the
        full frame's); ``px``: of the same camera at that resolution (the sensor's native one)."""
        camera = self.camera if px is None else self.camera_at(px)
        return self.renderer.render(camera, self.light, box).rgb

    def camera_at(self, px: int) -> CameraConfig:
        """This episode's camera at ``px`` x ``px`` pixels (the same pose and field of view)."""
        key = (self.camera, int(px))
        if self._sized is None or self._sized[0] != key:
            self._sized = (key, replace(self.camera, width=int(px), height=int(px)))
        return self._sized[1]

    def truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The simulator's ball centre, the task's bucket centre at rim height (``(3,)`` metres,
        world) and the ball's velocity (``(3,)`` m/s)."""
        return self.world.position("ball"), self.task.bucket_xyz, self.world.velocity("ball")

    def observation(self, ball_xyz: np.ndarray, bucket_xyz: np.ndarray, ball_velocity_xyz: np.ndarray | None,
                    tip_xyz: np.ndarray | None = None) -> np.ndarray:
        """The observation of the current state with these ball and bucket estimates (``(3,)``
        metres, world) and ball velocity (m/s; None: zero); the tip is the robot's (FK of the
        measured joints) unless given."""
        tip = self.robot.tip_xyz() if tip_xyz is None else tip_xyz
        obs = self.task.layout.build(ball_xyz, tip, bucket_xyz, self.robot.target_xyz, ball_velocity_xyz)
        return self.task.own_slots(obs)

    def _observe(self, tip: np.ndarray) -> np.ndarray:
        return self.observation(*self.truth(), tip_xyz=tip)

    def _info(self, ik_clamped: bool, final: np.ndarray | None = None) -> dict[str, Any]:
        return {"is_success": self.success, "contact": self.contact, "ik_clamped": ik_clamped,
                "ball_final_xyz": np.array(self.world.position("ball") if final is None else final, float),
                "ball_start_xyz": self.task.draw.ball_xyz.copy(), "bucket_xyz": self.task.bucket_xyz.copy(),
                "steps": self.steps}

    def set_range_scale(self, scale: float) -> None:
        """Draw the next resets' scenes at ``scale`` of the level's ranges, in (0, 1], each about
        its centre (the ``range_scale`` reset option; a reset's own option wins). A vector env
        sets it with ``env_method("set_range_scale", s)``."""
        range_scale({"range_scale": scale})  # refuses a value outside (0, 1]
        self.range_scale = float(scale)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: the arm at its start, the task's scene, the looks."""
        super().reset(seed=seed)
        if self.range_scale != 1.0:
            options = {"range_scale": self.range_scale, **(options or {})}
        self.world.restore_state(self._initial_state)
        self.steps, self.done, self.contact, self.success = 0, False, False, False
        self.robot.reset()
        draw = self.task.reset(self.world, self.np_random, options)
        if self.looks is not None:
            self.camera, self.light = self.looks.draw(self.np_random, self.base_camera, draw.ball_xyz,
                                                      self.task.corridor())
        return self._observe(self.robot.tip_xyz()), self._info(False)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move the commanded tip by ``action * n``, run the physics, score (section 2.4).

        Raises:
            ValueError: ``action`` holds a NaN or an infinity (the episode goes on unchanged).
        """
        if self.done:
            raise RuntimeError("step() after the episode ended: call reset()")
        moved = self.robot.set_action(action)
        self.steps += 1
        stopped = self.robot.run_control_step("ball", also_stop_on=self.task.fail_contacts)
        self.contact = stopped and self.robot.touched == "ball"
        fouled = stopped and not self.contact  # e.g. the bat hit the table: the episode fails
        lost = not stopped and self.task.ball_lost(self.world)  # e.g. a rolling ball off the table
        if lost:
            stopped = True
        outcome = self.task.roll_out(self.world, self.rollout_hooks) if self.contact else None
        if fouled or lost:
            outcome = Outcome(ball_final_xyz=self.world.position("ball"), success=False)
        if outcome is not None:  # phase 2: the arm stopped (run_control_step), the ball rolled out
            self.success = outcome.success
        tip = self.robot.tip_xyz()
        reward = (self.task.final_reward(outcome) if outcome is not None else
                  self.task.step_reward(tip, self.world.position("ball"), moved.step_m))
        truncated = not stopped and self.steps >= self.config.max_steps
        if truncated and self.config.reward.no_contact_final:  # never struck: the ball's miss as it lies
            reward += self.task.final_reward(Outcome(ball_final_xyz=self.world.position("ball"), success=False))
        self.done = stopped or truncated
        obs = self._observe(tip)
        final = outcome.ball_final_xyz if outcome is not None else None
        info = self._info(moved.ik_clamped, final) | {"fouled": fouled}
        return obs, float(reward), stopped, truncated, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The top-down frame with ``render_mode="rgb_array"``."""
        return self.render_frame() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.close()
