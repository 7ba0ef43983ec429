"""The robot: the paper's Δxyz action (eq. 4) turned into joint targets, and the arm's stepping.

In panda-gym's manner the robot is a role of its own, beside the task and the env
that joins them; it lives in :mod:`sim` so that :mod:`datagen` can drive real strikes
without importing :mod:`rl`. A unit action ``a`` in [-1, 1]^3 moves the commanded tip
by ``a * action_scale_m`` (clipped to a workspace box), the closed-form IK with the
bat's pitch ``phi`` gives the joint targets, and PyBullet's position control moves
the joints. The tip is read, as in the paper, from FK of the measured joints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from kinematics import inverse, tip_position
from sim.world import World

__all__ = ["Robot", "RobotConfig", "RobotStep"]


@dataclass(frozen=True)
class RobotConfig:
    """The action's scale, the bat's pitch and the box the commanded tip stays in."""

    action_scale_m: float = 0.03
    """n of eq. 4: the largest tip displacement per axis and control step, metres."""
    phi_rad: float = 0.0
    """Fixed pitch of the bat, q2 + q3 + q4 (0: horizontal, the paper's phi)."""
    workspace_min_xyz: tuple[float, float, float] = (0.35, -0.25, 0.0)
    """Lower corner of the box the commanded tip is clipped to, metres, world."""
    workspace_max_xyz: tuple[float, float, float] = (0.86, 0.25, 0.30)
    """Upper corner of that box, metres, world (x stays short of the table edge)."""
    interpolate: bool = False
    """Spread each control step's joint-target change over its physics steps (a servo loop
    at the physics rate, as a real arm's controller runs), so the tip moves at a steady
    speed instead of jumping to each new target and slowing; False: the paper level's
    one target per control step."""


@dataclass(frozen=True)
class RobotStep:
    """What one action did to the commanded tip."""

    step_m: float
    """Norm of the commanded tip's displacement, metres (after clipping)."""
    ik_clamped: bool
    """The target was out of reach: the IK clamped it."""


class Robot:
    """The 4-DOF arm of ``world`` under Δxyz control.

    Args:
        world: the world whose ``"arm"`` body this drives.
        config: action scale, phi and workspace.
    """

    def __init__(self, world: World, config: RobotConfig | None = None) -> None:
        self.world = world
        self.config = config if config is not None else RobotConfig()
        scene = world.scene
        self._start_tip = np.asarray(scene.start_tip_xyz, dtype=float)
        self._q_start = inverse(self._start_tip, self.config.phi_rad, scene.arm).q_rad
        self._ws_min = np.asarray(self.config.workspace_min_xyz, dtype=float)
        self._ws_max = np.asarray(self.config.workspace_max_xyz, dtype=float)
        self.target_xyz = self._start_tip.copy()
        self._q_from = self._q_to = self._q_start
        self.touched: str | None = None
        """The body the last control step stopped on (None: it ran whole)."""
        self.steps_run = 0
        """Physics steps the last control step ran (fewer than ``substeps`` when it stopped)."""

    @property
    def control_dt_s(self) -> float:
        """Seconds per control step (the scene's physics owns it)."""
        return self.world.scene.physics.control_dt_s

    def reset(self) -> None:
        """Put the arm at rest at the start pose (tip at ``scene.start_tip_xyz``)."""
        self.world.reset_arm(self._q_start)
        self.target_xyz = self._start_tip.copy()
        self._q_from = self._q_to = self._q_start

    def set_action(self, action: np.ndarray) -> RobotStep:
        """Move the commanded tip by ``action * action_scale_m`` and command the joints.

        Args:
            action: ``(3,)`` in [-1, 1] (a finite value outside is clipped), the tip's
                displacement per axis.

        Raises:
            ValueError: a component is NaN or infinite (before anything moves): a NaN would
                make every later tip, observation and reward NaN, and an infinity is no
                displacement a policy can mean.
        """
        a = np.asarray(action, dtype=float).reshape(3)
        if not np.isfinite(a).all():
            raise ValueError(f"action {a.tolist()} is not finite: give 3 finite numbers in [-1, 1] (a policy "
                             "that outputs NaN or inf has diverged: check its observations and training)")
        a = np.clip(a, -1.0, 1.0)
        target = np.clip(self.target_xyz + a * self.config.action_scale_m, self._ws_min, self._ws_max)
        step_m = float(np.linalg.norm(target - self.target_xyz))
        self.target_xyz = target
        ik = inverse(target, self.config.phi_rad, self.world.scene.arm)
        self._q_from, self._q_to = self._q_to, ik.q_rad
        if not self.config.interpolate:
            self.world.control_joints(ik.q_rad)
        return RobotStep(step_m=step_m, ik_clamped=not bool(ik.reachable))

    def run_control_step(self, stop_on_contact_with: str | None = "ball",
                         also_stop_on: tuple[str, ...] = (),
                         after_step: Callable[[int], None] | None = None) -> bool:
        """Step the physics for one control step; stop early at the first contact.

        Args:
            stop_on_contact_with: the body whose touch ends the step (None: run it whole).
            also_stop_on: more bodies whose touch ends the step the same way (the ``aim``
                level's table); :attr:`touched` says which one it was.
            after_step: called with the physics step's index in the control step (0-based)
                after each physics step, before the contact check (datagen's motion blur
                renders there); :attr:`steps_run` counts the steps that ran.

        Returns:
            Whether the arm touched any of them during the step (the arm then holds its
            joints where they are).
        """
        watch = ((stop_on_contact_with,) if stop_on_contact_with is not None else ()) + tuple(also_stop_on)
        self.touched = None
        n = self.world.scene.physics.substeps
        for i in range(n):
            if self.config.interpolate:
                self.world.control_joints(self._q_from + (self._q_to - self._q_from) * (i + 1) / n)
            self.world.step(1)
            self.steps_run = i + 1
            if after_step is not None:
                after_step(i)
            for name in watch:
                if self.world.in_contact("arm", name):
                    self.touched = name
                    self.stop()  # the paper's "the arm stops" at contact
                    return True
        return False

    def stop(self) -> None:
        """Hold the joints where they are (the paper's "the arm stops" after contact)."""
        self.world.stop_arm()

    def tip_xyz(self) -> np.ndarray:
        """Bat tip ``(3,)``, metres, world: FK of the measured joints."""
        return tip_position(self.world.joint_angles(), self.world.scene.arm)
