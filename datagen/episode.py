"""One strike episode in a live world: its draws, its physics frame by frame, its phases.

:func:`draw_episode` turns an episode's generator into an :class:`EpisodeSetup` (ball
radius, the level's scene, the strike, the looks), :class:`EpisodeWorld` keeps one live
PyBullet world per ball radius in a worker and stages a setup in it, and
:func:`run_episode` strikes and steps it at the control rate, calling back once per frame
(and once per physics step, for motion blur) until the episode ends. :class:`Geometry`
holds the phase and outcome rules. Nothing here writes files (:mod:`datagen.sequence` does).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from datagen.strike import ScriptedStrike, StrikeMix, StrikePlan, sample_strike
from kinematics import CameraConfig, PinholeCamera
from sim import LightConfig, SceneConfig, World
from sim.levels import LevelScene, SceneDraw
from sim.randomization import RandomizationConfig
from sim.robot import Robot, RobotConfig
from sim.sampling import sample_camera, sample_distractors, sample_light, sample_looks
from sim.stager import DISTRACTOR_SIZES_M, Appearance, DistractorSample, SceneStager

__all__ = ["OUTCOMES", "PHASES", "EpisodeEnd", "EpisodeSetup", "EpisodeWorld", "Geometry", "draw_episode",
           "run_episode"]

PHASES: tuple[str, ...] = ("resting", "rolling", "airborne", "in_bucket", "off_table", "hidden")
"""Phase labels of a frame (:meth:`Geometry.phase`; ``hidden`` is set from the mask)."""
OUTCOMES: tuple[str, ...] = ("bucket", "off_table", "table")
"""How an episode ends (:meth:`Geometry.outcome`)."""
ON_TABLE_TOLERANCE_M = 0.002
"""A ball whose centre is at most this far above ``top_z + radius`` touches the table."""
ROLLING_SPEED_MPS = 0.01
"""On the table, at least this fast: rolling; slower: resting."""
HIDDEN_FRACTION = 0.5
"""A ball in view with less than this visible fraction, mostly behind the arm, is hidden."""


@dataclass(frozen=True)
class Geometry:
    """The phase and outcome rules of one episode's table, bucket and ball.

    Rules, for the ball's centre ``(x, y, z)`` and speed ``s``:

    - *over the table*: ``x_min <= x <= x_max`` and ``|y| <= half_width``;
    - *in the bucket*: ``|x - bx| < inner_half_extent``, ``|y - by| < inner_half_extent``
      and ``z < rim_z`` (``bx, by``: the bucket's centre);
    - phase ``in_bucket`` if in the bucket; else ``resting`` / ``rolling`` if over the table
      with ``top_z < z <= top_z + radius + ON_TABLE_TOLERANCE_M`` (touching it), slower /
      not slower than ``ROLLING_SPEED_MPS``; else ``airborne`` if over the table above that,
      or not over the table with ``z >= rim_z`` (in flight between the edge and the bucket,
      or over its rim); else ``off_table`` (not over the table, not in the bucket, below the
      rim's height, or under the table top);
    - ``hidden`` (the ``phase`` field only; ``phase_physical`` keeps the rule above): the
      centre projects inside the image, the visible fraction is below ``HIDDEN_FRACTION``,
      and arm pixels cover at least half of the projected disc's pixels that are not ball;
    - outcome ``bucket`` if the last frame is in the bucket; ``table`` if it touches the
      table (at rest, or still rolling when the episode was cut); else ``off_table``.
    """

    scene: SceneConfig
    bucket_centre_xyz: np.ndarray
    ball_radius_m: float

    @property
    def rim_z(self) -> float:
        """Height of the bucket's rim, metres."""
        return self.scene.bucket.rim_z + float(self.bucket_centre_xyz[2] - self.scene.bucket.centre_xyz[2])

    @property
    def fallen_z(self) -> float:
        """A ball below this has fallen past the bucket's floor (the episode ends), metres."""
        k = self.scene.bucket
        return self.rim_z - k.height - 0.05

    def over_table(self, p: np.ndarray) -> bool:
        """Whether ``p`` (3,) lies over the table top, seen from above."""
        t = self.scene.table
        return bool(t.x_min <= p[0] <= t.x_max and abs(p[1]) <= t.half_width)

    def in_bucket(self, p: np.ndarray) -> bool:
        """Whether the centre ``p`` (3,) is inside the bucket's inner box, below the rim."""
        half, b = self.scene.bucket.inner_half_extent, self.bucket_centre_xyz
        return bool(abs(p[0] - b[0]) < half and abs(p[1] - b[1]) < half and p[2] < self.rim_z)

    def on_table(self, p: np.ndarray) -> bool:
        """Whether the ball touches the table top."""
        top = self.scene.table.top_z
        return self.over_table(p) and top < p[2] <= top + self.ball_radius_m + ON_TABLE_TOLERANCE_M

    def phase(self, p: np.ndarray, v: np.ndarray) -> str:
        """The physical phase of a ball at ``p`` (3,) metres moving at ``v`` (3,) m/s."""
        if self.in_bucket(p):
            return "in_bucket"
        if self.on_table(p):
            return "rolling" if float(np.linalg.norm(v)) >= ROLLING_SPEED_MPS else "resting"
        over = self.over_table(p)
        if (over and p[2] > self.scene.table.top_z) or (not over and p[2] >= self.rim_z):
            return "airborne"
        return "off_table"

    def outcome(self, p: np.ndarray) -> str:
        """The episode's outcome for the ball's last position ``p``."""
        if self.in_bucket(p):
            return "bucket"
        return "table" if self.on_table(p) else "off_table"


@dataclass(frozen=True)
class EpisodeSetup:
    """Everything drawn for one episode (in this order from its generator)."""

    ball_radius_m: float
    draw: SceneDraw
    strike: StrikePlan
    looks: dict[str, Appearance]
    light: LightConfig
    camera: CameraConfig
    distractors: tuple[DistractorSample, ...]

    def record(self) -> dict[str, Any]:
        """The looks drawn, JSON-ready (the episode line's ``randomization``)."""
        cam = self.camera
        return {
            "ball_radius_m": self.ball_radius_m,
            "appearance": {k: dataclasses.asdict(v) for k, v in self.looks.items()},
            "light": dataclasses.asdict(self.light),
            "camera": {"eye_xyz": list(cam.eye_xyz), "target_xyz": list(cam.target_xyz), "fov_deg": cam.fov_deg},
            "distractors": [dataclasses.asdict(d) for d in self.distractors],
        }


def ball_scene(scene: SceneConfig, radius_m: float) -> SceneConfig:
    """``scene`` with a ball of ``radius_m`` (the same mass and surface)."""
    return dataclasses.replace(scene, ball=dataclasses.replace(scene.ball, radius=float(radius_m)))


def corridor(draw: SceneDraw, plan: StrikePlan, start_tip_xyz: tuple[float, float, float]
             ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Segments of the table plane that distractors keep clear of: the ball to the bucket and
    along the strike (a wide one too), the run-up behind it, the wrist towards the base, and
    the arm's way from its start to the run-up (as :mod:`rl`'s ``AimTask.corridor``, widened
    to the drawn strike)."""
    ball = np.asarray(draw.ball_xyz, float)
    d = np.array([math.cos(plan.theta_rad), math.sin(plan.theta_rad), 0.0])
    inward = -ball[:2] / max(float(np.linalg.norm(ball[:2])), 1e-9)
    back = np.array([*(ball[:2] + 0.35 * inward), ball[2]])
    return [(ball, draw.bucket_rim_xyz), (ball, ball + 0.45 * d), (ball, ball - 0.2 * d), (ball, back),
            (np.asarray(start_tip_xyz, float), ball - 0.1 * d)]


def draw_episode(rng: np.random.Generator, cfg: RandomizationConfig, scene: SceneConfig, level: LevelScene,
                 mix: StrikeMix, base_camera: CameraConfig, distractor_sizes: dict[int, float]) -> EpisodeSetup:
    """Draw one episode: ball radius, the level's scene, the strike, looks, light, camera, distractors.

    Args:
        rng: the episode's generator (``default_rng(frame_seed(seed, episode))``).
        cfg: the look ranges (its ``ball_radii`` too).
        scene: the level's world.
        level: the level's scene (what a reset draws).
        mix: the strikes' kinds and ranges.
        base_camera: the nominal camera at the dataset's resolution (jittered once per episode).
        distractor_sizes: each distractor slot's size, metres.
    """
    radius = float(cfg.ball_radii[int(rng.integers(len(cfg.ball_radii)))])
    world_scene = ball_scene(scene, radius)
    draw = level.draw(rng, world_scene)
    plan = sample_strike(rng, mix, draw.ball_xyz, draw.bucket_centre_xyz, world_scene)
    looks = sample_looks(rng, cfg, world_scene)
    light = sample_light(rng, cfg)
    camera = sample_camera(rng, cfg, base_camera)
    distractors = sample_distractors(rng, cfg, world_scene, draw.ball_xyz, radius, distractor_sizes,
                                     keep_clear=corridor(draw, plan, scene.start_tip_xyz))
    return EpisodeSetup(radius, draw, plan, looks, light, camera, tuple(distractors))


class EpisodeWorld:
    """A live world per ball radius (built on first use), reset to the same state each episode.

    Args:
        scene: the level's world.
        cfg: the look ranges (distractor slots).
        robot: the robot's action scale, workspace and servo interpolation.
        solid_distractors: whether distractors collide (the ``aim`` level's do).
    """

    def __init__(self, scene: SceneConfig, cfg: RandomizationConfig, robot: RobotConfig,
                 solid_distractors: bool) -> None:
        self.scene, self.cfg, self.robot_config, self.solid = scene, cfg, robot, solid_distractors
        self._worlds: dict[float, tuple[World, Robot, SceneStager, int]] = {}
        slots = max(cfg.max_distractors, 1)
        self.sizes = {i: DISTRACTOR_SIZES_M[i % len(DISTRACTOR_SIZES_M)] for i in range(slots)}

    def stage(self, setup: EpisodeSetup, level: LevelScene) -> tuple[World, Robot]:
        """Reset the radius's world to its first state and stage ``setup`` in it (``level``
        places the ball and the bucket)."""
        r = setup.ball_radius_m
        if r not in self._worlds:
            world = World(ball_scene(self.scene, r))
            stager = SceneStager(world, None, distractor_slots=max(self.cfg.max_distractors, 1),
                                 solid_distractors=self.solid)
            self._worlds[r] = (world, Robot(world, self.robot_config), stager, world.save_state())
        world, robot, stager, state = self._worlds[r]
        world.restore_state(state)
        robot.reset()
        level.stage(world, setup.draw)
        stager.apply_looks(setup.looks, setup.distractors)
        return world, robot

    def close(self) -> None:
        """Disconnect every world."""
        for world, *_ in self._worlds.values():
            world.close()
        self._worlds.clear()


@dataclass(frozen=True)
class EpisodeEnd:
    """How an episode ended."""

    frames: int
    """Frames in the episode (t = 0 .. frames - 1)."""
    contact_t: int | None
    """First frame index after the first bat-ball contact (None: no contact)."""
    outcome: str
    """One of :data:`OUTCOMES`."""
    reason: str
    """Why it stopped: ``settled_in_bucket``, ``fell``, ``left_view``, ``rest``,
    ``cap_after_contact`` or ``cap_without_contact``."""
    ball_final_xyz: np.ndarray
    """``(3,)`` the ball's centre at the last frame, metres."""


def run_episode(world: World, robot: Robot, setup: EpisodeSetup, geometry: Geometry,
                on_frame: Callable[[int], None] | None = None,
                on_substep: Callable[[int], None] | None = None,
                max_after_contact_s: float = 4.0, max_without_contact_s: float = 4.0,
                rest_speed_mps: float = 0.005, settle_speed_mps: float = 0.02) -> EpisodeEnd:
    """Strike and simulate a staged episode, one frame per control step.

    Frame ``t`` is the state ``t`` control steps after the reset. Before contact each
    control step applies the scripted strike's action through the robot (which stops the
    arm at the first touch of the ball, as the env does; the control step's remaining
    physics steps then run with the arm holding); after it the arm holds and the physics
    runs on. It ends at the first frame after contact where the ball has settled in the
    bucket (slower than ``settle_speed_mps``), fell past the bucket's floor, left the
    camera's view, or rests on the table (slower than ``rest_speed_mps``); or
    ``max_after_contact_s`` after the contact; or ``max_without_contact_s`` after the
    reset with no contact.

    Args:
        world, robot: the staged world (:meth:`EpisodeWorld.stage`).
        setup: the episode's draws.
        geometry: its phase and outcome rules.
        on_frame: called with ``t`` at every frame, the world at that frame's state.
        on_substep: called with the physics step's index within the control step after
            every physics step (``substeps - 1`` is the frame's own state).
    """
    n, dt = world.scene.physics.substeps, world.scene.physics.control_dt_s
    cam = setup.camera
    pinhole = PinholeCamera(cam.K, cam.T_cam_world, cam.width, cam.height)
    strike = ScriptedStrike(setup.strike, setup.draw.ball_xyz, setup.ball_radius_m,
                            robot.config.action_scale_m, dt, world.scene.arm.bat, np.asarray(cam.eye_xyz))
    hook = on_substep if on_substep is not None else (lambda i: None)
    t, contact_t, reason = 0, None, ""
    if on_frame is not None:
        on_frame(0)
    while not reason:
        if contact_t is None:
            robot.set_action(strike.act(robot.target_xyz, robot.tip_xyz()))
            hit = robot.run_control_step("ball", after_step=hook)
            for i in range(robot.steps_run, n):
                world.step(1)
                hook(i)
            if hit:
                contact_t = t + 1
        else:
            for i in range(n):
                world.step(1)
                hook(i)
        t += 1
        if on_frame is not None:
            on_frame(t)
        p, v = world.position("ball"), world.velocity("ball")
        speed = float(np.linalg.norm(v))
        uv = pinhole.project(p)
        in_view = 0 <= uv[0] <= cam.width - 1 and 0 <= uv[1] <= cam.height - 1
        if contact_t is None:
            reason = "cap_without_contact" if t * dt >= max_without_contact_s - 1e-9 else ""
        elif geometry.in_bucket(p) and speed < settle_speed_mps:
            reason = "settled_in_bucket"
        elif p[2] < geometry.fallen_z:
            reason = "fell"
        elif not in_view:
            reason = "left_view"
        elif geometry.on_table(p) and speed < rest_speed_mps:
            reason = "rest"
        elif (t - contact_t) * dt >= max_after_contact_s - 1e-9:
            reason = "cap_after_contact"
    p = world.position("ball")
    outcome = geometry.outcome(p)
    if reason == "left_view" and outcome == "table":  # rolled out of sight: off the table as far as we know
        outcome = "off_table"
    return EpisodeEnd(frames=t + 1, contact_t=contact_t, outcome=outcome, reason=reason, ball_final_xyz=p)
