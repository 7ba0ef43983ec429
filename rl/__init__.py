"""The BucketStrike environment, its tasks, the scripted striker, PPO training and evaluation.

Importing :mod:`rl` registers the gymnasium ids in :data:`ENV_IDS`, two per task
variant (``{Name}-Oracle-v0``: ball and bucket from the simulator; ``{Name}-Detector-v0``:
from the detector on the top-down frame, pass ``detector=`` to :func:`gymnasium.make`):

- ``BucketStrike``: the paper's level, ball start y in U(-0.1, 0.1) m;
- ``BucketStrikePaper``: the paper's training set-up, y in U(-0.005, 0.005) m;
- ``BucketStrikeAim``: the ``aim`` level (:class:`~rl.env.tasks.AimTask`): ball anywhere in the
  strike region, the bucket drawn per episode beyond the far edge; the commanded tip may
  go 30 mm below the ball's centre, where the bat hits the table.

A new level is a :class:`~rl.env.tasks.Task` subclass and one :func:`register_task` line.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from gymnasium.envs.registration import register, registry

from rl.env.config import EnvConfig, RewardConfig, RolloutConfig
from rl.env.core import BucketStrikeEnv
from rl.env.recording import Recorder
from rl.policies.striker import ScriptedStriker, StrikerConfig
from rl.env.tasks import TASKS, AimTask, PaperTask, Task
from sim.levels import LEVELS

__all__ = [
    "ENV_IDS",
    "TASKS",
    "AimTask",
    "BucketStrikeEnv",
    "EnvConfig",
    "PaperTask",
    "Recorder",
    "RewardConfig",
    "RolloutConfig",
    "ScriptedStriker",
    "StrikerConfig",
    "Task",
    "env_config_for",
    "register_task",
    "task_for",
]

ENV_IDS: list[str] = []
"""Every registered env id (two or three per :func:`register_task` call)."""
_SOURCES = {"Oracle": "oracle", "Detector": "detector", "Tracker": "tracker"}
_REGISTERED: dict[str, tuple[type[Task], EnvConfig]] = {}


def register_task(name: str, task: type[Task], tracker: bool = False, **config: Any) -> tuple[str, ...]:
    """Register ``task`` as ``{name}-Oracle-v0`` and ``{name}-Detector-v0`` (and, with
    ``tracker``, ``{name}-Tracker-v0``: the detector's frames through the 3-D ball tracker).

    Args:
        name: the ids' prefix, e.g. ``"BucketStrikeFar"``.
        task: the task class (its ``name`` goes into :data:`rl.env.tasks.TASKS`).
        tracker: also register the tracker id (for a layout with the ball's velocity slots).
        config: :class:`EnvConfig` fields for every id (e.g. ``ball_y_range_m=0.05``).

    Returns:
        The ids.
    """
    if TASKS.get(task.name, task) is not task:
        raise ValueError(f"task name {task.name!r} is taken by {TASKS[task.name].__name__}: give "
                         f"{task.__name__} a `name` of its own")
    TASKS[task.name] = task
    ids = []
    for src, source in _SOURCES.items():
        if source == "tracker" and not tracker:
            continue
        env_id = f"{name}-{src}-v0"
        cfg = replace(EnvConfig(), source=source, task=task.name, **config)  # type: ignore[arg-type]
        _REGISTERED[env_id] = (task, cfg)
        if env_id not in registry:
            register(id=env_id, entry_point="rl.env.core:BucketStrikeEnv",
                     kwargs={"config": cfg, "task": task}, max_episode_steps=None)
        if env_id not in ENV_IDS:
            ENV_IDS.append(env_id)
        ids.append(env_id)
    return tuple(ids)


def env_config_for(env_id: str) -> EnvConfig:
    """The :class:`EnvConfig` that the registered ``env_id`` builds."""
    return _REGISTERED[env_id][1]


def task_for(env_id: str) -> type[Task]:
    """The task class of the registered ``env_id``."""
    return _REGISTERED[env_id][0]


register_task("BucketStrike", PaperTask, ball_y_range_m=0.1)
register_task("BucketStrikePaper", PaperTask, ball_y_range_m=0.005)
register_task("BucketStrikeAim", AimTask, tracker=True, ball_y_range_m=0.12,
              robot=LEVELS["aim"].robot, calibration="nominal")
