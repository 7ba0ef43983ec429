"""The ``aim`` level's scripted striker: aim at the bucket, set the speed from a fitted
launch-speed -> landing model.

:class:`AimStriker` reads only the observation (so it runs through any perception): it
hovers to a point ``standoff_m`` behind the ball on the bucket-to-ball line, drops to the
ball centre's height, waits for the tip to settle, then drives the commanded tip through
the ball at a constant speed. The speed comes from a :class:`LandingModel`: how far the
ball travels (start to where its centre passes the bucket's rim height) for a commanded
speed and the ball's run to the table edge. ``python -m rl scan`` measures that over a grid
of strikes and refits the model (``rl/models/aim_landing.json``); the model file records
the geometry it was fitted on, and a test fails when the level's geometry changes.

The striker's state lives in the observation (the commanded tip target, from the lag
slot): a batch of envs needs no per-env memory.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import UserError, read_json, write_json
from rl.env.observation import AIM_LAYOUT, ObservationLayout
from rl.env.rewards import strike_direction
from sim import SceneConfig

__all__ = ["DEFAULT_MODEL_PATH", "AimStriker", "AimStrikerConfig", "InterceptConfig", "InterceptStriker", "LandingModel",
           "ObstacleStriker", "geometry_key"]

DEFAULT_MODEL_PATH = Path(__file__).parents[1] / "models" / "aim_landing.json"
"""The committed landing model of the ``aim`` level (``python -m rl scan`` rewrites it)."""


def geometry_key(scene: SceneConfig, robot: Any) -> str:
    """A short hash of everything a landing model depends on: the world and the robot (not the
    calibration markers, which are paint: visual only, nor the obstacle posts, which a level
    stands off the strike's line)."""
    world = {k: v for k, v in asdict(scene).items() if k not in ("markers", "obstacles")}
    blob = json.dumps({"scene": world, "robot": asdict(robot)}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class AimStrikerConfig:
    """How the striker lines up and strikes."""

    standoff_m: float = 0.10
    """Run-up: the strike starts this far behind the ball's centre, metres (long enough for
    the arm to reach the commanded speed before the contact)."""
    hover_m: float = 0.05
    """Height above the ball's centre at which the tip crosses to the line, metres."""
    settle_m: float = 0.003
    """The strike starts once the tip is this close to the standoff point, metres."""


@dataclass(frozen=True)
class LandingModel:
    """Travel to the rim-height crossing as a polynomial in the commanded speed ``v`` (m/s)
    and the ball's run to the table edge along the strike ``s`` (m)::

        L = c0 + c1 v + c2 v^2 + c3 s + c4 v s + c5 v^2 s

    Attributes:
        coef: the six coefficients.
        speed_range_mps: the commanded speeds the scan covered.
        edge_x_m: the table's far edge.
        geometry: :func:`geometry_key` of the world it was fitted in.
        rms_m: the fit's RMS residual over the scan, metres.
        points: strikes in the fit.
    """

    coef: tuple[float, ...]
    speed_range_mps: tuple[float, float]
    edge_x_m: float
    geometry: str
    rms_m: float
    points: int

    @staticmethod
    def features(v: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The design matrix ``(n, 6)``."""
        v, s = np.asarray(v, float), np.asarray(s, float)
        return np.stack([np.ones_like(v), v, v * v, s, v * s, v * v * s], axis=-1)

    @classmethod
    def fit(cls, v: np.ndarray, s: np.ndarray, travel_m: np.ndarray, edge_x_m: float,
            geometry: str) -> LandingModel:
        """Least squares over the scan's strikes (the ones that crossed the rim height)."""
        X = cls.features(v, s)
        coef, *_ = np.linalg.lstsq(X, travel_m, rcond=None)
        rms = float(np.sqrt(np.mean((X @ coef - travel_m) ** 2)))
        return cls(tuple(map(float, coef)), (float(np.min(v)), float(np.max(v))), float(edge_x_m),
                   geometry, rms, int(len(v)))

    def travel_m(self, v: np.ndarray | float, s: np.ndarray | float) -> np.ndarray:
        """Predicted travel for commanded speed ``v`` and run to the edge ``s``."""
        return self.features(np.asarray(v, float), np.asarray(s, float)) @ np.asarray(self.coef)

    def run_to_edge_m(self, ball_xy: np.ndarray, direction_xy: np.ndarray) -> float:
        """The ball's run from its start to the table's far edge along ``direction_xy``."""
        dx = max(float(direction_xy[0]), 1e-3)
        return max(self.edge_x_m - float(ball_xy[0]), 0.0) / dx

    def speed_for(self, ball_xy: np.ndarray, bucket_xy: np.ndarray) -> float:
        """The commanded speed whose predicted travel reaches the bucket centre."""
        d = np.asarray(bucket_xy, float) - np.asarray(ball_xy, float)
        dist = float(np.linalg.norm(d))
        s = self.run_to_edge_m(ball_xy, d / max(dist, 1e-9))
        grid = np.linspace(*self.speed_range_mps, 401)
        travel = self.travel_m(grid, np.full_like(grid, s))
        return float(grid[int(np.argmin(np.abs(travel - dist)))])

    def save(self, path: Path) -> None:
        """Write the model as JSON."""
        write_json(path, asdict(self), indent=1)

    @classmethod
    def load(cls, path: Path = DEFAULT_MODEL_PATH) -> LandingModel:
        """Read a model written by :meth:`save` (one error line if it is missing or odd)."""
        d = read_json(Path(path), missing_hint="run `python -m rl scan` to fit it")
        try:
            return cls(tuple(d["coef"]), tuple(d["speed_range_mps"]), float(d["edge_x_m"]),
                       str(d["geometry"]), float(d["rms_m"]), int(d["points"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"{path}: not a landing model ({exc}): run `python -m rl scan` again") from exc


class AimStriker:
    """Aim behind the ball on the bucket-to-ball line, then strike at the model's speed.

    Args:
        action_scale_m: the env's n (metres per unit action).
        control_dt_s: seconds per control step.
        model: the landing model (None: strike at ``speed_mps``).
        layout: the task's observation layout.
        config: the approach.
        speed_mps: a fixed commanded speed (the scan's strikes; needs ``model=None``).
        speed_scale: multiply the model's speed (the tolerance scan).
        angle_offset_rad: turn the strike direction by this much (the tolerance scan).
    """

    def __init__(self, action_scale_m: float, control_dt_s: float, model: LandingModel | None = None,
                 layout: ObservationLayout = AIM_LAYOUT, config: AimStrikerConfig | None = None,
                 speed_mps: float | None = None, speed_scale: float = 1.0,
                 angle_offset_rad: float = 0.0) -> None:
        if (model is None) == (speed_mps is None):
            raise ValueError("pass a landing model or a fixed speed_mps, one of the two")
        self.n, self.dt, self.model, self.layout = action_scale_m, control_dt_s, model, layout
        self.config = config if config is not None else AimStrikerConfig()
        self.speed_mps, self.speed_scale, self.angle_offset_rad = speed_mps, speed_scale, angle_offset_rad

    @classmethod
    def for_env(cls, env: Any, model: LandingModel | None = None, **kwargs: Any) -> AimStriker:
        """A striker for ``env`` (a :class:`~rl.env.core.BucketStrikeEnv` or a wrapper of one)."""
        base = env.unwrapped
        return cls(base.robot.config.action_scale_m, base.robot.control_dt_s, model,
                   base.task.layout, **kwargs)

    def direction(self, ball: np.ndarray, bucket: np.ndarray) -> np.ndarray:
        """The strike direction ``(3,)``: towards the bucket, turned by ``angle_offset_rad``."""
        d = strike_direction(ball, bucket)
        c, s = np.cos(self.angle_offset_rad), np.sin(self.angle_offset_rad)
        return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], 0.0])

    def speed(self, ball: np.ndarray, bucket: np.ndarray) -> float:
        """Commanded strike speed, m/s."""
        if self.model is None:
            return float(self.speed_mps)  # type: ignore[arg-type]
        return self.model.speed_for(ball[:2], bucket[:2]) * self.speed_scale

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action ``(3,)`` in [-1, 1] for one observation."""
        ball, tip, bucket, target = self.layout.read(obs)
        step = self.plan(ball, tip, target, self.direction(ball, bucket), lambda: self.speed(ball, bucket))
        return np.clip(step / self.n, -1.0, 1.0).astype(np.float32)

    def plan(self, ball: np.ndarray, tip: np.ndarray, target: np.ndarray, d: np.ndarray,
             speed: Callable[[], float], hover_m: float | None = None) -> np.ndarray:
        """The commanded target's step ``(3,)``, metres: hover to the standoff point behind
        ``ball`` on the line ``d`` (``hover_m`` above the ball's centre; None: the config's),
        drop to it, settle, then strike along ``d`` at ``speed()`` m/s (called only when
        striking), keeping the target on the line."""
        c = self.config
        hover = c.hover_m if hover_m is None else hover_m
        start = ball - d * c.standoff_m
        rel = target - ball
        along = -float(rel @ d)
        off_line = float(np.linalg.norm(rel + along * d))
        striking = off_line < 5e-3 and -0.05 < along < c.standoff_m - 1e-4
        settled = (float(np.linalg.norm(target - start)) < 1e-3
                   and float(np.linalg.norm(tip - target)) < c.settle_m)
        if striking or settled:
            step = d * speed() * self.dt
            if striking:  # keep the target on the (re-estimated) line
                step = step - (rel + along * d)
        elif float(np.linalg.norm((target - start)[:2])) > 0.01:
            step = start + np.array([0.0, 0.0, hover]) - target
        else:
            step = start - target
        return step

    def predict(self, obs: np.ndarray, state: object = None, episode_start: object = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's ``predict``: one observation or a batch ``(N, size)``."""
        obs = np.asarray(obs)
        if obs.ndim == 1:
            return self.act(obs), None
        return np.stack([self.act(o) for o in obs]), None


class ObstacleStriker(AimStriker):
    """:class:`AimStriker` on a table with posts: the ``obstacles`` level's striker.

    It reads the posts from the observation and crosses to the run-up point high enough to
    clear the tallest (its top, the bat's barrel radius and ``clearance_m``), then drops
    straight down to the run-up point, which the level keeps clear of every post, and strikes
    as ``aim``'s does. The bat is radial from the robot's base, so at that height it and the
    wrist clear the posts as well. Without posts it acts as :class:`AimStriker`.

    Args:
        clearance_m: the gap kept above a post's top, metres; the rest as :class:`AimStriker`.
    """

    def __init__(self, *args: Any, clearance_m: float = 0.02, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.clearance_m = clearance_m
        self.barrel_m = SceneConfig().arm.bat.barrel_radius

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action ``(3,)`` in [-1, 1] for one observation."""
        ball, tip, bucket, target = self.layout.read(obs)
        posts = self.layout.posts(obs)
        hover = None
        if len(posts):
            hover = max(self.config.hover_m, float(posts[:, 3].max()) + self.barrel_m + self.clearance_m - ball[2])
        step = self.plan(ball, tip, target, self.direction(ball, bucket), lambda: self.speed(ball, bucket), hover)
        return np.clip(step / self.n, -1.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class InterceptConfig:
    """How :class:`InterceptStriker` leads a rolling ball."""

    lag_s: float = 0.0375
    """The servo's lag behind a target moving at constant velocity, seconds (the tip trails a
    ramp by ``v * lag_s``: the ``aim`` robot's, which a test measures at 0.3 m/s)."""
    carry: float = 0.6
    """How much of the ball's own velocity its launch keeps, per unit of the commanded strike
    speed: the strike in the ball's frame is the at-rest strike at ``V* d* - carry * v``."""
    contact_m: float = 0.035
    """The tip's distance from the ball's centre at contact (the ball's radius and the bat's
    half-width), metres: where the time to contact runs out."""
    settle_s: float = 0.15
    """Time the approach takes, on top of the run-up, before the strike starts, seconds."""


class InterceptStriker(AimStriker):
    """:class:`AimStriker` in the rolling ball's frame: the ``rolling`` level's striker.

    It reads the ball's velocity ``v`` from the observation (the true one in oracle mode, the
    tracker's through perception) and predicts the ball's path as a straight line. The
    contact point is where the ball will be when the tip reaches it; the at-rest striker's
    direction ``d*`` and model speed ``V*`` are taken there. In the ball's frame the strike is
    ``aim``'s at the velocity ``V* d* - carry * v`` (the ball keeps part of its own velocity),
    the tip's run-up, settling and line keeping are ``aim``'s, and every step adds the ball's
    own motion ``v * dt`` to the commanded target, leading it by ``v * lag_s`` for the servo's
    lag. With the ball at rest it acts as :class:`AimStriker`.

    Args:
        intercept: the lead's numbers; the rest as :class:`AimStriker`.
    """

    def __init__(self, action_scale_m: float, control_dt_s: float, model: LandingModel | None = None,
                 layout: ObservationLayout = AIM_LAYOUT, config: AimStrikerConfig | None = None,
                 intercept: InterceptConfig | None = None, **kwargs: Any) -> None:
        if layout.ball_velocity is None:
            raise ValueError("the intercept striker reads the ball's velocity: give a layout with its slots")
        super().__init__(action_scale_m, control_dt_s, model, layout, config, **kwargs)
        self.intercept = intercept if intercept is not None else InterceptConfig()

    def strike(self, ball: np.ndarray, bucket: np.ndarray, v: np.ndarray,
               time_s: float) -> tuple[np.ndarray, float]:
        """The strike's direction ``(3,)`` and speed (m/s) in the ball's frame, for a contact
        ``time_s`` from now."""
        contact = ball + v * time_s
        at_rest = self.direction(contact, bucket) * self.speed(contact, bucket)
        u = at_rest - self.intercept.carry * v
        speed = float(np.linalg.norm(u))
        return u / max(speed, 1e-9), speed

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action ``(3,)`` in [-1, 1] for one observation."""
        c, k = self.config, self.intercept
        ball, tip, bucket, target = self.layout.read(obs)
        v = np.asarray(obs[self.layout.ball_velocity], dtype=float) * np.array([1.0, 1.0, 0.0])
        goal = target - v * k.lag_s  # where the commanded target puts the tip, the lag aside
        d, speed = self.strike(ball, bucket, v, 0.0)
        along_tip = -float((tip - ball) @ d)
        on_line = float(np.linalg.norm((goal - ball) + float(-(goal - ball) @ d) * d)) < 5e-3
        run = max(along_tip - k.contact_m, 0.0) / max(speed, 1e-3)
        time_s = run if on_line else k.settle_s + (c.standoff_m - k.contact_m) / max(speed, 1e-3)
        d, speed = self.strike(ball, bucket, v, time_s)
        step = self.plan(ball, tip, goal, d, lambda: speed) + v * self.dt  # aim's, moving with the ball
        return np.clip(step / self.n, -1.0, 1.0).astype(np.float32)
