"""Each level's scene: what a reset may draw (ball, bucket, later obstacles and initial motion).

A level scene is a frozen config with two methods: :meth:`LevelScene.draw` turns a
generator (and reset options) into a :class:`SceneDraw`, and :meth:`LevelScene.stage`
puts it into a :class:`~sim.world.World`. It lives in :mod:`sim` so that
:mod:`datagen` can stage a level's scenes too; rewards, success and everything
policy-facing stay in :mod:`rl`'s tasks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.config import SceneConfig
from sim.world import World

__all__ = ["LevelScene", "PaperScene", "SceneDraw"]


@dataclass(frozen=True)
class SceneDraw:
    """One episode's scene.

    Attributes:
        ball_xyz: ``(3,)`` ball centre at reset, metres, world.
        ball_velocity_xyz: ``(3,)`` its initial velocity, m/s (zero: at rest).
        bucket_centre_xyz: ``(3,)`` the bucket box's centre, metres, world.
        bucket_rim_xyz: ``(3,)`` the bucket's centre at rim height (what the task aims at).
    """

    ball_xyz: np.ndarray
    bucket_centre_xyz: np.ndarray
    bucket_rim_xyz: np.ndarray
    ball_velocity_xyz: np.ndarray = field(default_factory=lambda: np.zeros(3))


class LevelScene:
    """Base of the level scenes: subclasses implement :meth:`draw`; :meth:`stage` places it."""

    def draw(self, rng: np.random.Generator, scene: SceneConfig,
             options: dict[str, Any] | None = None) -> SceneDraw:
        """Draw one episode's scene from ``rng`` (reset ``options`` may pin parts of it)."""
        raise NotImplementedError

    def stage(self, world: World, draw: SceneDraw) -> None:
        """Put the ball and the bucket where ``draw`` says (the arm is the robot's)."""
        world.reset_ball(draw.ball_xyz)
        if np.any(draw.ball_velocity_xyz):
            world.set_velocity("ball", draw.ball_velocity_xyz)
        world.set_base_pose("bucket", draw.bucket_centre_xyz)


@dataclass(frozen=True)
class PaperScene(LevelScene):
    """The paper's scene (section 3.1): the ball at (x0, U(-y, y), z0), the bucket at its
    nominal place, optionally jittered.

    Reset options: ``ball_y_range_m`` (y of U(-y, y)), ``ball_y_m`` (an exact start y),
    ``bucket_jitter_m`` (x in U(0, j) away from the table, y in U(-j, j)).
    """

    ball_y_range_m: float = 0.1
    """Half-width y of the ball's start, metres (the paper's Fig. 9 protocol)."""
    bucket_jitter_m: float = 0.0
    """Bucket centre jitter at reset: y in U(-j, j), x in U(0, j) (away from the table), metres."""

    def draw(self, rng: np.random.Generator, scene: SceneConfig,
             options: dict[str, Any] | None = None) -> SceneDraw:
        """The ball's y first, then (with jitter) the bucket's offset: a fixed order of draws."""
        opts = options or {}
        y_range = float(opts.get("ball_y_range_m", self.ball_y_range_m))
        ball_y = float(opts["ball_y_m"]) if "ball_y_m" in opts else float(rng.uniform(-y_range, y_range))
        x0, _ = scene.ball.start_xy
        ball = np.array([x0, ball_y, scene.ball_start_xyz[2]])
        jitter = float(opts.get("bucket_jitter_m", self.bucket_jitter_m))
        k = scene.bucket
        centre = np.asarray(k.centre_xyz, dtype=float)
        if jitter > 0.0:
            centre = centre + np.array([rng.uniform(0.0, jitter), rng.uniform(-jitter, jitter), 0.0])
        return SceneDraw(ball_xyz=ball, bucket_centre_xyz=centre,
                         bucket_rim_xyz=np.array([centre[0], centre[1], k.rim_z]))
