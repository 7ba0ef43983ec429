"""The perception factory: the one place that builds perception (and loads its detector).

:func:`wrappers_for` gives the vectorising step a run's perception as wrappers, as SB3's
``make_vec_env`` takes a ``wrapper_class``: one for each env (:func:`perceive`, or a
:class:`~rl.perception.wrappers.Sensor` where a vector env perceives a batch) and one for the
vector env of a chunk of sensed envs (:func:`perceive_vec`). Both build their
:class:`Perception` with :func:`make_perception`, which loads the detector that a
:class:`~rl.perception.detectors.DetectorSpec` names (:func:`~rl.perception.detectors.load_detector`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from functools import partial
from typing import Any

import gymnasium as gym
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from armstrike import UserError
from rl.env.observation import ObservationLayout
from rl.perception.config import JUMP_M, PerceptionConfig
from rl.perception.core import (
    DetectorSource,
    LastEstimateFilter,
    OracleSource,
    Perception,
    nominal_priors,
)
from rl.perception.detectors import DetectorSpec, load_detector, load_native_detector
from rl.perception.native import NativeReads
from rl.perception.pixels import PixelsObservation
from rl.perception.tracking import TrackerFilter, tracker_config_for
from rl.perception.wrappers import PerceivedEnv, PerceptionVecEnv, Sensor, passive
from sim import SceneConfig

__all__ = ["EnvWrapper", "VecWrapper", "make_perception", "perceive", "perceive_vec", "wrappers_for"]

EnvWrapper = Callable[[gym.Env], gym.Env]
"""Wraps one env (SB3's ``wrapper_class``)."""
VecWrapper = Callable[[DummyVecEnv], VecEnv]
"""Wraps a ``DummyVecEnv`` of sensed envs."""


def make_perception(config: PerceptionConfig, scene: SceneConfig, layout: ObservationLayout,
                    detector: DetectorSpec | None, n_envs: int = 1, image_size_px: int = 128,
                    rolling_start: bool = False) -> Perception:
    """The :class:`Perception` of ``config.source`` for ``n_envs`` envs.

    Args:
        config: ``source`` ("oracle": the simulator's state; "detector": the detector and a
            last-estimate filter per env; "tracker": the detector's frames through a
            :class:`~rl.perception.tracking.TrackerFilter` per env) and ``window_px``.
        scene: the level's world (the priors, the tracker's geometry, the stand-in's planes).
        layout: the task's observation layout.
        detector: the detector (None in oracle mode).
        n_envs: envs served.
        image_size_px: the acquisition frame's side, pixels (the env's ``image_size_px``).
        rolling_start: the level's ball rolls at reset (its task's ``rolls_at_reset``: the
            tracker starts without a rest prior).
    """
    priors = nominal_priors(scene)
    if config.source == "oracle":
        return Perception(OracleSource(), layout, priors, n_envs, noise=config.noise)
    if detector is None:
        raise UserError(f"source={config.source!r} needs a detector: a vision checkpoint folder or \"colour\"")
    native = (NativeReads(load_native_detector(detector, scene, image_size_px), config.native_ball_px,
                          config.native_bucket_px) if config.sensor_px else None)
    source = DetectorSource(load_detector(detector, scene, image_size_px), native)
    make_filter: Any = partial(LastEstimateFilter, jump_m=config.jump_gate_m)
    if config.source == "tracker":
        if config.jump_gate_m != JUMP_M:
            raise UserError(f"jump_gate_m={config.jump_gate_m:g} is detector mode's: tracker mode gates reads with "
                            "its filter's innovation test; leave it at its default")
        # the world's ball is the one the env uses (rl's looks never resize it; the looks' radii are
        # datagen's): the tracker is told its radius, as a rig knows its ball
        radius = scene.ball.radius
        tracker = replace(tracker_config_for(scene, (radius, radius)),
                          rolling_start=rolling_start)
        if detector.tracker_noise:  # fitted to the network (vision fit-tracker)
            tracker = replace(tracker, **detector.tracker_noise)
        make_filter = partial(TrackerFilter, tracker, window_px=config.window_px)
    top = scene.post_top_z if layout.obstacles is not None else None
    return Perception(source, layout, priors, n_envs, make_filter, post_top_z=top, noise=config.noise)


def _for(env: Any, config: PerceptionConfig, detector: DetectorSpec | None, n_envs: int = 1) -> Perception:
    """The perception of ``n_envs`` envs like ``env`` (a :class:`~rl.env.core.BucketStrikeEnv`)."""
    return make_perception(config, env.scene, env.task.layout, detector, n_envs, env.config.image_size_px,
                           env.task.rolls_at_reset)


def perceive(env: gym.Env, config: PerceptionConfig, detector: DetectorSpec | None) -> gym.Env:
    """``env`` in its perception, a batch of one (:class:`PerceivedEnv`); where perception is
    :func:`~rl.perception.wrappers.passive`, in its :class:`Sensor` only (the env's observation
    is the oracle's already)."""
    sensed = Sensor(env, config)
    if sensed.passive:
        return sensed
    return PerceivedEnv(sensed, _for(env.unwrapped, config, detector))


def _pixels(env: gym.Env, config: PerceptionConfig) -> gym.Env:
    """``env`` seen as the frame itself (:class:`PixelsObservation` over the oracle's sensor)."""
    return PixelsObservation(Sensor(env, replace(config, source="oracle")), config.pixels_px)


def perceive_vec(venv: DummyVecEnv, config: PerceptionConfig, detector: DetectorSpec | None) -> VecEnv:
    """A ``DummyVecEnv`` of sensed envs perceived in one batch per step (:class:`PerceptionVecEnv`)."""
    return PerceptionVecEnv(venv, _for(venv.envs[0].unwrapped, config, detector, venv.num_envs))


def wrappers_for(config: PerceptionConfig, detector: DetectorSpec | None,
                 batched: bool = False) -> tuple[EnvWrapper, VecWrapper | None]:
    """A run's perception as wrappers, for the vectorising step to apply.

    Args:
        config: the perception config (``source`` and its settings).
        detector: the detector (None in oracle mode).
        batched: detector and tracker modes: a vector env perceives its envs in one batch.

    Returns:
        The wrapper of each env (:func:`perceive`; batched: its :class:`Sensor`), and the
        wrapper of a ``DummyVecEnv`` of such envs (batched: :func:`perceive_vec`; else None).
    """
    if config.source == "pixels":  # the frame itself: the oracle's sensor, its vector swapped for the frame
        if config.noise.active or config.latency_frames:
            raise UserError("the pixels source shows the frame itself: estimate noise and latency do not apply")
        return partial(_pixels, config=config), None
    if batched and detector is not None and not passive(config):
        return partial(Sensor, config=config), partial(perceive_vec, config=config, detector=detector)
    return partial(perceive, config=config, detector=detector), None
