"""The scripted striker: an analytic policy that shows the task is solvable.

It reads only the observation (so it runs in oracle and detector mode alike):
aim the bat tip at a point ``standoff_m`` behind the ball on the bucket-to-ball
line, at the ball centre's height; once the tip sits on that line, drive it
through the ball's centre towards the bucket at a speed chosen for the distance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rl.env.observation import PAPER_LAYOUT, ObservationLayout
from rl.env.rewards import strike_direction

__all__ = ["ScriptedStriker", "StrikerConfig"]


@dataclass(frozen=True)
class StrikerConfig:
    """Parameters of the scripted striker."""

    standoff_m: float = 0.05
    """Distance behind the ball's centre where the tip lines up, metres."""
    line_tol_m: float = 0.004
    """The tip counts as lined up within this distance of the aiming point's line, metres."""
    base_speed_mps: float = 0.6
    """Commanded tip speed of the strike for a ball 0.17 m from the bucket, m/s."""
    speed_per_m: float = 2.0
    """Extra strike speed per metre of ball-to-bucket distance beyond 0.17 m, (m/s)/m."""


class ScriptedStriker:
    """Aim behind the ball on the bucket-to-ball line, then strike; SB3-style ``predict``.

    Args:
        action_scale_m: the env's n (metres per unit action).
        control_dt_s: seconds per control step.
        config: aiming and speed parameters.
        layout: the task's observation layout.
    """

    def __init__(self, action_scale_m: float, control_dt_s: float, config: StrikerConfig | None = None,
                 layout: ObservationLayout = PAPER_LAYOUT) -> None:
        self.n, self.dt = action_scale_m, control_dt_s
        self.config = config if config is not None else StrikerConfig()
        self.layout = layout

    @classmethod
    def for_env(cls, env: Any, config: StrikerConfig | None = None) -> ScriptedStriker:
        """A striker for ``env`` (a :class:`~rl.env.core.BucketStrikeEnv` or a wrapper of one)."""
        base = env.unwrapped
        return cls(base.robot.config.action_scale_m, base.robot.control_dt_s, config, base.task.layout)

    def strike_speed_mps(self, ball_to_bucket_m: float) -> float:
        """Commanded tip speed for a ball this far (horizontally) from the bucket centre."""
        c = self.config
        return c.base_speed_mps + c.speed_per_m * max(ball_to_bucket_m - 0.17, 0.0)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action ``(3,)`` in [-1, 1] for one observation ``(18,)``."""
        c = self.config
        ball, tip, bucket, target = self.layout.read(obs)
        d = strike_direction(ball, bucket)
        rel = tip - ball
        along = -float(rel @ d)
        off_line = rel + along * d
        if along > 0.0 and float(np.linalg.norm(off_line)) < c.line_tol_m:
            dist = float(np.linalg.norm((bucket - ball)[:2]))
            step = d * self.strike_speed_mps(dist) * self.dt - 0.5 * off_line
        else:
            step = ball - d * c.standoff_m - target
        return np.clip(step / self.n, -1.0, 1.0).astype(np.float32)

    def predict(
        self, obs: np.ndarray, state: object = None, episode_start: object = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """SB3's ``predict``: one ``(18,)`` observation or a batch ``(N, 18)``."""
        obs = np.asarray(obs)
        if obs.ndim == 1:
            return self.act(obs), None
        return np.stack([self.act(o) for o in obs]), None
