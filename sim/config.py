"""Configuration of the simulated world: table, ball, bucket and physics.

Coordinates follow the paper's section 3.1 (metres, robot base at the origin):
the ball centre starts at (0.8, 0, 0), so the table top lies one ball radius
below z = 0; the table's far edge lies between the ball and the bucket, and the
bucket, an open box centred at (0.97, 0, -0.1), has its rim below the table top.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kinematics import DEFAULT_ARM, ArmConfig, CameraConfig

__all__ = ["BallConfig", "BucketConfig", "ContactConfig", "MarkerConfig", "ObstacleConfig", "PhysicsConfig", "SceneConfig", "TableConfig"]

RGBA = tuple[float, float, float, float]


@dataclass(frozen=True)
class TableConfig:
    """The table the ball rolls on: a static box whose top face is the rolling plane."""

    top_z: float = -0.025
    """Height of the table top, metres (one default ball radius below z = 0)."""
    x_min: float = -0.20
    """Near edge (behind the robot base), metres."""
    x_max: float = 0.89
    """Far edge, between the ball (x = 0.8) and the bucket (x = 0.97), metres."""
    half_width: float = 0.40
    """Half extent along y, metres."""
    thickness: float = 0.04
    """Thickness of the table top, metres."""
    lateral_friction: float = 0.6
    """Coulomb friction coefficient of the table top."""
    restitution: float = 0.2
    """Coefficient of restitution of the table top."""
    rgba: RGBA = (0.55, 0.42, 0.30, 1.0)
    """Colour of the table top."""


@dataclass(frozen=True)
class ObstacleConfig:
    """Solid posts that may stand on the table (the ``obstacles`` level's): upright cylinders of
    one height, in ``slots`` places per episode, each of one of ``radii_m``.

    Bullet cannot resize a body, so the world holds one post per slot and radius, and parks the
    ones an episode does not use far under the table (:meth:`sim.world.World.place_obstacles`).
    """

    slots: int = 2
    """Posts an episode may place."""
    radii_m: tuple[float, ...] = (0.02, 0.03)
    """The posts' radii, metres."""
    height_m: float = 0.10
    """Their height above the table top, metres (the top 75 mm above the ball's centre)."""
    rgba: RGBA = (0.35, 0.35, 0.38, 1.0)
    """Colour."""

    def name(self, slot: int, size: int) -> str:
        """The world's body name of slot ``slot``'s post of radius ``radii_m[size]``."""
        return f"obstacle{slot}_{size}"

    @property
    def names(self) -> tuple[str, ...]:
        """Every post's body name."""
        return tuple(self.name(i, k) for i in range(self.slots) for k in range(len(self.radii_m)))


@dataclass(frozen=True)
class MarkerConfig:
    """Calibration markers painted on the table top: a dark disc on a white square each, flat,
    visual only (nothing collides with them), labelled "table" in masks, all in one body.

    The perception finds the discs in the frame and fits the camera to them
    (``vision.calibration``); it is told their world positions, :meth:`disc_centres_xyz`.
    """

    centres_xy: tuple[tuple[float, float], ...] = ()
    """Centre of each marker in the table plane, world, metres."""
    disc_radius_m: float = 0.015
    """Radius of each dark disc, metres."""
    square_half_m: float = 0.024
    """Half side of each white square, metres (the light ring around the disc)."""
    square_lift_m: float = 0.001
    """Height of the squares above the table top, metres (a hair: no z-fighting)."""
    disc_lift_m: float = 0.002
    """Height of the discs above the table top, metres (a hair above the squares)."""
    disc_rgba: RGBA = (0.05, 0.05, 0.05, 1.0)
    """Colour of the discs (dark)."""
    square_rgba: RGBA = (1.0, 1.0, 1.0, 1.0)
    """Colour of the squares (white)."""
    disc_segments: int = 32
    """Sides of the polygon each disc is drawn as (its centroid is the disc's centre)."""

    def disc_centres_xyz(self, table_top_z: float) -> np.ndarray:
        """The discs' centres ``(N, 3)``, world, metres, on a table whose top is at ``table_top_z``."""
        xy = np.asarray(self.centres_xy, dtype=float).reshape(-1, 2)
        return np.column_stack([xy, np.full(len(xy), table_top_z + self.disc_lift_m)])


@dataclass(frozen=True)
class BallConfig:
    """The ball the arm strikes."""

    radius: float = 0.025
    """Radius, metres."""
    mass: float = 0.046
    """Mass, kg (about a golf ball's)."""
    start_xy: tuple[float, float] = (0.8, 0.0)
    """Start position of the centre in the table plane, metres (paper 3.1)."""
    lateral_friction: float = 0.6
    """Coulomb friction coefficient."""
    rolling_friction: float = 1.0e-4
    """Bullet rolling friction coefficient (resists rolling)."""
    spinning_friction: float = 1.0e-4
    """Bullet spinning friction coefficient (resists spin about the contact normal)."""
    restitution: float = 0.4
    """Coefficient of restitution."""
    linear_damping: float = 0.0
    """Bullet linear damping (air drag stand-in)."""
    angular_damping: float = 0.0
    """Bullet angular damping."""
    rgba: RGBA = (0.95, 0.35, 0.10, 1.0)
    """Colour."""


@dataclass(frozen=True)
class BucketConfig:
    """The target: an open box (floor and four walls), static."""

    centre_xyz: tuple[float, float, float] = (0.97, 0.0, -0.1)
    """Centre of the box (half-way between floor and rim), world, metres (paper 3.1)."""
    inner_half_extent: float = 0.06
    """Half of the inner width, along x and y, metres."""
    height: float = 0.12
    """Outer height from the floor's underside to the rim, metres."""
    wall_thickness: float = 0.006
    """Wall and floor thickness, metres."""
    restitution: float = 0.1
    """Coefficient of restitution (a soft, catching bucket)."""
    lateral_friction: float = 0.8
    """Coulomb friction coefficient."""
    rgba: RGBA = (0.15, 0.35, 0.85, 1.0)
    """Colour."""

    @property
    def rim_z(self) -> float:
        """Height of the rim, metres."""
        return self.centre_xyz[2] + self.height / 2.0

    @property
    def floor_top_z(self) -> float:
        """Height of the inside of the floor, metres."""
        return self.centre_xyz[2] - self.height / 2.0 + self.wall_thickness

    @property
    def outer_half_extent(self) -> float:
        """Half of the outer width, metres."""
        return self.inner_half_extent + self.wall_thickness


@dataclass(frozen=True)
class PhysicsConfig:
    """Time stepping and solver settings."""

    time_step: float = 1.0 / 240.0
    """Physics time step, seconds."""
    substeps: int = 4
    """Physics steps per control step (``World.step``'s default; 4 x 1/240 s: 60 Hz control).
    The one statement of the control rate: the robot and the env read it from here. (Its name
    is kept so that dataset manifests, which record the scene, stay byte-identical.)"""
    gravity: float = -9.81
    """Gravity along z, m/s^2."""
    solver_iterations: int = 50
    """Bullet constraint solver iterations per step."""

    @property
    def control_dt_s(self) -> float:
        """Seconds per control step: ``substeps * time_step``."""
        return self.substeps * self.time_step


@dataclass(frozen=True)
class ContactConfig:
    """How the arm meets the rest of the world (the paper's level keeps the defaults)."""

    arm_restitution: float = 0.0
    """Coefficient of restitution of every arm link, the bat's included. Bullet multiplies
    the two bodies' coefficients, so the bat-ball one is this times ``ball.restitution``
    (the default 0: every strike perfectly inelastic, the ball leaves at the bat's speed)."""
    arm_table_collision: bool = False
    """Whether the arm can touch the table; False filters the pair out (the paper's level,
    where the bat swings above it)."""


@dataclass(frozen=True)
class SceneConfig:
    """Everything that builds one world."""

    arm: ArmConfig = DEFAULT_ARM
    """The arm (DH numbers, limits, bat) shared with :mod:`kinematics`."""
    table: TableConfig = field(default_factory=TableConfig)
    """The table."""
    ball: BallConfig = field(default_factory=BallConfig)
    """The ball."""
    bucket: BucketConfig = field(default_factory=BucketConfig)
    """The bucket."""
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    """Physics stepping."""
    camera: CameraConfig = field(default_factory=CameraConfig)
    """The top-down camera."""
    contacts: ContactConfig = field(default_factory=ContactConfig)
    """Arm restitution and arm-table collision."""
    start_tip_xyz: tuple[float, float, float] = (0.42, -0.08, 0.22)
    """Bat tip position at reset, world, metres (paper 3.1)."""
    markers: MarkerConfig | None = None
    """Calibration markers on the table top (the ``aim`` level's); None: none (the paper's)."""
    obstacles: ObstacleConfig | None = None
    """Posts that may stand on the table (the ``obstacles`` level's); None: none."""

    @property
    def ball_start_xyz(self) -> tuple[float, float, float]:
        """Ball centre at reset: on the table top, at ``ball.start_xy``."""
        x, y = self.ball.start_xy
        return (x, y, self.table.top_z + self.ball.radius)

    @property
    def post_top_z(self) -> float | None:
        """The obstacle posts' top, world z, metres (None: a world without posts)."""
        return None if self.obstacles is None else self.table.top_z + self.obstacles.height_m

    @property
    def marker_xyz_world(self) -> np.ndarray:
        """The calibration markers' disc centres ``(N, 3)``, world, metres (``(0, 3)``: none)."""
        if self.markers is None:
            return np.zeros((0, 3))
        return self.markers.disc_centres_xyz(self.table.top_z)
