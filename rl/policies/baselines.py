"""Baselines beside PPO: random actions and the no-aim pusher (SB3-style ``predict``).

The scripted striker that aims (:class:`rl.policies.aim_striker.AimStriker`) is the third; it
defines what is feasible. These two show what is not skill: a success rate they reach
says nothing about a policy.
"""

from __future__ import annotations

import numpy as np

from rl.policies.aim_striker import AimStriker

__all__ = ["NoAimPusher", "RandomPolicy"]


class RandomPolicy:
    """Uniform random actions in [-1, 1]^3, seeded (deterministic or not, the same draws)."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(np.random.SeedSequence(seed))

    def predict(self, obs: np.ndarray, state: object = None, episode_start: object = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """One ``(3,)`` action per observation."""
        obs = np.asarray(obs)
        shape = (3,) if obs.ndim == 1 else (obs.shape[0], 3)
        return self.rng.uniform(-1.0, 1.0, shape).astype(np.float32), None


class NoAimPusher(AimStriker):
    """Line up behind the ball and push it along +x (away from the robot) at a fixed commanded
    speed, whatever the bucket's position: the policy that ignores the bucket.

    Args are :class:`AimStriker`'s, with ``speed_mps`` required.
    """

    def direction(self, ball: np.ndarray, bucket: np.ndarray) -> np.ndarray:
        """Always +x."""
        return np.array([1.0, 0.0, 0.0])
