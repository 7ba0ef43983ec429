"""Each level's scene: what a reset may draw (ball, bucket, later obstacles and initial motion).

A level scene is a frozen config with two methods: :meth:`LevelScene.draw` turns a
generator (and reset options) into a :class:`SceneDraw`, and :meth:`LevelScene.stage`
puts it into a :class:`~sim.world.World`. It lives in :mod:`sim` so that
:mod:`datagen` can stage a level's scenes too; rewards, success and everything
policy-facing stay in :mod:`rl`'s tasks.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from kinematics import CameraConfig
from sim.config import (
    BallConfig,
    BucketConfig,
    ContactConfig,
    MarkerConfig,
    ObstacleConfig,
    SceneConfig,
)
from sim.robot import RobotConfig
from sim.world import World

__all__ = ["AIM_MARKERS", "AIM_ROBOT", "AIM_SCENE", "BALL_BAT_RESTITUTION", "LEVELS", "OBSTACLE_SCENE", "AimScene",
           "Level", "LevelScene", "ObstacleScene", "PaperScene", "RollingScene", "SceneDraw", "bucket_range",
           "distance_to_segment", "range_scale", "rolling_spin"]


@dataclass(frozen=True)
class SceneDraw:
    """One episode's scene.

    Attributes:
        ball_xyz: ``(3,)`` ball centre at reset, metres, world.
        ball_velocity_xyz: ``(3,)`` its initial velocity, m/s (zero: at rest).
        bucket_centre_xyz: ``(3,)`` the bucket box's centre, metres, world.
        bucket_rim_xyz: ``(3,)`` the bucket's centre at rim height (what the task aims at).
        ball_spin_xyz: ``(3,)`` its initial angular velocity, rad/s (zero: no spin; a ball that
            rolls without slipping has :func:`rolling_spin` of its velocity).
        obstacles: the posts standing this episode, ``(x, y, size)`` each (``size`` an index
            into the world's ``ObstacleConfig.radii_m``); the others are parked.
    """

    ball_xyz: np.ndarray
    bucket_centre_xyz: np.ndarray
    bucket_rim_xyz: np.ndarray
    ball_velocity_xyz: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ball_spin_xyz: np.ndarray = field(default_factory=lambda: np.zeros(3))
    obstacles: tuple[tuple[float, float, int], ...] = ()


def rolling_spin(velocity_xyz: np.ndarray, radius_m: float) -> np.ndarray:
    """The angular velocity ``(3,)`` rad/s of a ball of ``radius_m`` that rolls on a level table
    at ``velocity_xyz`` without slipping (its contact point at rest): ``z x v / r``."""
    v = np.asarray(velocity_xyz, dtype=float)
    return np.array([-v[1], v[0], 0.0]) / float(radius_m)


def range_scale(options: dict[str, Any]) -> float:
    """The ``range_scale`` reset option (1: the level's full ranges).

    Raises:
        ValueError: outside (0, 1].
    """
    scale = float(options.get("range_scale", 1.0))
    if not 0.0 < scale <= 1.0:
        raise ValueError(f"range_scale {scale}: give a fraction in (0, 1]")
    return scale


class LevelScene:
    """Base of the level scenes: subclasses implement :meth:`draw`; :meth:`stage` places it."""

    def draw(self, rng: np.random.Generator, scene: SceneConfig,
             options: dict[str, Any] | None = None) -> SceneDraw:
        """Draw one episode's scene from ``rng`` (reset ``options`` may pin parts of it)."""
        raise NotImplementedError

    def stage(self, world: World, draw: SceneDraw) -> None:
        """Put the ball and the bucket where ``draw`` says (the arm is the robot's)."""
        world.reset_ball(draw.ball_xyz)
        if np.any(draw.ball_velocity_xyz) or np.any(draw.ball_spin_xyz):
            world.set_velocity("ball", draw.ball_velocity_xyz, draw.ball_spin_xyz)
        world.set_base_pose("bucket", draw.bucket_centre_xyz)
        if world.scene.obstacles is not None:
            world.place_obstacles(draw.obstacles)


@dataclass(frozen=True)
class PaperScene(LevelScene):
    """The paper's scene (section 3.1): the ball at (x0, U(-y, y), z0), the bucket at its
    nominal place, optionally jittered.

    Reset options: ``ball_y_range_m`` (y of U(-y, y)), ``ball_y_m`` (an exact start y),
    ``bucket_jitter_m`` (x in U(0, j) away from the table, y in U(-j, j)), ``range_scale``
    (both ranges times this fraction in (0, 1]: a training curriculum).
    """

    ball_y_range_m: float = 0.1
    """Half-width y of the ball's start, metres (the paper's Fig. 9 protocol)."""
    bucket_jitter_m: float = 0.0
    """Bucket centre jitter at reset: y in U(-j, j), x in U(0, j) (away from the table), metres."""

    def draw(self, rng: np.random.Generator, scene: SceneConfig,
             options: dict[str, Any] | None = None) -> SceneDraw:
        """The ball's y first, then (with jitter) the bucket's offset: a fixed order of draws."""
        opts = options or {}
        scale = range_scale(opts)
        y_range = float(opts.get("ball_y_range_m", self.ball_y_range_m)) * scale
        ball_y = float(opts["ball_y_m"]) if "ball_y_m" in opts else float(rng.uniform(-y_range, y_range))
        x0, _ = scene.ball.start_xy
        ball = np.array([x0, ball_y, scene.ball_start_xyz[2]])
        jitter = float(opts.get("bucket_jitter_m", self.bucket_jitter_m)) * scale
        k = scene.bucket
        centre = np.asarray(k.centre_xyz, dtype=float)
        if jitter > 0.0:
            centre = centre + np.array([rng.uniform(0.0, jitter), rng.uniform(-jitter, jitter), 0.0])
        return SceneDraw(ball_xyz=ball, bucket_centre_xyz=centre,
                         bucket_rim_xyz=np.array([centre[0], centre[1], k.rim_z]))


@dataclass(frozen=True)
class AimScene(LevelScene):
    """The ``aim`` level's scene: the ball anywhere in the strike region, the bucket drawn
    per episode beyond the table's far edge, its rim below the table top (the ball must fly).

    Every range is a closed interval drawn uniformly; the draws come in a fixed order
    (ball x, ball y, bucket x, bucket y). Reset options pin parts of it: ``ball_xy``,
    ``ball_x_m``, ``ball_y_m``, ``ball_y_range_m``, ``bucket_xy``; ``ball_velocity_xyz`` starts
    the ball rolling (m/s; the tracker's benchmark on a moving ball); ``range_scale`` in (0, 1]
    shrinks every range about its centre to that fraction of its width (a training curriculum).
    """

    ball_x_range_m: tuple[float, float] = (0.60, 0.82)
    """Range of the ball's start x, metres (the strike region, short of the far edge at 0.89)."""
    ball_y_range_m: float = 0.12
    """Half-range of the ball's start y, metres."""
    bucket_x_range_m: tuple[float, float] = (1.00, 1.10)
    """Range of the bucket centre's x, metres (its near inner wall 0.06-0.16 m past the edge)."""
    bucket_y_range_m: float = 0.25
    """Half-range of the bucket centre's y, metres."""

    def draw(self, rng: np.random.Generator, scene: SceneConfig,
             options: dict[str, Any] | None = None) -> SceneDraw:
        """Ball x, ball y, bucket x, bucket y: each drawn (so the stream stays aligned) unless pinned."""
        opts = options or {}
        scale = range_scale(opts)
        y_range = float(opts.get("ball_y_range_m", self.ball_y_range_m)) * scale

        def within(lo: float, hi: float) -> float:  # the full range's draw exactly when not scaled
            if scale < 1.0:
                centre, half = (lo + hi) / 2, (hi - lo) / 2 * scale
                lo, hi = centre - half, centre + half
            return float(rng.uniform(lo, hi))

        drawn = [within(*self.ball_x_range_m), float(rng.uniform(-y_range, y_range)),
                 within(*self.bucket_x_range_m), within(-self.bucket_y_range_m, self.bucket_y_range_m)]
        if "ball_xy" in opts:
            drawn[0], drawn[1] = map(float, opts["ball_xy"])
        if "ball_x_m" in opts:
            drawn[0] = float(opts["ball_x_m"])
        if "ball_y_m" in opts:
            drawn[1] = float(opts["ball_y_m"])
        if "bucket_xy" in opts:
            drawn[2], drawn[3] = map(float, opts["bucket_xy"])
        k = scene.bucket
        ball = np.array([drawn[0], drawn[1], scene.ball_start_xyz[2]])
        centre = np.array([drawn[2], drawn[3], k.centre_xyz[2]])
        velocity = np.asarray(opts.get("ball_velocity_xyz", (0.0, 0.0, 0.0)), dtype=float)
        return SceneDraw(ball_xyz=ball, bucket_centre_xyz=centre,
                         bucket_rim_xyz=np.array([centre[0], centre[1], k.rim_z]), ball_velocity_xyz=velocity)


@dataclass(frozen=True)
class RollingScene(AimScene):
    """The ``rolling`` level's scene: ``aim``'s, with the ball already rolling at reset.

    After ``aim``'s four draws come the ball's speed and heading; the ball rolls without
    slipping (:func:`rolling_spin`). A draw is kept only if the ball's straight path over the
    first ``keep_s`` seconds stays inside the rolling region (in the camera's view and in the
    arm's reach); otherwise all six are drawn again, in the same order, so a seed gives one
    scene. The table's rolling friction slows the ball by under 0.02 m/s per second (a test
    measures it), so the straight path is about the one it rolls. Reset options: as ``aim``'s,
    and ``ball_velocity_xyz`` pins the velocity (the region is then not checked).
    """

    speed_range_mps: tuple[float, float] = (0.05, 0.30)
    """Range of the ball's rolling speed at reset, m/s."""
    keep_s: float = 1.5
    """The ball stays in the rolling region (so on the table) for at least this long, seconds."""
    region_x_range_m: tuple[float, float] = (0.56, 0.87)
    """The rolling region's x range, metres (the camera sees the table over x 0.54-0.89)."""
    region_y_half_m: float = 0.24
    """The rolling region's half-width in y, metres."""
    max_draws: int = 1000
    """Draws before a scene is refused (a region no path fits)."""

    def draw(self, rng: np.random.Generator, scene: SceneConfig,
             options: dict[str, Any] | None = None) -> SceneDraw:
        """``aim``'s draw, then speed and heading until the path over ``keep_s`` stays in the region."""
        opts = options or {}
        pinned = "ball_velocity_xyz" in opts
        lo, hi = self.speed_range_mps
        for _ in range(self.max_draws):
            base = super().draw(rng, scene, opts)
            speed, heading = float(rng.uniform(lo, hi)), float(rng.uniform(-np.pi, np.pi))
            velocity = (base.ball_velocity_xyz if pinned else
                        np.array([speed * np.cos(heading), speed * np.sin(heading), 0.0]))
            end = base.ball_xyz + velocity * self.keep_s
            if pinned or self.in_region(end):
                return replace(base, ball_velocity_xyz=velocity,
                               ball_spin_xyz=rolling_spin(velocity, scene.ball.radius))
        raise ValueError(f"no rolling path of {self.keep_s} s fits the region in {self.max_draws} draws: "
                         "widen region_x_range_m / region_y_half_m or lower speed_range_mps")

    def in_region(self, xyz: np.ndarray) -> bool:
        """Whether the ball's centre ``xyz`` lies in the rolling region."""
        x0, x1 = self.region_x_range_m
        return bool(x0 <= xyz[0] <= x1 and abs(xyz[1]) <= self.region_y_half_m)


def distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance in the table plane from ``p`` to the segment ``a``-``b`` (``(2,)`` or more)."""
    p, a, b = (np.asarray(v, dtype=float)[:2] for v in (p, a, b))
    ab = b - a
    t = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


@dataclass(frozen=True)
class ObstacleScene(AimScene):
    """The ``obstacles`` level's scene: ``aim``'s, with one or two posts on the table.

    After ``aim``'s four draws: post A on the bat tip's straight path from the arm's start (the
    world's ``start_tip_xyz``) to the strike's run-up point (``standoff_m`` behind the ball on
    the bucket-to-ball line), so that the arm must go over or around it; with probability ``p_beside`` post B beside the
    ball's line to the bucket, its edge ``gap_range_m`` from the ball's, so that it narrows
    the angles that score without blocking the line itself. Each post keeps ``clearance_m``
    from the arm's strike corridor: the line from the run-up point through the ball, and the
    0.35 m from the ball and from the run-up point back towards the robot's base (the bat and
    the wrist, radial from the base, hang there at the ball's height). A draw that leaves no
    place for A is drawn again whole, in the same order, so a seed gives one scene. Posts
    stand in the camera's view (x >= ``view_x_min_m``) and on the table.
    """

    standoff_m: float = 0.10
    """The run-up point's distance behind the ball (the striker's standoff), metres."""
    path_range: tuple[float, float] = (0.45, 0.85)
    """Where on the start-to-run-up path post A stands, as fractions of the path."""
    p_beside: float = 0.7
    """Chance of post B."""
    along_range: tuple[float, float] = (0.5, 0.9)
    """Where along the ball's line post B stands, as fractions of the line's run to the table's far edge."""
    gap_range_m: tuple[float, float] = (0.003, 0.008)
    """Gap between post B's edge and the ball's edge, across the ball's line, metres."""
    clearance_m: float = 0.04
    """Gap every post keeps from the strike corridor, metres (the bat's barrel and a margin)."""
    view_x_min_m: float = 0.58
    """Posts stand at x >= this (the camera sees the table from x 0.54 m)."""
    max_draws: int = 1000
    """Draws before a scene is refused."""

    def draw(self, rng: np.random.Generator, scene: SceneConfig,
             options: dict[str, Any] | None = None) -> SceneDraw:
        """``aim``'s draw, then post A's place and size, then B's chance, place and size."""
        o = scene.obstacles
        if o is None:
            raise ValueError("the obstacles level needs a world with obstacle posts (SceneConfig.obstacles)")
        for _ in range(self.max_draws):
            base = super().draw(rng, scene, options)
            posts = self._posts(rng, scene, base)
            if posts is not None:
                return replace(base, obstacles=posts)
        raise ValueError(f"no place for the obstacle posts in {self.max_draws} draws: "
                         "narrow path_range or clearance_m")

    def corridor(self, draw: SceneDraw) -> list[tuple[np.ndarray, np.ndarray]]:
        """The strike corridor's segments in the table plane (every post keeps clear of them)."""
        ball, bucket = draw.ball_xyz[:2], draw.bucket_rim_xyz[:2]
        d = (bucket - ball) / max(float(np.linalg.norm(bucket - ball)), 1e-9)
        run_up = ball - d * self.standoff_m
        back = [p - 0.35 * p / max(float(np.linalg.norm(p)), 1e-9) for p in (ball, run_up)]
        return [(run_up, ball), (ball, back[0]), (run_up, back[1])]

    def _posts(self, rng: np.random.Generator, scene: SceneConfig,
               base: SceneDraw) -> tuple[tuple[float, float, int], ...] | None:
        o, t = scene.obstacles, scene.table
        assert o is not None
        corridor = self.corridor(base)
        ball, bucket = base.ball_xyz[:2], base.bucket_rim_xyz[:2]
        d = (bucket - ball) / max(float(np.linalg.norm(bucket - ball)), 1e-9)
        run_up = ball - d * self.standoff_m
        r_ball = scene.ball.radius
        size_a, f = int(rng.integers(len(o.radii_m))), float(rng.uniform(*self.path_range))
        beside, size_b = bool(rng.random() < self.p_beside), int(rng.integers(len(o.radii_m)))
        along, side, gap = float(rng.uniform(*self.along_range)), float(rng.choice([-1.0, 1.0])), float(rng.uniform(*self.gap_range_m))
        start = np.asarray(scene.start_tip_xyz[:2], dtype=float)  # where the world's arm starts
        a = start + f * (run_up - start)
        r_a = o.radii_m[size_a]
        if not self._clear(a, r_a, corridor, t) or np.linalg.norm(a - ball) < r_a + r_ball + 0.03:
            return None
        posts = [(float(a[0]), float(a[1]), size_a)]
        if beside and o.slots > 1:
            r_b = o.radii_m[size_b]
            edge_run = (t.x_max - r_b - ball[0]) / max(float(d[0]), 1e-3)  # the line's run on the table
            normal = np.array([-d[1], d[0]]) * side
            b = ball + d * along * edge_run + normal * (r_ball + gap + r_b)
            if (self._clear(b, r_b, corridor, t) and np.linalg.norm(b - a) > r_a + r_b + 0.03
                    and b[0] + r_b <= t.x_max):
                posts.append((float(b[0]), float(b[1]), size_b))
        return tuple(posts)

    def _clear(self, p: np.ndarray, r: float, corridor: list[tuple[np.ndarray, np.ndarray]], table: Any) -> bool:
        """A post of radius ``r`` at ``p``: in view, on the table, clear of the corridor."""
        on_table = p[0] >= self.view_x_min_m and p[0] + r <= table.x_max and abs(p[1]) + r <= table.half_width
        return on_table and all(distance_to_segment(p, u, w) >= r + self.clearance_m for u, w in corridor)


BALL_BAT_RESTITUTION = 0.89
"""Coefficient of restitution of the ball on the bat in the ``aim`` level. A golf ball (our
46 g ball) dropped on a hard surface rebounds with 0.89-0.91 (Titleist Pro V1x 0.893, Pro V1
0.907, NXT 0.913, drop-bounce tests published by bestball.biz); the 0.78-0.83 quoted for
club faces (the USGA limit is 0.822, plus 0.008 tolerance) is a figure for club-head speeds
of about 45 m/s, and a ball's COR rises as the impact speed falls. Our strikes launch the
ball at 0.5-2.5 m/s (``python -m rl scan``'s landing.csv), so the low-speed figure."""

AIM_MARKERS = MarkerConfig(centres_xy=(
    *((x, y) for x in (0.58, 0.65, 0.72, 0.79, 0.86) for y in (0.265, -0.265)),  # a row along each side
    (0.865, 0.18), (0.865, -0.18),  # at the far edge, beside the strike corridor
    (0.58, 0.19), (0.58, -0.19),  # at the near edge of the view, beside the ball's start region
))
"""The ``aim`` level's 14 calibration markers (30 mm dark discs on 48 mm white squares): where the
ball at reset (x 0.575-0.845, |y| <= 0.145 with its radius), the arm at reset (out of view) and
the bucket (beyond the far edge) never are; the camera sees the table over x 0.54-0.89, |y| <= 0.31."""

AIM_SCENE = SceneConfig(
    ball=BallConfig(restitution=BALL_BAT_RESTITUTION),
    bucket=BucketConfig(centre_xyz=(1.05, 0.0, -0.13), inner_half_extent=0.05, height=0.10),
    contacts=ContactConfig(arm_restitution=1.0, arm_table_collision=True),
    camera=CameraConfig(eye_xyz=(0.85, 0.0, 1.0), target_xyz=(0.85, 0.0, 0.0), fov_deg=34.0),
    markers=AIM_MARKERS,
)
"""The ``aim`` level's world: the ball's restitution is the ball-bat COR (the bat's is 1, and
Bullet multiplies the two; against the table it is 0.89 x 0.2, the bucket 0.89 x 0.1), the bucket's inner width is 0.10 m (two ball diameters), its rim
at z = -0.08 (55 mm below the table top), and the arm can hit the table. The camera looks
further out and wider (x 0.54-1.16 m, |y| <= 0.31 m at the table top) so that every bucket is in view. Calibration markers on the table (:data:`AIM_MARKERS`) let the
perception find each episode's camera."""


OBSTACLE_SCENE = replace(AIM_SCENE, obstacles=ObstacleConfig(), start_tip_xyz=(0.50, 0.25, 0.20))
"""The ``obstacles`` level's world: ``aim``'s with two slots of posts 0.10 m tall (radius 20 or
30 mm), and the arm starting to the side (tip at (0.50, 0.25, 0.20), just out of the camera's
view) so that its way to the strike crosses the table."""

AIM_ROBOT = RobotConfig(workspace_min_xyz=(0.35, -0.25, -0.03), interpolate=True)
"""The ``aim`` level's robot (rl's ``BucketStrikeAim`` ids, datagen's sequences): its tip may go
3 cm below z = 0, to strike the smaller balls at their centre; the servo loop interpolates."""


@dataclass(frozen=True)
class Level:
    """What a level is outside rl's task: its world, what a reset draws, its robot, and
    whether its distractors are solid (datagen stages it; rl's tasks and ids read it)."""

    world: SceneConfig
    scene: LevelScene
    robot: RobotConfig = field(default_factory=RobotConfig)
    solid_distractors: bool = False


LEVELS: dict[str, Level] = {
    "paper": Level(SceneConfig(), PaperScene()),
    "aim": Level(AIM_SCENE, AimScene(), AIM_ROBOT, solid_distractors=True),
    "rolling": Level(AIM_SCENE, RollingScene(), AIM_ROBOT, solid_distractors=True),
    "obstacles": Level(OBSTACLE_SCENE, ObstacleScene(), AIM_ROBOT, solid_distractors=True),
}
"""Each level by name, for what stages a level outside rl (datagen)."""


def bucket_range(level: LevelScene) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The ``(x range, y range)`` a level draws its bucket centre from, metres; None for a
    level whose bucket stays at (or jitters about) its nominal place."""
    if isinstance(level, AimScene):
        y = level.bucket_y_range_m
        return (tuple(level.bucket_x_range_m), (-y, y))  # type: ignore[return-value]
    return None
