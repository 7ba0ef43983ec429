"""One place resolves a run's spec: env config, perception config, task, looks and the detector.

:func:`resolve_spec` turns what a user gives (an env id or an :class:`EnvConfig` and a
:class:`~rl.perception.config.PerceptionConfig`, field overrides of either, a detector as a
checkpoint folder, ``"colour"`` or an object) into a frozen,
picklable :class:`RunSpec`. It alone reads a checkpoint's metadata (``detector.json``: the
training set's look randomisation; ``tracker.json``: the tracker's fitted noise) and resolves
the looks (:func:`resolve_looks`), and names the networks' ``"auto"`` runtimes
(:func:`resolve_runtimes`, measured once here, in the process that builds the envs, so that every
worker runs the same); everything after it only builds from the spec
(:mod:`rl.vec.factory`: env thunks and vector envs; :mod:`rl.perception.factory`: perception).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from armstrike import UserError
from rl.env.config import EnvConfig
from rl.env.tasks import Task, task_class
from rl.perception.colour_detector import COLOUR, ColourDetector
from rl.perception.config import PerceptionConfig, split_overrides
from rl.perception.detectors import DetectorSpec, resolve_backends
from rl.perception.pixels import pixels_space
from rl.registry import ENV_IDS, env_config_for, perception_config_for, task_for
from sim import SceneConfig
from sim.randomization import RandomizationConfig, load_randomization, randomization_from_dict
from vision.tracking.noise import read_tracker_noise
from vision.types import DetectorProtocol

__all__ = ["DetectorArg", "RunSpec", "resolve_looks", "resolve_runtimes", "resolve_spec"]

log = logging.getLogger(__name__)

DetectorArg = str | Path | DetectorProtocol | DetectorSpec | None
"""A detector as users give it: a vision checkpoint folder, ``"colour"``, an object, a spec, or None."""


@dataclass(frozen=True)
class RunSpec:
    """Everything needed to build a run's envs, resolved.

    Attributes:
        name: the env id (or ``"source=..."`` for a bare config), for messages.
        config: the env config, overrides applied.
        perception: how the env is perceived (the source and its settings), overrides applied.
        task: the task class.
        looks: the look ranges drawn at each reset (detector and tracker modes; None in
            oracle mode: the nominal look).
        looks_from: where the looks came from, in words (None in oracle mode).
        detector: the detector (None in oracle mode).
    """

    name: str
    config: EnvConfig
    perception: PerceptionConfig
    task: type[Task]
    looks: RandomizationConfig | None = None
    looks_from: str | None = None
    detector: DetectorSpec | None = None

    @property
    def scene(self) -> SceneConfig:
        """The level's world."""
        return self.task.world or SceneConfig()

    @property
    def observation_space(self) -> Any:
        """What the policy observes: the task's vector, or (the pixels source) the frame and the
        arm's slots."""
        if self.perception.source == "pixels":
            return pixels_space(self.task.layout, self.perception.pixels_px)
        return self.task.layout.space()


def _opened(spec: DetectorSpec) -> DetectorSpec:
    """``spec`` with each checkpoint it names opened, once (:class:`vision.checkpoint.Checkpoint`:
    its ``detector.json`` read and checked; the processes it is sent to read nothing again but
    the weights they load); a stand-in or an object as it is (its native checkpoint opened)."""
    missing = {"detector": ("detector checkpoint", "train one with `python -m vision train` or pass --detector "
                            f"{COLOUR}"),
               "window": ("window detector checkpoint",
                          "train one with `python -m vision train --encoder-depth 3 --crop 32`"),
               "native": ("native detector checkpoint", "train one at the sensor's resolution")}
    roles = [r for r in missing if getattr(spec, r) is not None and (r == "native" or spec.is_checkpoint)]
    if not roles:
        return spec
    for role in roles:
        if not Path(getattr(spec, role)).exists():
            what, fix = missing[role]
            raise UserError(f"{what} {getattr(spec, role)} does not exist: {fix}")
    from vision.checkpoint import Checkpoint  # torch

    return replace(spec, **{role: Checkpoint.open(getattr(spec, role)) for role in roles})


def _metadata(spec: DetectorSpec) -> tuple[dict[str, Any] | None, dict[str, float] | None, tuple[str, ...]]:
    """A detector's recorded training-set randomisation, fitted tracker noise and classes
    (an opened checkpoint's ``detector.json`` list; the stand-in's or an object's ``class_names``,
    if it has them)."""
    if spec.is_colour:
        if spec.window is not None:
            raise UserError(f"--window-detector {spec.window}: the colour stand-in has no network to replace; "
                            "give a checkpoint as the detector")
        return ColourDetector.randomization, None, ColourDetector.class_names
    if not spec.is_checkpoint:
        return (getattr(spec.detector, "randomization", None), getattr(spec.detector, "tracker_noise", None),
                tuple(getattr(spec.detector, "class_names", ())))
    checkpoint = spec.detector
    config = checkpoint.config  # type: ignore[union-attr]
    classes = tuple(str(c.get("name")) for c in config.get("classes", []) if isinstance(c, dict))
    return config.get("randomization"), read_tracker_noise(checkpoint.folder), classes  # type: ignore[union-attr]


def _check_posts(name: str, spec: DetectorSpec, classes: tuple[str, ...]) -> None:
    """A level with obstacle slots needs a detector that segments the posts."""
    if "obstacle" in classes:
        return
    what = f"detector {spec.detector} has the classes {classes or '(none listed)'}, without 'obstacle'"
    raise UserError(f"{name}: {what}: the obstacles level needs a detector trained on its frames "
                    "(python -m datagen render --level obstacles, then python -m vision train)")


def _check_native(spec: DetectorSpec, config: PerceptionConfig) -> None:
    """The native reads' checkpoint (opened: :func:`_opened`) sees the sensor's resolution."""
    if spec.native is None:
        if config.sensor_px and spec.is_checkpoint:
            raise UserError(f"sensor_px={config.sensor_px} needs native_detector= (--native-detector): a checkpoint trained at "
                            f"{config.sensor_px} px (python -m datagen render --resolution {config.sensor_px}, "
                            "then python -m vision train --encoder-depth 3 --crop 64)")
        return
    path = spec.native
    if not config.sensor_px:
        raise UserError(f"native_detector={path} reads at the sensor's native resolution: give sensor_px= "
                        "(--sensor-px) too")
    cam = path.config["camera"]  # type: ignore[union-attr]
    if (int(cam["width"]), int(cam["height"])) != (config.sensor_px, config.sensor_px):
        raise UserError(f"native detector {path} was trained on {cam['width']}x{cam['height']} px frames, "
                        f"the sensor has {config.sensor_px} px: pass --sensor-px {cam['width']} or retrain")


def resolve_looks(appearance: str | None, randomization: dict[str, Any] | None,
                  warn: bool = True) -> tuple[RandomizationConfig, str]:
    """The look randomisation of detector and tracker modes, and a word on where it came from.

    Args:
        appearance: a preset name (``none``, ``light``, ``full``) or a JSON config file;
            None: the detector's own training-set config.
        randomization: what the detector records of its training set (``detector.json``'s
            ``{"preset": NAME, "config": {...}}``; the stand-in's preset), or None.
        warn: warn when the detector records nothing (``full`` is used then).

    Raises:
        UserError: the recorded config does not fit this sim.
    """
    if appearance is not None:
        return load_randomization(appearance), str(appearance)
    own = randomization
    if isinstance(own, dict) and isinstance(own.get("config"), dict):
        try:
            return randomization_from_dict(own["config"]), f"the detector's training set ({own.get('preset', '?')})"
        except (ValueError, UserError) as exc:
            raise UserError(f"the detector's randomisation config does not fit this sim ({exc}): "
                            "pass --looks PRESET") from exc
    if isinstance(own, dict) and own.get("preset"):
        return load_randomization(own["preset"]), str(own["preset"])
    if warn:
        log.warning("the detector's checkpoint does not record its training set's randomisation: "
                    "using the 'full' preset (pass --looks to choose)")
    return load_randomization("full"), "full"


def resolve_spec(env: str | EnvConfig, detector: DetectorArg = None, *, perception: PerceptionConfig | None = None,
                 task: type[Task] | None = None, looks: RandomizationConfig | None = None, device: str = "auto",
                 **overrides: Any) -> RunSpec:
    """Resolve a run's spec.

    Args:
        env: a registered id (:data:`rl.ENV_IDS`) or an :class:`EnvConfig`.
        detector: detector and tracker modes: a vision checkpoint folder, ``"colour"``, an
            object with ``detect_batch`` (it must pickle for the pool and subproc vector envs)
            or a :class:`DetectorSpec`; ignored in oracle mode.
        perception: the perception config; None: the id's (an :class:`EnvConfig`: the oracle's).
        task: the task class; None: the id's, or ``TASKS[config.task]``.
        looks: the look ranges; None: from ``appearance``, else the detector's own.
        device: the checkpoint's torch device.
        overrides: :class:`EnvConfig` and :class:`~rl.perception.config.PerceptionConfig` fields (e.g.
            ``ball_y_range_m=0.05``, ``appearance="full"``, ``sensor_px=512``).

    Raises:
        UserError: an unknown id or field, a perceiving env without a detector, a checkpoint
            that is missing or whose metadata does not fit.
    """
    if isinstance(env, str):
        if env not in ENV_IDS:
            raise UserError(f"env {env} is not registered: use one of {', '.join(ENV_IDS)}")
        name, config, task = env, env_config_for(env), task or task_for(env)
        perception = perception or perception_config_for(env)
    else:
        perception = perception or PerceptionConfig()
        name, config, task = f"task={env.task!r}, source={perception.source!r}", env, task or task_class(env.task)
    env_fields, perception_fields = split_overrides(overrides, name)
    config, perception = replace(config, **env_fields), replace(perception, **perception_fields)
    if not perception.perceives:  # (given looks: the perceiving modes' scene, seen by the oracle)
        return RunSpec(name, config, perception, task, looks, "given" if looks is not None else None)
    if detector is None:
        raise UserError(f"{name} needs detector= (--detector on the command line): a vision checkpoint folder "
                        f"or \"{COLOUR}\"")
    spec = (detector if isinstance(detector, DetectorSpec) else
            DetectorSpec(detector, perception.detector_backend, perception.window_detector, device,
                         native=perception.native_detector, native_backend=perception.detector_backend))
    spec = _opened(spec)
    _check_native(spec, perception)
    randomization, noise, classes = _metadata(spec)
    if task.layout.obstacles is not None:
        _check_posts(name, spec, classes)
    spec = replace(spec, tracker_noise=noise)
    looks_from = None
    if looks is None:
        looks, looks_from = resolve_looks(config.appearance, randomization)
    return resolve_runtimes(RunSpec(name, config, perception, task, looks, looks_from or "given", spec))


def resolve_runtimes(spec: RunSpec) -> RunSpec:
    """``spec`` with its networks' ``"auto"`` runtimes measured and named
    (:func:`rl.perception.detectors.resolve_backends`: once per CPU and checkpoint, cached), for
    what the envs of its mode run most. :func:`resolve_spec` calls it last, so that the envs'
    builders (:func:`rl.vec.factory.make_vec_env`, ``make_env``) get named runtimes and every
    worker runs the same; a spec without "auto" is returned as it is."""
    det = spec.detector
    if det is None or "auto" not in (det.backend, det.native_backend if det.native is not None else None):
        return spec
    p = spec.perception
    return replace(spec, detector=resolve_backends(det, p.source, p.window_px, p.sensor_px, p.native_window_px))
