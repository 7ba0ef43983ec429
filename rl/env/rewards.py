"""The paper's two-phase reward (section 2.4) as pure functions, plus the named shaping.

All inputs are world-frame positions in metres as ``(3,)`` arrays.
"""

from __future__ import annotations

import numpy as np

from rl.env.config import RewardConfig

__all__ = ["aim_distance", "phase1_reward", "phase2_reward", "strike_direction"]


def strike_direction(ball_xyz: np.ndarray, bucket_xyz: np.ndarray) -> np.ndarray:
    """Unit vector ``(3,)`` in the table plane from the ball towards the bucket centre."""
    d = np.array([bucket_xyz[0] - ball_xyz[0], bucket_xyz[1] - ball_xyz[1], 0.0])
    norm = float(np.linalg.norm(d))
    return d / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])


def aim_distance(tip_xyz: np.ndarray, ball_xyz: np.ndarray, bucket_xyz: np.ndarray) -> float:
    """Distance (m) of the tip from the ray that starts at the ball and points away from the bucket.

    Zero anywhere on the aiming line behind the ball (where a strike towards the
    ball's centre sends it to the bucket); in front of the ball, the distance to the ball.
    """
    d = strike_direction(ball_xyz, bucket_xyz)
    rel = tip_xyz - ball_xyz
    along = -float(rel @ d)  # > 0 behind the ball
    if along <= 0.0:
        return float(np.linalg.norm(rel))
    return float(np.linalg.norm(rel + along * d))


def phase1_reward(
    tip_xyz: np.ndarray,
    ball_xyz: np.ndarray,
    bucket_xyz: np.ndarray,
    step_m: float,
    cfg: RewardConfig,
) -> float:
    """Reward of one step before contact: falls with tip-ball distance and step size.

    Args:
        tip_xyz: bat tip after the step, metres, world.
        ball_xyz: ball centre, metres, world.
        bucket_xyz: bucket centre, metres, world.
        step_m: norm of the commanded tip displacement of this step, metres.
        cfg: weights and the shaping option.
    """
    r = -cfg.dist_weight * float(np.linalg.norm(tip_xyz - ball_xyz)) - cfg.step_weight * step_m
    if cfg.shaping == "line":
        r -= cfg.aim_weight * aim_distance(tip_xyz, ball_xyz, bucket_xyz)
    return r


def phase2_reward(ball_final_xyz: np.ndarray, bucket_xyz: np.ndarray, success: bool, cfg: RewardConfig) -> float:
    """Reward of the roll-out after contact: falls with the ball's final distance, plus the bonus."""
    dist = float(np.linalg.norm(ball_final_xyz[:2] - bucket_xyz[:2]))
    return -cfg.final_dist_weight * dist + (cfg.success_bonus if success else 0.0)
