"""Configuration of the BucketStrike environment: task, action, workspace, looks, reward, roll-out.

Every length is in metres in the world frame of :mod:`sim` (robot base at the
origin, ball centre starting at (0.8, 0, 0), bucket centred at (0.97, 0, -0.1)).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Literal

from armstrike import UserError
from sim.robot import RobotConfig

__all__ = ["EnvConfig", "RewardConfig", "RolloutConfig", "Shaping", "env_config_from_dict", "mend_retired"]

log = logging.getLogger(__name__)

Shaping = Literal["paper", "line"]
"""Reward form: the paper's (section 2.4) or the paper's plus the aiming-line term (called
"aim" before the ``aim`` level took that name; old run configs are migrated)."""


@dataclass(frozen=True)
class RewardConfig:
    """The two-phase reward of the paper's section 2.4, with its weights.

    Phase 1 (before the first bat-ball contact), every step::

        r = -dist_weight * |tip - ball| - step_weight * |delta_tip|

    Phase 2 (after the contact the arm stops and the ball's roll-out is simulated),
    once, on the last step::

        r = -final_dist_weight * |ball_final_xy - bucket_xy| + success_bonus * is_success

    With ``shaping="line"`` phase 1 also pays ``-aim_weight * d_aim`` where ``d_aim``
    is the tip's distance from the bucket-to-ball line behind the ball (the
    scripted striker's aiming line); this is an addition to the paper, off by default.
    """

    shaping: Shaping = "paper"
    """"paper": the paper's two-phase form; "line": plus the aiming-line term."""
    dist_weight: float = 0.1
    """Phase 1 penalty per metre of bat-tip-to-ball distance, per step."""
    step_weight: float = 0.1
    """Phase 1 penalty per metre of commanded tip displacement, per step."""
    final_dist_weight: float = 10.0
    """Phase 2 penalty per metre of the ball's final horizontal distance from the bucket centre."""
    success_bonus: float = 10.0
    """Phase 2 bonus when the ball ends inside the bucket."""
    aim_weight: float = 0.5
    """Per-step penalty per metre off the aiming line (only with shaping="line")."""
    no_contact_final: bool = False
    """An episode truncated before any contact also pays phase 2's reward (no bonus) for the
    ball where it lies, so that never striking scores as a strike that left the ball where
    it was; False: no final reward (the paper's), which lets a policy learn to hover."""


@dataclass(frozen=True)
class RolloutConfig:
    """Phase 2: how long the ball's roll-out runs and when it counts as over."""

    max_time_s: float = 4.0
    """Longest simulated roll-out after the contact, seconds."""
    check_every: int = 4
    """Physics steps between two checks of the ball's state."""
    rest_speed_mps: float = 0.005
    """Below this speed a ball on the table is at rest (the roll-out ends, no success)."""
    settle_in_bucket: bool = False
    """Wait until the ball comes to rest inside the bucket; False ends the roll-out as
    soon as the ball's centre is one radius below the rim inside the walls, from where
    it cannot leave (the same outcome, several times cheaper)."""
    fallen_margin_m: float = 0.05
    """A ball this far below the bucket's floor has fallen past it (the roll-out ends)."""


@dataclass(frozen=True)
class EnvConfig:
    """The BucketStrike env: which task, the robot's action, the workspace, the looks, the reward and the
    roll-out. What the policy is shown of the ball and the bucket is perception's
    (:class:`rl.perception.config.PerceptionConfig`, beside it on the run's spec)."""

    task: str = "paper"
    """The level: a name in :data:`rl.env.tasks.TASKS` ("paper": the paper's task)."""
    max_steps: int = 125
    """Control steps per episode before truncation (the paper's 125)."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    """The robot: action scale n, the bat's pitch phi, the workspace box (:class:`sim.robot.RobotConfig`)."""
    ball_y_range_m: float = 0.1
    """Half-width y of the ball's start, (0.8, U(-y, y), 0) (the paper's Fig. 9 protocol)."""
    ball_x_m: float | None = None
    """Pin the ball's start x, metres (the ``aim`` level, whose ball x is otherwise drawn over
    its strike region; the paper's level always starts at x = 0.8)."""
    bucket_jitter_m: float = 0.0
    """Bucket centre jitter at reset: y in U(-j, j), x in U(0, j) (away from the table)."""
    appearance: str | None = None
    """Detector mode's look randomisation at reset: a preset of :mod:`sim.randomization`
    ("none", "light", "full") or a JSON config file; None: the detector's own training-set
    config (from its checkpoint; "none" for the colour stand-in)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The reward's form and weights."""
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    """Phase 2 roll-out settings."""
    image_size_px: int = 128
    """The acquisition frame's size, pixels (square): what the env renders for perception
    (:meth:`~rl.env.core.BucketStrikeEnv.render_frame`)."""


_RETIRED = {"control_substeps": 4, "randomize_appearance": None}
_ROBOT_KEYS = ("action_scale_m", "phi_rad", "workspace_min_xyz", "workspace_max_xyz")
"""Robot fields that older run configs held flat in the env config."""
"""Fields of older run configs: the physics owns the control rate now (``sim.PhysicsConfig``),
and the look randomisation is one preset or file (``appearance``)."""


RETIRED_VALUES: dict[str, dict[Any, Any]] = {"shaping": {"aim": "line"}, "appearance": {"jitter": None}}
"""Values older run configs hold that this version names otherwise, wherever the setting sits
(a run's arguments, its env config, its reward): "aim" names the level now, so the shaping is
"line"; the retired "jitter" looks are the detector's own (None)."""


def mend_retired(d: dict[str, Any]) -> dict[str, Any]:
    """``d`` (a config section) with its :data:`RETIRED_VALUES` renamed, each with a warning; the
    one migration of old values that run configs, env configs and rewards share."""
    out = dict(d)
    for key, renamed in RETIRED_VALUES.items():
        value = out.get(key)
        if isinstance(value, str) and value in renamed:
            log.warning("run config: %s %r is retired: reading it as %r", key, value, renamed[value])
            out[key] = renamed[value]
    return out


def env_config_from_dict(d: dict[str, Any]) -> EnvConfig:
    """Rebuild an :class:`EnvConfig` from ``dataclasses.asdict`` output (as stored in config.json).

    Older configs load too: their flat robot fields go into ``robot``, ``control_substeps``
    (now the physics' own) and ``randomize_appearance`` are dropped, and the retired
    ``appearance="jitter"`` becomes None (the detector's own looks), each with a warning
    when it mattered.

    Raises:
        UserError: a field this version does not know.
    """
    fields = mend_retired(d)
    for key, default in _RETIRED.items():
        if key in fields and fields.pop(key) not in (default, None):
            log.warning("run config: %s is no longer an env setting; ignored", key)
    fields["reward"] = mend_retired(fields.get("reward", {}))
    robot = dict(fields.pop("robot", {}))
    robot |= {k: fields.pop(k) for k in _ROBOT_KEYS if k in fields}
    for key in ("workspace_min_xyz", "workspace_max_xyz"):
        if key in robot:
            robot[key] = tuple(robot[key])
    try:
        fields["robot"] = RobotConfig(**robot)
        fields["reward"] = RewardConfig(**fields.get("reward", {}))
        fields["rollout"] = RolloutConfig(**fields.get("rollout", {}))
        return EnvConfig(**fields)
    except TypeError as exc:
        raise UserError(f"a run's env config does not fit this rl ({exc}): start a new run") from exc
