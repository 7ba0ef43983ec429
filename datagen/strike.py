"""A scripted strike for sequence datasets: draw where and how hard, then drive sim's Robot.

:func:`sample_strike` draws one episode's :class:`StrikePlan` from a :class:`StrikeMix`: an
``aimed`` strike (towards the bucket, at the speed :func:`aimed_speed` estimates) or a
deliberate miss, ``soft`` (too slow: short of the bucket), ``hard`` (too fast: over it) or
``wide`` (turned off the line). :class:`ScriptedStrike` then drives the arm through Δxyz
actions (:class:`sim.robot.Robot`), as :mod:`rl`'s scripted striker does: optionally reach
over the ball first (the arm hides it from the camera), go to a point ``standoff_m`` behind
the ball on the line at ``theta_rad``, drop to the ball centre's height, settle, then drive
the commanded tip through the ball at ``speed_mps``. The arm really hits the ball: no
velocity is set by hand.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from kinematics import BatConfig
from sim import SceneConfig

__all__ = ["STRIKE_KINDS", "ScriptedStrike", "StrikeMix", "StrikePlan", "aimed_speed", "sample_strike"]

STRIKE_KINDS: tuple[str, ...] = ("aimed", "soft", "hard", "wide")
"""The strike kinds, in the order :class:`StrikeMix` gives their probabilities."""

SPEED_PER_FLIGHT_SPEED = 0.694
"""Commanded tip speed per m/s of the free-flight speed a strike needs (:func:`aimed_speed`);
fitted by least squares to the rim-height crossings of 40 strikes on the ``aim`` level (the
ball leaves about 1.4 times faster than the bat: restitution 0.89 and the heavier arm)."""
SPEED_OFFSET_MPS = -0.043
"""The same fit's constant, m/s."""


@dataclass(frozen=True)
class StrikeMix:
    """How the episodes' strikes are drawn (probabilities of the kinds, and their ranges)."""

    p_aimed: float = 0.55
    """Probability of an aimed strike (the rest are misses)."""
    p_soft: float = 0.15
    """Probability of a too-soft strike."""
    p_hard: float = 0.15
    """Probability of a too-hard strike (the rest of the probability is ``wide``)."""
    aimed_angle_sigma_rad: float = 0.01
    """Aimed strikes: Gaussian error of the direction, radians."""
    aimed_speed_scale: tuple[float, float] = (0.97, 1.03)
    """Aimed strikes: the estimated speed times U(low, high)."""
    soft_speed_scale: tuple[float, float] = (0.3, 0.75)
    """Soft strikes: the estimated speed times U(low, high)."""
    hard_speed_scale: tuple[float, float] = (1.35, 2.0)
    """Hard strikes: the estimated speed times U(low, high)."""
    wide_angle_rad: tuple[float, float] = (0.15, 0.5)
    """Wide strikes: turned off the bucket line by U(low, high) radians, either side."""
    max_speed_mps: float = 1.7
    """No strike is commanded faster than this, m/s (the arm's per-step reach at 60 Hz is 1.8)."""
    min_speed_mps: float = 0.15
    """Nor slower than this, m/s."""
    p_reach_over: float = 0.5
    """Probability that the arm first passes over the ball (hiding it from the camera)."""
    reach_over_height_m: tuple[float, float] = (0.04, 0.10)
    """Height of the bat's underside above the ball's top during that pass, metres."""
    reach_over_dwell_steps: tuple[int, int] = (3, 12)
    """Control steps the arm holds still over the ball, drawn from this closed range."""


@dataclass(frozen=True)
class StrikePlan:
    """One episode's strike (recorded in ``episodes.jsonl`` as ``"strike"``)."""

    kind: str
    """One of :data:`STRIKE_KINDS`."""
    theta_rad: float
    """Direction of the strike in the table plane, radians from +x (towards +y)."""
    speed_mps: float
    """Commanded tip speed through the ball, m/s."""
    aim_theta_rad: float
    """Direction from the ball to the bucket centre, radians."""
    aim_speed_mps: float
    """The speed :func:`aimed_speed` estimates for the bucket, m/s."""
    reach_over_m: float | None
    """Height of the bat's underside above the ball's top when the arm first passes over the
    ball, hiding it from the camera (None: it does not), metres."""
    reach_over_dwell_steps: int
    """Control steps it holds still there (0 without the pass)."""

    def to_json(self) -> dict[str, Any]:
        """The plan as a JSON-ready dict."""
        return asdict(self)


def aimed_speed(ball_xyz: np.ndarray, bucket_xyz: np.ndarray, scene: SceneConfig) -> float:
    """The commanded tip speed (m/s) that drops the ball's centre into the bucket centre.

    A ballistic estimate calibrated by measurement: the flight speed ``u`` that carries the
    ball's centre, falling freely from its height at rest to the rim's, over the horizontal
    distance from the table edge to the bucket's centre along the line; then
    ``SPEED_PER_FLIGHT_SPEED * u + SPEED_OFFSET_MPS`` (the fit of that ``u`` to the
    commanded speeds that put the rim-height crossing on the bucket's centre).

    Args:
        ball_xyz: ``(3,)`` the ball's centre at rest, metres, world.
        bucket_xyz: ``(3,)`` the bucket's centre (any height), metres, world.
        scene: the world (table edge and height, bucket rim, gravity).
    """
    d = np.asarray(bucket_xyz[:2], float) - np.asarray(ball_xyz[:2], float)
    dist = float(np.linalg.norm(d))
    dx = max(float(d[0]) / max(dist, 1e-9), 1e-3)
    to_edge = max(scene.table.x_max - float(ball_xyz[0]), 0.0) / dx
    drop = max(float(ball_xyz[2]) - scene.bucket.rim_z, 1e-3)
    t_fall = math.sqrt(2.0 * drop / -scene.physics.gravity)
    flight = max(dist - to_edge, 0.0)
    return SPEED_PER_FLIGHT_SPEED * flight / t_fall + SPEED_OFFSET_MPS


def sample_strike(rng: np.random.Generator, mix: StrikeMix, ball_xyz: np.ndarray, bucket_xyz: np.ndarray,
                  scene: SceneConfig) -> StrikePlan:
    """Draw one strike: the kind, then its direction, speed and approach, in a fixed order.

    Args:
        rng: the episode's generator.
        mix: the kinds' probabilities and ranges.
        ball_xyz: ``(3,)`` the ball's centre at rest, metres.
        bucket_xyz: ``(3,)`` the bucket's centre, metres.
        scene: the world.
    """
    u = float(rng.random())
    cuts = np.cumsum([mix.p_aimed, mix.p_soft, mix.p_hard])
    kind = STRIKE_KINDS[int(np.searchsorted(cuts, u, side="right"))]
    d = np.asarray(bucket_xyz[:2], float) - np.asarray(ball_xyz[:2], float)
    aim_theta = math.atan2(float(d[1]), float(d[0]))
    aim_speed = aimed_speed(ball_xyz, bucket_xyz, scene)
    angle_error, scale = float(rng.normal(0.0, mix.aimed_angle_sigma_rad)), float(rng.uniform(*mix.aimed_speed_scale))
    if kind == "soft":
        scale = float(rng.uniform(*mix.soft_speed_scale))
    elif kind == "hard":
        scale = float(rng.uniform(*mix.hard_speed_scale))
    elif kind == "wide":
        side = 1.0 if rng.random() < 0.5 else -1.0
        angle_error = side * float(rng.uniform(*mix.wide_angle_rad))
    speed = float(np.clip(aim_speed * scale, mix.min_speed_mps, mix.max_speed_mps))
    over, dwell = None, 0
    if rng.random() < mix.p_reach_over:
        over = float(rng.uniform(*mix.reach_over_height_m))
        dwell = int(rng.integers(mix.reach_over_dwell_steps[0], mix.reach_over_dwell_steps[1] + 1))
    return StrikePlan(kind=kind, theta_rad=aim_theta + angle_error, speed_mps=speed, aim_theta_rad=aim_theta,
                      aim_speed_mps=aim_speed, reach_over_m=over, reach_over_dwell_steps=dwell)


class ScriptedStrike:
    """Turn a :class:`StrikePlan` into the robot's unit Δxyz actions, one per control step.

    The pass over the ball puts the middle of the bat's barrel (horizontal, pointing away
    from the base) on the camera's ray through the ball's centre, so that it covers the ball.

    Args:
        plan: the strike.
        ball_xyz: ``(3,)`` the ball's centre at rest, metres (read once: it rests until hit).
        ball_radius_m: its radius, metres.
        action_scale_m: the robot's n, metres per unit action.
        control_dt_s: seconds per control step.
        bat: the bat's shape (barrel radius and length).
        eye_xyz: ``(3,)`` the camera's position, metres (the nominal one will do).
        standoff_m: the run-up, metres behind the ball's centre.
        hover_m: height above the ball's centre at which the tip crosses to the line, metres.
        settle_m: the strike starts once the tip is this close to the standoff point, metres.
    """

    def __init__(self, plan: StrikePlan, ball_xyz: np.ndarray, ball_radius_m: float, action_scale_m: float,
                 control_dt_s: float, bat: BatConfig, eye_xyz: np.ndarray, standoff_m: float = 0.10,
                 hover_m: float = 0.05, settle_m: float = 0.003) -> None:
        self.plan, self.n, self.dt, self.settle_m = plan, action_scale_m, control_dt_s, settle_m
        self.ball = np.asarray(ball_xyz, float)
        self.d = np.array([math.cos(plan.theta_rad), math.sin(plan.theta_rad), 0.0])
        self.start = self.ball - self.d * standoff_m
        self.hover = self.start + np.array([0.0, 0.0, hover_m])
        self.waypoints: list[tuple[np.ndarray, int]] = []
        if plan.reach_over_m is not None:
            eye = np.asarray(eye_xyz, float)
            z = self.ball[2] + ball_radius_m + plan.reach_over_m + bat.barrel_radius
            on_ray = eye + (self.ball - eye) * (eye[2] - z) / (eye[2] - self.ball[2])
            radial = np.array([on_ray[0], on_ray[1], 0.0]) / max(float(np.linalg.norm(on_ray[:2])), 1e-9)
            self.waypoints.append((on_ray + radial * bat.barrel_length / 2.0, plan.reach_over_dwell_steps))
        self.waypoints.append((self.hover, 0))
        self.striking = False

    def act(self, target_xyz: np.ndarray, tip_xyz: np.ndarray) -> np.ndarray:
        """The unit action ``(3,)`` for the commanded tip ``target_xyz`` and the measured tip."""
        target = np.asarray(target_xyz, float)
        if not self.striking and self.waypoints:
            point, dwell = self.waypoints[0]
            if float(np.linalg.norm(point - target)) < 1e-3:
                if dwell > 0:
                    self.waypoints[0] = (point, dwell - 1)
                    return np.zeros(3)
                self.waypoints.pop(0)
        if not self.striking and not self.waypoints:
            settled = (float(np.linalg.norm(target - self.start)) < 1e-3
                       and float(np.linalg.norm(np.asarray(tip_xyz) - target)) < self.settle_m)
            self.striking = settled
        if self.striking:
            step = self.d * self.plan.speed_mps * self.dt
        elif self.waypoints:
            step = self.waypoints[0][0] - target
        else:
            step = self.start - target
        return np.clip(step / self.n, -1.0, 1.0)
