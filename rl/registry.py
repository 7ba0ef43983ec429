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

from dataclasses import replace
from typing import Any

from gymnasium.envs.registration import register, registry

from armstrike import UserError
from rl.env.config import EnvConfig
from rl.env.tasks import TASKS, Task
from rl.perception.config import PerceptionConfig, split_overrides

__all__ = ["ENTRY_POINT", "ENV_IDS", "LEVEL_NAMES", "env_config_for", "level_prefix", "perception_config_for",
           "register_task", "task_for"]

ENV_IDS: list[str] = []
LEVEL_NAMES: dict[str, str] = {}
"""Each level's short name (``aim``, as ``datagen`` and ``sim`` name it) and its ids' prefix
(``BucketStrikeAim``): what every ``--level`` of ``rl`` takes."""
"""Every registered env id (one to three per :func:`register_task` call)."""
ENTRY_POINT = "rl.vec.factory:make_registered"
"""What :func:`gymnasium.make` calls (with ``env_id`` and the caller's keyword arguments)."""
_SOURCES = {"Oracle": "oracle", "Detector": "detector", "Tracker": "tracker", "Pixels": "pixels"}
_REGISTERED: dict[str, tuple[type[Task], EnvConfig, PerceptionConfig]] = {}


def register_task(name: str, task: type[Task], tracker: bool = False, detector: bool = True,
                  pixels: bool = False, level: str | None = None, **config: Any) -> tuple[str, ...]:
    """Register ``task`` as ``{name}-Oracle-v0`` and ``{name}-Detector-v0`` (and, with
    ``tracker``, ``{name}-Tracker-v0``: the detector's frames through the 3-D ball tracker).

    Args:
        name: the ids' prefix, e.g. ``"BucketStrikeFar"``.
        task: the task class (its ``name`` goes into :data:`rl.env.tasks.TASKS`).
        tracker: also register the tracker id (for a layout with the ball's velocity slots).
        detector: register the detector id (False for a level whose ball moves before the
            strike: the detector alone gives no velocity, so only the tracker applies).
        pixels: also register the pixels id (``{name}-Pixels-v0``: the frame itself).
        level: the level's short name, which ``--level`` takes for ``name`` (:data:`LEVEL_NAMES`).
        config: :class:`EnvConfig` and :class:`~rl.perception.config.PerceptionConfig` fields for every
            id (e.g. ``ball_y_range_m=0.05``, ``calibration="scene"``).

    Returns:
        The ids.
    """
    if TASKS.get(task.name, task) is not task:
        raise ValueError(f"task name {task.name!r} is taken by {TASKS[task.name].__name__}: give "
                         f"{task.__name__} a `name` of its own")
    TASKS[task.name] = task
    if level is not None:
        if LEVEL_NAMES.get(level, name) != name:
            raise ValueError(f"level name {level!r} is taken by {LEVEL_NAMES[level]}")
        LEVEL_NAMES[level] = name
    env_fields, perception_fields = split_overrides(config, f"register_task({name!r})")
    ids = []
    for src, source in _SOURCES.items():
        if ((source == "tracker" and not tracker) or (source == "detector" and not detector)
                or (source == "pixels" and not pixels)):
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
