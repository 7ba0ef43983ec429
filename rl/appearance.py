"""Appearance randomisation at reset for detector mode: colours and the light.

A light-weight jitter that keeps the default look recognisable (the colour
stand-in detector still works); the datasets' full domain randomisation lives in
:mod:`sim` and :mod:`datagen`.
"""

from __future__ import annotations

import numpy as np

from sim import LightConfig, SceneConfig, World

__all__ = ["randomize_appearance"]


def _jitter_rgba(rgba: tuple[float, float, float, float], rng: np.random.Generator, scale: float) -> list[float]:
    rgb = np.clip(np.asarray(rgba[:3]) * rng.uniform(1.0 - scale, 1.0 + scale, 3), 0.0, 1.0)
    return [*map(float, rgb), float(rgba[3])]


def randomize_appearance(world: World, rng: np.random.Generator, scale: float = 0.1) -> LightConfig:
    """Jitter the table, ball and bucket colours by +-``scale`` and draw a light.

    Args:
        world: the world to recolour.
        rng: the env's generator.
        scale: relative colour jitter per channel.

    Returns:
        The :class:`~sim.LightConfig` to render the episode's frames with.
    """
    scene: SceneConfig = world.scene
    world.set_color("table", _jitter_rgba(scene.table.rgba, rng, scale))
    world.set_color("ball", _jitter_rgba(scene.ball.rgba, rng, scale))
    world.set_color("bucket", _jitter_rgba(scene.bucket.rgba, rng, scale))
    direction = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)), 1.0)
    return LightConfig(
        direction=direction,
        ambient=float(rng.uniform(0.5, 0.7)),
        diffuse=float(rng.uniform(0.25, 0.45)),
    )
