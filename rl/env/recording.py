"""Recording as a wrapper: trajectories (Figs. 10-11) and top-down frames (the rollout GIF).

:class:`Recorder` keeps, for the current episode, the bat tip and the ball after each
step and at each checked state of the roll-out after contact (through the env's
roll-out hook, inside ``step()``), and optionally the frames and a detector's
detections on them. The env itself records nothing.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rl.env.core import BucketStrikeEnv
from rl.env.tasks import RolloutState
from vision.types import Detection, DetectorProtocol

__all__ = ["Recorder"]


class Recorder(gym.Wrapper):
    """Record each episode of a :class:`~rl.env.core.BucketStrikeEnv` into :attr:`trace`.

    Args:
        env: the env (or a wrapper around one).
        frames: also keep top-down frames: one a control step, also during the roll-out.
        detector: with ``frames``, detect each frame too (``trace["detections"]``; None
            entries without a detector), to draw what the detector saw.

    ``trace``: ``tip_xyz`` and ``ball_xyz`` (lists of ``(3,)`` metres, world), ``frames``
    (``(H, W, 3)`` uint8) and ``detections``, reset at every ``reset()``.
    """

    def __init__(self, env: gym.Env, frames: bool = False, detector: DetectorProtocol | None = None) -> None:
        super().__init__(env)
        self.base: BucketStrikeEnv = env.unwrapped  # type: ignore[assignment]
        self.keep_frames, self.detector = frames, detector
        self.trace: dict[str, list[Any]] = self._empty()
        hooks = self.base.rollout_hooks  # an env wrapped again keeps one recorder: this one
        hooks[:] = [h for h in hooks if not isinstance(getattr(h, "__self__", None), Recorder)]
        hooks.append(self._on_rollout_state)

    @staticmethod
    def _empty() -> dict[str, list[Any]]:
        return {"tip_xyz": [], "ball_xyz": [], "frames": [], "detections": []}

    def _record(self, frame: bool = True) -> None:
        self.trace["tip_xyz"].append(self.base.robot.tip_xyz())
        self.trace["ball_xyz"].append(self.base.world.position("ball"))
        if self.keep_frames and frame:
            rgb = self.base.render_frame()
            det: Detection | None = None
            if self.detector is not None:
                cam = self.base.camera
                det = self.detector.detect(rgb, cam.K, cam.T_cam_world)
            self.trace["frames"].append(rgb)
            self.trace["detections"].append(det)

    def _on_rollout_state(self, state: RolloutState) -> None:
        ro, physics = self.base.config.rollout, self.base.scene.physics
        per_frame = max(1, round(physics.substeps / ro.check_every))
        if state.check % per_frame == 0:
            self._record()

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env and start a new trace."""
        out = self.env.reset(**kwargs)
        self.trace = self._empty()
        self._record()
        return out

    def close(self) -> None:
        """Stop recording (the hook leaves the env) and close the env."""
        hooks = self.base.rollout_hooks
        hooks[:] = [h for h in hooks if getattr(h, "__self__", None) is not self]
        super().close()

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step the env (the roll-out's states arrive through the hook) and record the result."""
        out = self.env.step(action)
        self._record()
        return out
