"""Per-episode look randomisation of a live world, drawn as the datasets draw it.

:class:`LookRandomizer` joins the samplers of :mod:`sim.randomization` (ranges from a
preset or a config file) to a :class:`~sim.stager.SceneStager` that keeps the world's
physical ball: each :meth:`~LookRandomizer.draw` re-textures and recolours table, ball,
bucket, arm and floor, places the distractors, and returns the episode's light and
camera. Physics is untouched (distractors are visual only).
"""

from __future__ import annotations

import numpy as np

from kinematics import CameraConfig
from sim.camera import LightConfig
from sim.randomization import (
    RandomizationConfig,
    sample_camera,
    sample_distractors,
    sample_light,
    sample_looks,
)
from sim.stager import SceneStager
from sim.world import World

__all__ = ["LookRandomizer"]


class LookRandomizer:
    """Draw each episode's look in ``world`` from ``config``'s ranges.

    Args:
        world: the world to dress (its floor, distractor slots and textures are added
            once, here; take the world's state snapshot after this).
        config: the ranges, e.g. ``sim.randomization.preset("full")``.
    """

    def __init__(self, world: World, config: RandomizationConfig) -> None:
        self.world, self.config = world, config
        self.stager = SceneStager(world, None, distractor_slots=max(config.max_distractors, 1))

    def draw(self, rng: np.random.Generator, base_camera: CameraConfig,
             ball_xyz: np.ndarray) -> tuple[CameraConfig, LightConfig]:
        """Apply one draw (looks, light, camera, distractors, in that order) to the world.

        Args:
            rng: the episode's generator.
            base_camera: the nominal camera; its pose and FOV are jittered.
            ball_xyz: ``(3,)`` the ball's position, metres (distractors keep clear of it).

        Returns:
            The episode's camera and light.
        """
        rc, scene = self.config, self.world.scene
        looks = sample_looks(rng, rc, scene)
        light = sample_light(rng, rc)
        camera = sample_camera(rng, rc, base_camera)
        distractors = sample_distractors(rng, rc, scene, ball_xyz, scene.ball.radius, self.stager.sizes)
        self.stager.apply_looks(looks, tuple(distractors))
        return camera, light
