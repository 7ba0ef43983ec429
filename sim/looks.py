"""Per-episode look randomisation of a live world, drawn as the datasets draw it.

:class:`LookRandomizer` joins the samplers of :mod:`sim.sampling` (ranges from a
preset or a config file) to a :class:`~sim.stager.SceneStager` that keeps the world's
physical ball: each :meth:`~LookRandomizer.draw` re-textures and recolours table, ball,
bucket, arm and floor, places the distractors, and returns the episode's light and
camera. Physics is untouched unless the distractors are solid (a level asks for that; they
then keep clear of its strike corridor).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from kinematics import CameraConfig
from sim.camera import LightConfig
from sim.randomization import RandomizationConfig
from sim.sampling import sample_camera, sample_distractors, sample_light, sample_looks
from sim.stager import SceneStager
from sim.world import World

__all__ = ["LookRandomizer"]


class LookRandomizer:
    """Draw each episode's look in ``world`` from ``config``'s ranges.

    Args:
        world: the world to dress (its floor, distractor slots and textures are added
            once, here; take the world's state snapshot after this).
        config: the ranges, e.g. ``sim.randomization.preset("full")``.
        solid_distractors: the distractors collide with the ball and the arm (the ``aim``
            level's); False: visual only (the paper level's).
    """

    def __init__(self, world: World, config: RandomizationConfig, solid_distractors: bool = False) -> None:
        self.world, self.config = world, config
        self.stager = SceneStager(world, None, distractor_slots=max(config.max_distractors, 1),
                                  solid_distractors=solid_distractors)

    def draw(self, rng: np.random.Generator, base_camera: CameraConfig, ball_xyz: np.ndarray,
             keep_clear: Sequence[tuple[np.ndarray, np.ndarray]] = ()) -> tuple[CameraConfig, LightConfig]:
        """Apply one draw (looks, light, camera, distractors, in that order) to the world.

        Args:
            rng: the episode's generator.
            base_camera: the nominal camera; its pose and FOV are jittered.
            ball_xyz: ``(3,)`` the ball's position, metres (distractors keep clear of it).
            keep_clear: segments of the table plane the distractors keep clear of too
            (a level's strike corridor; :func:`sim.sampling.sample_distractors`).

        Returns:
            The episode's camera and light.
        """
        rc, scene = self.config, self.world.scene
        looks = sample_looks(rng, rc, scene)
        light = sample_light(rng, rc)
        camera = sample_camera(rng, rc, base_camera)
        distractors = sample_distractors(rng, rc, scene, ball_xyz, scene.ball.radius, self.stager.sizes,
                                         keep_clear)
        self.stager.apply_looks(looks, tuple(distractors))
        return camera, light
