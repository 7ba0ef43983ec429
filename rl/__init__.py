"""The BucketStrike environment, its tasks, perception, the scripted strikers, PPO training and evaluation.

Importing :mod:`rl` registers the gymnasium ids in :data:`ENV_IDS` (:mod:`rl.registry`), two
to four per level: ``{Name}-Oracle-v0`` (ball and bucket from the simulator),
``{Name}-Detector-v0`` (from the detector on the top-down frame) and, for the ``aim`` and
``rolling`` levels, ``{Name}-Tracker-v0`` (the detector's frames through the 3-D ball tracker). A perceiving id
needs a detector::

    env = gymnasium.make("BucketStrike-Detector-v0", detector="runs/vision")  # or "colour"

- ``BucketStrike``: the paper's level, ball start y in U(-0.1, 0.1) m;
- ``BucketStrikePaper``: the paper's training set-up, y in U(-0.005, 0.005) m;
- ``BucketStrikeAim``: the ``aim`` level (:class:`~rl.env.tasks.AimTask`): ball anywhere in the
  strike region, the bucket drawn per episode beyond the far edge; the commanded tip may
  go 30 mm below the ball's centre, where the bat hits the table.
- ``BucketStrikeRolling``: the ``rolling`` level (:class:`~rl.env.tasks.RollingTask`): ``aim``
  with the ball already rolling at 0.05-0.3 m/s at reset; oracle and tracker ids only (the
  detector alone gives no velocity).
- ``BucketStrikeObstacles``: the ``obstacles`` level (:class:`~rl.env.tasks.ObstacleTask`):
  ``aim`` with one or two posts on the table, which the arm must not touch; oracle, detector
  and tracker ids (a detector trained on the level's frames, with the ``obstacle`` class, reads
  the posts from each episode's first frame).

Many envs: ``rl.vec.factory.make_vec_env(rl.resolve_spec(env_id, detector), n_envs, seed)``.
Each level is declared once, a :class:`~rl.registry.Level` record in :data:`rl.registry.LEVELS`
(its ids, short name, scripted striker and settings); a new level is that record, its
:class:`~rl.env.tasks.Task` subclass and its world.

Subpackages, imports running one way (import-linter's ``rl layers`` contract):
``cli > evaluation > training > vec > spec > registry > perception | policies > env``.
"""

from __future__ import annotations

from rl.env.config import EnvConfig, RewardConfig, RolloutConfig
from rl.env.core import BucketStrikeEnv
from rl.env.recording import Recorder
from rl.env.tasks import TASKS, AimTask, ObstacleTask, PaperTask, RollingTask, Task
from rl.perception.config import EstimateNoise, PerceptionConfig
from rl.policies.striker import ScriptedStriker, StrikerConfig
from rl.registry import (
    ENV_IDS,
    LEVELS,
    Level,
    env_config_for,
    perception_config_for,
    register_level,
    register_task,
    task_for,
)
from rl.spec import RunSpec, resolve_spec

__all__ = [
    "ENV_IDS",
    "LEVELS",
    "TASKS",
    "AimTask",
    "BucketStrikeEnv",
    "EnvConfig",
    "EstimateNoise",
    "Level",
    "ObstacleTask",
    "PaperTask",
    "PerceptionConfig",
    "Recorder",
    "RollingTask",
    "RewardConfig",
    "RolloutConfig",
    "RunSpec",
    "ScriptedStriker",
    "StrikerConfig",
    "Task",
    "env_config_for",
    "perception_config_for",
    "register_level",
    "register_task",
    "resolve_spec",
    "task_for",
]
