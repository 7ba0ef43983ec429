"""The perception factory: the one place that loads a detector and builds perception.

A :class:`DetectorSpec` names a detector so that any process can rebuild it (a checkpoint
folder, ``"colour"`` for the stand-in, or a :class:`~vision.types.DetectorProtocol` object,
which must then pickle), with the metadata :func:`rl.spec.resolve_spec` read from it.
:func:`perceive` wraps one env, :func:`perceive_vec` a ``DummyVecEnv`` of sensed envs (each
a :class:`~rl.perception.wrappers.Sensor`); both build their :class:`Perception` with
:func:`make_perception`, which loads the detector with :func:`load_detector`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from armstrike import UserError
from rl.env.config import EnvConfig
from rl.env.observation import ObservationLayout
from rl.perception.colour_detector import COLOUR, ColourDetector
from rl.perception.core import (
    DetectorSource,
    LastEstimateFilter,
    OracleSource,
    Perception,
    nominal_priors,
)
from rl.perception.tracking import TrackerFilter, tracker_config_for
from rl.perception.wrappers import PerceptionVecEnv, PerceptionWrapper
from sim import SceneConfig
from sim.randomization import RandomizationConfig
from vision.types import DetectorProtocol

__all__ = ["DetectorSpec", "load_detector", "make_perception", "perceive", "perceive_vec"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DetectorSpec:
    """A detector, as any process can rebuild it.

    Attributes:
        detector: a vision checkpoint folder (or run folder), ``"colour"`` (the stand-in,
            :class:`~rl.perception.colour_detector.ColourDetector`), or a detector object
            (it must pickle for the pool and subproc vector envs).
        backend: the checkpoint's network runtime, "torch" or "onnxruntime".
        window: a lighter checkpoint that segments the tracker's windows, or None.
        device: torch device of the checkpoint ("auto" picks).
        tracker_noise: the tracker's noise fitted to the checkpoint (its ``tracker.json``),
            laid over the tracker's config in tracker mode; None: the defaults.
    """

    detector: str | Path | DetectorProtocol
    backend: str = "torch"
    window: str | Path | None = None
    device: str = "auto"
    tracker_noise: dict[str, float] | None = field(default=None, compare=False)

    @property
    def is_colour(self) -> bool:
        """Whether it names the colour stand-in."""
        return isinstance(self.detector, str | Path) and str(self.detector) == COLOUR

    @property
    def is_checkpoint(self) -> bool:
        """Whether it names a checkpoint folder."""
        return isinstance(self.detector, str | Path) and not self.is_colour

    def __str__(self) -> str:
        return str(self.detector) if isinstance(self.detector, str | Path) else type(self.detector).__name__


def load_detector(spec: DetectorSpec, scene: SceneConfig | None = None, image_size_px: int = 128
                  ) -> DetectorProtocol:
    """The detector ``spec`` names: the object itself, the colour stand-in for ``scene``'s
    camera and planes, or the checkpoint (``vision.Detector.load``).

    Args:
        spec: the detector.
        scene: the world (the stand-in's default camera, ball plane and rim plane).
        image_size_px: frame size (the stand-in's default camera).

    Raises:
        UserError: the checkpoint cannot be read.
    """
    if not isinstance(spec.detector, str | Path):
        return spec.detector
    if spec.is_colour:
        scene = scene if scene is not None else SceneConfig()
        cam = replace(scene.camera, width=image_size_px, height=image_size_px)
        log.info("detector: the built-in colour-threshold stand-in (not the ResNet18-UNet)")
        return ColourDetector(cam.K, cam.T_cam_world, scene.ball_start_xyz[2], scene.bucket.rim_z)
    from vision import Detector  # torch

    try:
        return Detector.load(spec.detector, device=spec.device, backend=spec.backend, window=spec.window)
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        raise UserError(f"cannot load detector checkpoint {spec.detector}: {exc}") from exc


def make_perception(config: EnvConfig, scene: SceneConfig, layout: ObservationLayout, detector: DetectorSpec | None,
                    looks: RandomizationConfig | None, n_envs: int = 1) -> Perception:
    """The :class:`Perception` of ``config.source`` for ``n_envs`` envs.

    Args:
        config: ``source`` ("oracle": the simulator's state; "detector": the detector and a
            last-estimate filter per env; "tracker": the detector's frames through a
            :class:`~rl.perception.tracking.TrackerFilter` per env) and ``window_px``.
        scene: the level's world (the priors, the tracker's geometry, the stand-in's planes).
        layout: the task's observation layout.
        detector: the detector (None in oracle mode).
        looks: the look ranges (the tracker's ball radii), or None.
        n_envs: envs served.
    """
    priors = nominal_priors(scene)
    if config.source == "oracle":
        return Perception(OracleSource(), layout, priors, n_envs)
    if detector is None:
        raise UserError(f"source={config.source!r} needs a detector: a vision checkpoint folder or \"colour\"")
    source = DetectorSource(load_detector(detector, scene, config.image_size_px))
    make_filter: Any = LastEstimateFilter
    if config.source == "tracker":
        radii = tuple(looks.ball_radii or ()) if looks is not None else ()
        tracker = tracker_config_for(scene, (min(radii), max(radii)) if radii else None)
        if detector.tracker_noise:  # fitted to the network (vision fit-tracker)
            tracker = replace(tracker, **detector.tracker_noise)
        make_filter = partial(TrackerFilter, tracker, window_px=config.window_px)
    return Perception(source, layout, priors, n_envs, make_filter)


def perceive(env: gym.Env, config: EnvConfig, detector: DetectorSpec | None,
             looks: RandomizationConfig | None) -> gym.Env:
    """``env`` wrapped in its perception (:class:`PerceptionWrapper`); in oracle mode without
    estimate noise or latency, ``env`` itself (its observation is the oracle's already)."""
    if config.source == "oracle" and not config.noise.active and not config.latency_frames:
        return env
    base = env.unwrapped
    perception = make_perception(config, base.scene, base.task.layout, detector, looks)  # type: ignore[attr-defined]
    return PerceptionWrapper(env, config, perception)


def perceive_vec(venv: DummyVecEnv, config: EnvConfig, detector: DetectorSpec | None,
                 looks: RandomizationConfig | None) -> VecEnv:
    """A ``DummyVecEnv`` of sensed envs perceived in one batch per step (:class:`PerceptionVecEnv`).

    Raises:
        UserError: estimate noise (drawn per env: perceive each env, ``vec="subproc"``).
    """
    if config.noise.active:
        raise UserError("estimate noise is drawn per env: use oracle mode or vec='subproc' (one perception per env)")
    base = venv.envs[0].unwrapped
    perception = make_perception(config, base.scene, base.task.layout, detector, looks,  # type: ignore[attr-defined]
                                 venv.num_envs)
    return PerceptionVecEnv(venv, perception)
