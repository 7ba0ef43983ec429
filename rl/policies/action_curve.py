"""A policy's action curve: each action component ``a`` becomes ``sign(a) |a|^p`` before the env
sees it (``rl train --action-power``), so that small actions, the fine moves of lining up,
get a finer step while the largest step stays the env's ``n``.

The curve belongs to the policy, not to the env: :class:`rl.vec.curve.VecActionCurve`
applies it while a policy trains, and the saved policy (:mod:`rl.policies.format`) records
``p`` and applies it in its ``predict``, so any env of the level evaluates it as it was trained.
"""

from __future__ import annotations

import numpy as np

__all__ = ["action_curve"]


def action_curve(action: np.ndarray, power: float) -> np.ndarray:
    """``sign(a) |a|^power`` of ``action`` clipped to [-1, 1] (power 1: the action itself)."""
    if power == 1.0:
        return action
    a = np.clip(np.asarray(action, np.float32), -1.0, 1.0)
    return (np.sign(a) * np.abs(a) ** power).astype(np.float32)
