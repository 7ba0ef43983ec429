"""The gymnasium ids: two to four per task variant, registered by :func:`register_task`.

``{Name}-Oracle-v0`` observes the simulator's ball and bucket; ``{Name}-Detector-v0`` the
detector's estimates on the top-down frame, and ``{Name}-Tracker-v0`` the detector's frames
through the 3-D ball tracker; ``{Name}-Pixels-v0`` (``aim``) the frame itself beside the arm's
own slots (:mod:`rl.perception.pixels`, the from-pixels ablation). A perceiving id needs ``detector=`` (a vision checkpoint folder,
``"colour"`` or a :class:`~vision.types.DetectorProtocol`) in :func:`gymnasium.make`; its entry
point, :func:`rl.vec.factory.make_registered`, resolves the run's spec and wraps the env in
its perception. This module only holds the table.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from gymnasium.envs.registration import register, registry

from armstrike import UserError
from rl.env.config import EnvConfig
from rl.env.tasks import TASKS, AimTask, ObstacleTask, PaperTask, RollingTask, Task
from rl.perception.config import PerceptionConfig, split_overrides
from rl.policies.aim_striker import AimStriker, InterceptStriker, ObstacleStriker
from rl.policies.baselines import InterceptPusher
from sim.levels import LEVELS as WORLDS

__all__ = ["ENTRY_POINT", "ENV_IDS", "LEVELS", "LEVEL_NAMES", "Level", "env_config_for", "level_prefix",
           "perception_config_for", "register_level", "register_task", "scripted_for", "task_for"]

ENV_IDS: list[str] = []
LEVEL_NAMES: dict[str, str] = {}
"""Each level's short name (``aim``, as ``datagen`` and ``sim`` name it) and its ids' prefix
(``BucketStrikeAim``): what every ``--level`` of ``rl`` takes."""
"""Every registered env id (one to three per :func:`register_task` call)."""
ENTRY_POINT = "rl.vec.factory:make_registered"
"""What :func:`gymnasium.make` calls (with ``env_id`` and the caller's keyword arguments)."""
_SOURCES = {"Oracle": "oracle", "Detector": "detector", "Tracker": "tracker", "Pixels": "pixels"}
_REGISTERED: dict[str, tuple[type[Task], EnvConfig, PerceptionConfig]] = {}
_LEVELS: dict[str, Level] = {}


@dataclass(frozen=True)
class Level:
    """One level of rl, declared once: its ids, what they observe, its scripted baselines and the
    settings every id of it has. Its recipe (``rl/hyperparams/ALGO.yml``) is keyed by its task's
    name, and its shipped policies are ``rl/models/NAME_ppo_sN.json``.
    """

    prefix: str
    """The ids' prefix (``BucketStrikeAim``: ``BucketStrikeAim-Oracle-v0``, ...)."""
    task: type[Task]
    """The task class (its ``name`` goes into :data:`rl.env.tasks.TASKS`; its world is its level's)."""
    name: str | None = None
    """The short name ``--level`` takes (``aim``; :data:`LEVEL_NAMES`); None: the prefix only."""
    sources: tuple[str, ...] = ("oracle", "detector")
    """Its ids' sources: oracle, detector (not for a ball that moves before the strike: the
    detector alone gives no velocity), tracker (a layout with the ball's velocity slots), pixels."""
    striker: type[AimStriker] = AimStriker
    """The scripted striker: it defines what is feasible."""
    leading_pusher: type[AimStriker] | None = None
    """The no-aim pusher that leads a moving ball (None: the ball rests until struck)."""
    config: Mapping[str, Any] = field(default_factory=dict)
    """:class:`EnvConfig` and :class:`~rl.perception.config.PerceptionConfig` fields of every id
    (e.g. ``ball_y_range_m=0.05``, ``calibration="scene"``)."""


def register_level(level: Level) -> tuple[str, ...]:
    """Register ``level``'s ids (one per source, in :data:`_SOURCES`' order) and its short name.

    Returns:
        The ids.

    Raises:
        ValueError: its task's name or its short name taken by another.
    """
    task, name = level.task, level.prefix
    if TASKS.get(task.name, task) is not task:
        raise ValueError(f"task name {task.name!r} is taken by {TASKS[task.name].__name__}: give "
                         f"{task.__name__} a `name` of its own")
    unknown = set(level.sources) - set(_SOURCES.values())
    if unknown or "oracle" not in level.sources:
        raise ValueError(f"level {name}: sources {level.sources}: give oracle and any of detector, tracker, pixels")
    TASKS[task.name] = task
    if level.name is not None:
        if LEVEL_NAMES.get(level.name, name) != name:
            raise ValueError(f"level name {level.name!r} is taken by {LEVEL_NAMES[level.name]}")
        LEVEL_NAMES[level.name] = name
    _LEVELS[name] = level
    env_fields, perception_fields = split_overrides(dict(level.config), f"level {name!r}")
    ids = []
    for src, source in _SOURCES.items():
        if source not in level.sources:
            continue
        env_id = f"{name}-{src}-v0"
        _REGISTERED[env_id] = (task, replace(EnvConfig(), task=task.name, **env_fields),
                               replace(PerceptionConfig(), source=source, **perception_fields))  # type: ignore[arg-type]
        if env_id not in registry:
            register(id=env_id, entry_point=ENTRY_POINT, kwargs={"env_id": env_id}, max_episode_steps=None)
        if env_id not in ENV_IDS:
            ENV_IDS.append(env_id)
        ids.append(env_id)
    return tuple(ids)


def register_task(name: str, task: type[Task], tracker: bool = False, detector: bool = True,
                  pixels: bool = False, level: str | None = None, **config: Any) -> tuple[str, ...]:
    """:func:`register_level` of ``Level(name, task, level, ...)``: the ids ``{name}-Oracle-v0`` and
    ``{name}-Detector-v0`` (``detector=False``: not it), with ``tracker`` ``{name}-Tracker-v0``,
    with ``pixels`` ``{name}-Pixels-v0``; ``config``: every id's settings. Returns the ids."""
    sources = ("oracle", *(["detector"] if detector else []), *(["tracker"] if tracker else []),
               *(["pixels"] if pixels else []))
    return register_level(Level(name, task, level, sources, config=config))


def scripted_for(task: str) -> tuple[type[AimStriker], type[AimStriker] | None]:
    """The scripted striker of ``task``'s level, and its no-aim pusher that leads a moving ball
    (None for a level whose ball rests until it is struck). Every level's no-aim pusher is
    :class:`~rl.policies.baselines.NoAimPusher`, which lines up on the ball where it is."""
    level = next((lv for lv in _LEVELS.values() if lv.task.name == task), None)
    return (level.striker, level.leading_pusher) if level is not None else (AimStriker, None)


def _entry(env_id: str) -> tuple[type[Task], EnvConfig, PerceptionConfig]:
    try:
        return _REGISTERED[env_id]
    except KeyError:
        raise UserError(f"env {env_id} is not registered: use one of {', '.join(ENV_IDS)}") from None


def env_config_for(env_id: str) -> EnvConfig:
    """The :class:`EnvConfig` that the registered ``env_id`` builds.

    Raises:
        UserError: ``env_id`` is not registered.
    """
    return _entry(env_id)[1]


def perception_config_for(env_id: str) -> PerceptionConfig:
    """The :class:`~rl.perception.config.PerceptionConfig` of the registered ``env_id`` (its
    ``source``: oracle, detector or tracker, and the level's own settings).

    Raises:
        UserError: ``env_id`` is not registered.
    """
    return _entry(env_id)[2]


def task_for(env_id: str) -> type[Task]:
    """The task class of the registered ``env_id``.

    Raises:
        UserError: ``env_id`` is not registered.
    """
    return _entry(env_id)[0]


def level_prefix(level: str, option: str = "--level") -> str:
    """The ids' prefix of ``level``: its short name (``aim``) or the prefix itself (``BucketStrikeAim``).

    Raises:
        UserError: neither, naming ``option`` and the levels.
    """
    if level in LEVEL_NAMES:
        return LEVEL_NAMES[level]
    if f"{level}-Oracle-v0" in ENV_IDS:
        return level
    prefixes = sorted({i.rsplit("-", 2)[0] for i in ENV_IDS})
    raise UserError(f"{option} {level}: no such level (known: {', '.join(LEVEL_NAMES)}, or an id prefix: "
                    f"{', '.join(prefixes)})")


LEVELS: tuple[Level, ...] = (
    Level("BucketStrike", PaperTask, "paper", config={"ball_y_range_m": 0.1}),
    Level("BucketStrikePaper", PaperTask, config={"ball_y_range_m": 0.005}),
    Level("BucketStrikeAim", AimTask, "aim", ("oracle", "detector", "tracker", "pixels"),
          config={"ball_y_range_m": 0.12, "robot": WORLDS["aim"].robot, "calibration": "scene"}),
    Level("BucketStrikeRolling", RollingTask, "rolling", ("oracle", "tracker"), InterceptStriker, InterceptPusher,
          config={"ball_y_range_m": 0.12, "robot": WORLDS["rolling"].robot, "calibration": "scene"}),
    Level("BucketStrikeObstacles", ObstacleTask, "obstacles", ("oracle", "detector", "tracker"), ObstacleStriker,
          config={"ball_y_range_m": 0.12, "robot": WORLDS["obstacles"].robot, "calibration": "scene"}),
)
"""rl's levels, each declared once here: registering them (at import) makes every id, short name,
scripted striker and setting the commands use. A new level is a record here, its
:class:`~rl.env.tasks.Task` and its world (:mod:`sim.levels`)."""

for _level in LEVELS:
    register_level(_level)
