"""Tasks: what an episode asks of the robot (reset sampling, reward phases, roll-out, success).

A task is the policy-facing half of a level: it draws the level's scene (a
:class:`sim.levels.LevelScene`), owns the observation layout, pays the two-phase
reward of the paper's section 2.4, and after the first bat-ball contact simulates
the ball's roll-out to its end, reporting each checked state to the env's hooks
(recording, later the tracker). Reward and success always come from the simulator.

A new level is a new :class:`Task` subclass and one :func:`rl.register_task` line.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from armstrike import UserError
from rl.env.config import EnvConfig
from rl.env.observation import AIM_LAYOUT, OBSTACLE_LAYOUT, PAPER_LAYOUT, ObservationLayout
from rl.env.rewards import phase1_reward, phase2_reward
from sim import SceneConfig, World
from sim.levels import (
    LEVELS,
    AimScene,
    LevelScene,
    ObstacleScene,
    PaperScene,
    RollingScene,
    SceneDraw,
)

__all__ = ["TASKS", "AimTask", "ObstacleTask", "Outcome", "PaperTask", "RollingTask", "RolloutHook", "RolloutState", "Task", "task_class"]


@dataclass(frozen=True)
class RolloutState:
    """One checked state of the roll-out after contact (given to each hook).

    Attributes:
        t_s: seconds since the contact.
        check: index of this check (0, 1, ...; one every ``rollout.check_every`` physics steps).
        ball_xyz: ``(3,)`` ball centre, metres, world.
        ball_velocity_xyz: ``(3,)`` ball velocity, m/s.
    """

    t_s: float
    check: int
    ball_xyz: np.ndarray
    ball_velocity_xyz: np.ndarray


RolloutHook = Callable[[RolloutState], None]
"""Called inside ``step()`` for each checked roll-out state; the world is at that state."""


@dataclass(frozen=True)
class Outcome:
    """How the roll-out ended."""

    ball_final_xyz: np.ndarray
    """``(3,)`` where the ball was when the roll-out ended, metres."""
    success: bool
    """The ball ended inside the bucket, below the rim."""


class Task:
    """Strike the ball once so that it ends in the bucket (the paper's two-phase task).

    Args:
        config: the env config (reward weights, roll-out, reset ranges).
        scene: the simulated world's config.

    Subclasses set :attr:`name` and override :meth:`make_scene` (what a reset draws), and
    where they must, the layout, the rewards or the roll-out.
    """

    name: ClassVar[str] = "paper"
    """The level's name (``EnvConfig.task``)."""
    layout: ClassVar[ObservationLayout] = PAPER_LAYOUT
    """Where each quantity sits in this task's observation."""
    world: ClassVar[SceneConfig | None] = None
    """The level's world (table, ball, bucket, contacts); None: ``sim.SceneConfig()``."""
    fail_contacts: ClassVar[tuple[str, ...]] = ()
    """Bodies the arm must not touch: a touch ends the episode as a failure."""
    solid_distractors: ClassVar[bool] = False
    """Detector mode's distractors collide (False: visual only, the paper level's)."""
    rolls_at_reset: ClassVar[bool] = False
    """The ball may already roll at reset (the tracker then starts a track moving)."""

    def corridor(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Segments of the table plane that solid distractors keep clear of (none here)."""
        return []

    def __init__(self, config: EnvConfig, scene: SceneConfig) -> None:
        self.config, self.scene = config, scene
        self.level = self.make_scene(config)
        self.draw: SceneDraw | None = None

    def make_scene(self, config: EnvConfig) -> LevelScene:
        """The level's scene: what a reset may draw."""
        return PaperScene(ball_y_range_m=config.ball_y_range_m, bucket_jitter_m=config.bucket_jitter_m)

    @property
    def bucket_xyz(self) -> np.ndarray:
        """This episode's bucket centre at rim height, ``(3,)`` metres (the true one)."""
        assert self.draw is not None, "reset() first"
        return self.draw.bucket_rim_xyz

    def reset(self, world: World, rng: np.random.Generator, options: dict[str, Any] | None) -> SceneDraw:
        """Draw this episode's scene and stage it in ``world``."""
        self.draw = self.level.draw(rng, self.scene, options)
        self.level.stage(world, self.draw)
        return self.draw

    def own_slots(self, obs: np.ndarray) -> np.ndarray:
        """Write the task's own observation slots into ``obs`` (none here)."""
        return obs

    def ball_lost(self, world: World) -> bool:
        """Whether the ball is out of play before the strike (a failed end); never, for a ball
        that rests until it is struck."""
        return False

    def step_reward(self, tip_xyz: np.ndarray, ball_xyz: np.ndarray, step_m: float) -> float:
        """Phase 1 (before contact), every step."""
        return phase1_reward(tip_xyz, ball_xyz, self.bucket_xyz, step_m, self.config.reward)

    def final_reward(self, outcome: Outcome) -> float:
        """Phase 2 (after the roll-out), once."""
        return phase2_reward(outcome.ball_final_xyz, self.bucket_xyz, outcome.success, self.config.reward)

    def in_bucket_xy(self, p: np.ndarray, margin: float = 0.0) -> bool:
        """Whether ``p`` lies inside the bucket's inner walls, seen from above."""
        half = self.scene.bucket.inner_half_extent - margin
        b = self.bucket_xyz
        return bool(abs(p[0] - b[0]) < half and abs(p[1] - b[1]) < half)

    def roll_out(self, world: World, hooks: Sequence[RolloutHook] = ()) -> Outcome:
        """Phase 2: the arm holds still; simulate the ball until it rests, falls past or is caught."""
        ro, k = self.config.rollout, self.scene.bucket
        radius = self.scene.ball.radius
        on_table_z = self.scene.table.top_z + radius - 1e-3
        rim_z = float(self.bucket_xyz[2])
        fallen_z = rim_z - k.height + k.wall_thickness - ro.fallen_margin_m
        dt = self.scene.physics.time_step * ro.check_every
        n_checks = int(np.ceil(ro.max_time_s / self.scene.physics.time_step / ro.check_every))
        p = world.position("ball")
        for i in range(n_checks):
            world.step(ro.check_every)
            p = world.position("ball")
            if hooks:
                state = RolloutState((i + 1) * dt, i, p, world.velocity("ball"))
                for hook in hooks:
                    hook(state)
            if self.in_bucket_xy(p) and p[2] < rim_z - radius:
                if not ro.settle_in_bucket or float(np.linalg.norm(world.velocity("ball"))) < 0.02:
                    break
            if p[2] < fallen_z:
                break
            if p[2] > on_table_z and float(np.linalg.norm(world.velocity("ball"))) < ro.rest_speed_mps:
                break
        return Outcome(ball_final_xyz=p, success=self.in_bucket_xy(p) and p[2] < rim_z)


class PaperTask(Task):
    """The paper's level: ball at (0.8, U(-y, y), 0), bucket at (0.97, 0, -0.1) (section 3.1)."""

    name = "paper"


class AimTask(Task):
    """The ``aim`` level: the ball anywhere in the strike region, the bucket drawn per episode
    beyond the far edge and below it, two ball diameters wide (:class:`sim.levels.AimScene`).

    Too soft a strike drops the ball short of the bucket, too hard flies it over, and a few
    degrees off the line misses it; the bat-ball restitution is a golf ball's
    (:data:`sim.levels.BALL_BAT_RESTITUTION`) and an arm that touches the table fails the
    episode. The observation adds the ball's velocity (:data:`rl.env.observation.AIM_LAYOUT`).
    """

    name = "aim"
    layout = AIM_LAYOUT
    world = LEVELS["aim"].world
    fail_contacts = ("table",)
    solid_distractors = LEVELS["aim"].solid_distractors

    def corridor(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The strike's corridor: ball to bucket, and ball back 0.35 m towards the robot's base
        (the run-up and the wrist, which hangs at the bat's height)."""
        assert self.draw is not None, "reset() first"
        ball = self.draw.ball_xyz
        inward = -ball[:2] / max(float(np.linalg.norm(ball[:2])), 1e-9)
        back = np.array([*(ball[:2] + 0.35 * inward), ball[2]])
        return [(ball, self.draw.bucket_rim_xyz), (ball, back)]

    def make_scene(self, config: EnvConfig) -> LevelScene:
        """The level's ranges, with the env config's ball y half-range (and pinned x, if set)."""
        level = AimScene(ball_y_range_m=config.ball_y_range_m)
        if config.ball_x_m is not None:
            level = replace(level, ball_x_range_m=(config.ball_x_m, config.ball_x_m))
        return level


class RollingTask(AimTask):
    """The ``rolling`` level: ``aim`` with the ball already rolling at reset, at 0.05-0.3 m/s in
    a direction that keeps it in the camera's view for at least 1.5 s
    (:class:`sim.levels.RollingScene`); the arm must intercept it. A ball that leaves the
    table before the strike ends the episode as a failure. The observation is ``aim``'s, whose
    velocity slots now carry the rolling ball's velocity (the tracker's estimate through
    perception)."""

    name = "rolling"
    rolls_at_reset = True
    world = LEVELS["rolling"].world
    solid_distractors = LEVELS["rolling"].solid_distractors
    path_s: ClassVar[float] = 2.5
    """How far along its path (seconds at its reset speed) the ball's corridor reaches."""

    def corridor(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """``aim``'s corridor from the ball's start and from where it is after 0.5 s and 1 s, and
        the ball's path (solid distractors must not stand in it)."""
        assert self.draw is not None, "reset() first"
        draw, segments = self.draw, []
        for t in (0.0, 0.5, 1.0):
            ball = draw.ball_xyz + draw.ball_velocity_xyz * t
            inward = -ball[:2] / max(float(np.linalg.norm(ball[:2])), 1e-9)
            back = np.array([*(ball[:2] + 0.35 * inward), ball[2]])
            segments += [(ball, draw.bucket_rim_xyz), (ball, back)]
        return segments + [(draw.ball_xyz, draw.ball_xyz + draw.ball_velocity_xyz * self.path_s)]

    def make_scene(self, config: EnvConfig) -> LevelScene:
        """``aim``'s ranges with the rolling start (and pinned x, if set)."""
        aim = super().make_scene(config)
        assert isinstance(aim, AimScene)
        return RollingScene(ball_x_range_m=aim.ball_x_range_m, ball_y_range_m=aim.ball_y_range_m)

    def ball_lost(self, world: World) -> bool:
        """The ball fell off the table before the strike."""
        return float(world.position("ball")[2]) < self.scene.table.top_z


_OBSTACLES = LEVELS["obstacles"].world.obstacles
assert _OBSTACLES is not None


class ObstacleTask(AimTask):
    """The ``obstacles`` level: ``aim`` with one or two posts on the table
    (:class:`sim.levels.ObstacleScene`): one on the arm's way from its start (to the side) to
    the strike, one at times beside the ball's line to the bucket. An arm that touches a post
    fails the episode, as one that touches the table does. The observation adds the posts
    (:data:`rl.env.observation.OBSTACLE_LAYOUT`), the simulator's in oracle mode."""

    name = "obstacles"
    layout = OBSTACLE_LAYOUT
    world = LEVELS["obstacles"].world
    fail_contacts = ("table", *_OBSTACLES.names)
    solid_distractors = LEVELS["obstacles"].solid_distractors

    def make_scene(self, config: EnvConfig) -> LevelScene:
        """``aim``'s ranges with the posts (and pinned x, if set)."""
        aim = super().make_scene(config)
        assert isinstance(aim, AimScene)
        return ObstacleScene(ball_x_range_m=aim.ball_x_range_m, ball_y_range_m=aim.ball_y_range_m)

    def corridor(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """``aim``'s, and the arm's way from its start to the run-up (distractors keep clear)."""
        assert self.draw is not None, "reset() first"
        level = self.level
        assert isinstance(level, ObstacleScene)
        run_up = level.corridor(self.draw)[0][0]
        start = np.array([*self.scene.start_tip_xyz[:2], self.draw.ball_xyz[2]])
        posts = [(np.array([x, y, 0.0]), np.array([x, y, 0.0])) for x, y, _ in self.draw.obstacles]
        return [*super().corridor(), (start, np.array([*run_up, start[2]])), *posts]

    def own_slots(self, obs: np.ndarray) -> np.ndarray:
        """The posts standing: x, y, radius, top z (metres, world) in the order of their x,
        zeros for an empty slot (:meth:`~rl.env.observation.ObservationLayout.with_posts`)."""
        assert self.draw is not None, "reset() first"
        top = self.post_top_z
        return self.layout.with_posts(obs, [(x, y, _OBSTACLES.radii_m[k], top) for x, y, k in self.draw.obstacles])

    @property
    def post_top_z(self) -> float:
        """The posts' top, metres, world."""
        top = self.scene.post_top_z
        assert top is not None, "the obstacles level's world has posts"
        return top


TASKS: dict[str, type[Task]] = {"paper": PaperTask, "aim": AimTask, "rolling": RollingTask,
                                "obstacles": ObstacleTask}
"""Every task by its name (filled by :func:`rl.register_task`)."""


def task_class(name: str) -> type[Task]:
    """The task registered as ``name``.

    Raises:
        UserError: no such task (a run made with a task this session has not registered).
    """
    try:
        return TASKS[name]
    except KeyError:
        raise UserError(f"task {name!r} is not registered (known: {', '.join(sorted(TASKS))}): "
                        "import the module that calls rl.register_task for it") from None
