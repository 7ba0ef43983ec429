"""The observation of paper eq. 1: ball, bat tip and bucket positions and the vectors between them.

Layout of the ``(18,)`` float32 vector, world frame, metres::

    0:3    ball centre                    (x_b, y_b, z_b)
    3:6    bat tip                        (x_4, y_4, z_4)
    6:9    bucket centre at rim height    (x_t, y_t, z_t)
    9:12   ball - tip                     (Dist_ball_arm as a vector)
    12:15  bucket - ball                  (Dist_ball_box as a vector)
    15:18  commanded tip target - tip     (the controller's lag; known in both modes)

The perception part (ball and bucket, and the vectors that use them) is what the
detector supplies in detector mode; :func:`with_perception` rewrites just that part.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

__all__ = [
    "BALL",
    "BUCKET",
    "OBS_BOUND",
    "OBS_DIM",
    "TIP",
    "build_observation",
    "observation_space",
    "with_perception",
]

OBS_DIM = 18
"""Length of the observation vector."""
OBS_BOUND = 2.0
"""Every entry lies in [-OBS_BOUND, OBS_BOUND] metres (values are clipped to it)."""
BALL = slice(0, 3)
"""Where the ball centre sits in the observation."""
TIP = slice(3, 6)
"""Where the bat tip sits in the observation."""
BUCKET = slice(6, 9)
"""Where the bucket centre sits in the observation."""


def observation_space() -> spaces.Box:
    """The ``Box(-2, 2, (18,), float32)`` observation space."""
    return spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(OBS_DIM,), dtype=np.float32)


def build_observation(
    ball_xyz: np.ndarray, tip_xyz: np.ndarray, bucket_xyz: np.ndarray, target_xyz: np.ndarray
) -> np.ndarray:
    """Assemble the ``(18,)`` float32 observation from ``(3,)`` world positions, metres."""
    obs = np.concatenate(
        [ball_xyz, tip_xyz, bucket_xyz, ball_xyz - tip_xyz, bucket_xyz - ball_xyz, target_xyz - tip_xyz]
    )
    return np.clip(obs, -OBS_BOUND, OBS_BOUND).astype(np.float32)


def with_perception(obs: np.ndarray, ball_xyz: np.ndarray, bucket_xyz: np.ndarray) -> np.ndarray:
    """A copy of ``obs`` (18,) with the ball and bucket (and the vectors using them) replaced."""
    tip = obs[TIP].astype(np.float64)
    target = tip + obs[15:18]
    return build_observation(np.asarray(ball_xyz), tip, np.asarray(bucket_xyz), target)
