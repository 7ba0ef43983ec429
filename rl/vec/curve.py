"""The action curve of :mod:`rl.policies.action_curve` as a vector-env wrapper, for training."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from rl.policies.action_curve import action_curve

__all__ = ["VecActionCurve"]


class VecActionCurve(VecEnvWrapper):
    """Pass each action through :func:`rl.policies.action_curve.action_curve` with ``power``
    (``action_power``: what :func:`rl.policies.format.save_policy` records)."""

    def __init__(self, venv: VecEnv, power: float) -> None:
        super().__init__(venv)
        self.action_power = float(power)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(action_curve(actions, self.action_power))

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_wait(self):  # type: ignore[no-untyped-def]
        return self.venv.step_wait()
