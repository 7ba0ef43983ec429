"""Baselines beside PPO: random actions and the no-aim pusher (SB3-style ``predict``).

The scripted striker that aims (:class:`rl.policies.aim_striker.AimStriker`; each level's is
its :class:`rl.registry.Level`'s, :func:`rl.registry.scripted_for`) is the third; it defines what
is feasible. These two show what is not skill: a success rate they reach
says nothing about a policy.
"""

from __future__ import annotations

import numpy as np

from rl.policies.aim_striker import AimStriker, InterceptStriker

__all__ = ["InterceptPusher", "NoAimPusher", "RandomPolicy"]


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


class InterceptPusher(InterceptStriker):
    """The ``rolling`` level's no-aim pusher: it meets the rolling ball as the intercept striker
    does, then pushes it along +x in the ball's frame at a fixed commanded speed, whatever the
    bucket's position; it does not aim the launch either (the ball keeps its own velocity's
    share, which the striker's ``carry`` takes out).

    Args are :class:`~rl.policies.aim_striker.InterceptStriker`'s, with ``speed_mps`` required.
    """

    def strike(self, ball: np.ndarray, bucket: np.ndarray, v: np.ndarray,
               time_s: float) -> tuple[np.ndarray, float]:
        """Always +x at the fixed speed."""
        return np.array([1.0, 0.0, 0.0]), float(self.speed_mps)  # type: ignore[arg-type]
