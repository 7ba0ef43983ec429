"""The pixels source: the policy sees the camera's frame itself, not perception's estimates.

:class:`PixelsObservation` replaces the env's observation vector by a ``Dict`` of the top-down
frame, rendered at ``pixels_px`` square (``"pixels"``, ``(3, px, px)`` uint8, channel first as
SB3's ``CnnPolicy`` and ``MultiInputPolicy`` take it), and the arm's own slots of the vector
(``"arm"``: the bat tip and the controller's lag, which a rig reads from its joints, never from
the camera). The ball and the bucket are in the frame only: this is the ablation of the frozen
detector (``BucketStrikeAim-Pixels-v0``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from armstrike import UserError
from rl.env.observation import OBS_BOUND

__all__ = ["ARM_KEY", "MIN_PX", "PIXELS_KEY", "PixelsObservation", "arm_slots", "pixels_space"]

PIXELS_KEY, ARM_KEY = "pixels", "arm"
"""The ``Dict`` observation's keys: the frame, and the arm's own slots (normalised alone)."""
MIN_PX = 36
"""The smallest frame SB3's ``NatureCNN`` (the ``MultiInputPolicy``'s) takes: 8x8 stride 4, 4x4
stride 2 and 3x3 leave 1 pixel."""


def arm_slots(layout: Any) -> np.ndarray:
    """The indices of the arm's own slots in a layout's vector: the tip, then the lag."""
    return np.r_[layout.tip, layout.lag]


def pixels_space(layout: Any, px: int) -> spaces.Dict:
    """The pixels source's observation space for a task's ``layout`` and a ``px`` square frame."""
    return spaces.Dict({PIXELS_KEY: spaces.Box(0, 255, (3, px, px), np.uint8),
                        ARM_KEY: spaces.Box(-OBS_BOUND, OBS_BOUND, (len(arm_slots(layout)),), np.float32)})


class PixelsObservation(gym.ObservationWrapper):
    """The frame and the arm's slots in place of the observation vector (see the module docstring).

    Args:
        env: a sensed :class:`~rl.env.core.BucketStrikeEnv` (its perception the oracle's,
            :func:`~rl.perception.wrappers.passive`).
        px: the frame's side, pixels (:data:`MIN_PX` to 256).

    Raises:
        UserError: ``px`` out of range.
    """

    def __init__(self, env: gym.Env, px: int) -> None:
        super().__init__(env)
        if not MIN_PX <= int(px) <= 256:
            raise UserError(f"pixels_px={px}: give a frame side of {MIN_PX} to 256 pixels")
        self.px = int(px)
        self.arm = arm_slots(env.unwrapped.task.layout)
        self.observation_space = pixels_space(env.unwrapped.task.layout, self.px)

    def observation(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        rgb = self.env.unwrapped.render_frame(px=self.px)
        return {PIXELS_KEY: np.ascontiguousarray(np.transpose(rgb, (2, 0, 1))),
                ARM_KEY: np.asarray(observation, np.float32)[self.arm]}
