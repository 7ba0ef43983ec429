"""Stage a randomised scene in a long-lived :class:`~sim.world.World`.

Rebuilding a PyBullet world per frame is slow; instead one :class:`SceneStager`
per worker creates everything once (a ball per allowed radius, distractor
slots, a bank of procedural textures) and :meth:`SceneStager.apply` moves,
recolours and re-textures bodies to match a :class:`SceneSample`. Every
property a sample controls is set on every call, so a frame depends on its
sample only, never on the frames before it.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kinematics import CameraConfig
from sim.camera import Frame, LightConfig, render
from sim.world import World

__all__ = [
    "DISTRACTOR_SIZES_M",
    "TEXTURE_KINDS",
    "Appearance",
    "DistractorSample",
    "SceneSample",
    "SceneStager",
    "make_texture",
]

TEXTURE_KINDS: tuple[str, ...] = ("plain", "stripes", "checker", "noise")
"""Procedural texture kinds; "plain" is a white texture (colour only)."""
DISTRACTOR_SIZES_M: tuple[float, ...] = (0.010, 0.015, 0.035, 0.045)
"""Default half-size (box) or radius (sphere) of the distractor slots, metres, slot i taking
entry ``i % len``; they stay clear of the ball's radii (23-27 mm)."""
_PARK_Z = -50.0
_FLOOR_Z = -0.35
_FLOOR_CENTRE_X, _FLOOR_HALF = 0.8, 1.5
_FLOOR_UNDER_TABLE_M = 0.02
"""Height where unused bodies wait, far outside the camera's view."""


@dataclass(frozen=True)
class Appearance:
    """How one body looks: a grey-level texture tinted by a colour."""

    rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Tint, RGBA in [0, 1]."""
    texture: str = "plain"
    """One of :data:`TEXTURE_KINDS`."""
    variant: int = 0
    """Which texture of that kind in the bank (scale, orientation), 0-based."""


@dataclass(frozen=True)
class DistractorSample:
    """One distractor object (labelled background)."""

    shape: str = "box"
    """"box" or "sphere"."""
    slot: int = 0
    """Which pre-made body of that shape (slots differ in size)."""
    xyz_world: tuple[float, float, float] = (0.6, 0.2, 0.0)
    """Centre, metres."""
    rgba: tuple[float, float, float, float] = (0.2, 0.7, 0.2, 1.0)
    """Colour."""


@dataclass(frozen=True)
class SceneSample:
    """Everything that decides one rendered frame."""

    ball_xyz_world: tuple[float, float, float]
    """Ball centre, metres."""
    ball_radius: float
    """Ball radius, metres; must be one of the stager's radii."""
    bucket_xyz_world: tuple[float, float, float]
    """Bucket centre, metres."""
    q_rad: tuple[float, float, float, float]
    """Arm joint angles, radians."""
    camera: CameraConfig
    """Camera for this frame (jittered pose and FOV)."""
    light: LightConfig = field(default_factory=LightConfig)
    """Lighting for this frame."""
    table: Appearance = field(default_factory=Appearance)
    ball: Appearance = field(default_factory=Appearance)
    bucket: Appearance = field(default_factory=Appearance)
    arm: Appearance = field(default_factory=Appearance)
    floor: Appearance = field(default_factory=lambda: Appearance(rgba=(0.92, 0.92, 0.92, 1.0)))
    distractors: tuple[DistractorSample, ...] = ()
    obstacles: tuple[tuple[float, float, int], ...] = ()
    """Obstacle posts ``(x, y, size)`` for a world that has them (:meth:`World.place_obstacles`)."""


def make_texture(kind: str, variant: int, size: int = 64) -> np.ndarray:
    """A grey-level procedural texture ``(size, size, 3)`` uint8 in [110, 255].

    Deterministic in ``(kind, variant)``, so every worker builds the same bank.
    """
    if kind not in TEXTURE_KINDS:
        raise ValueError(f"unknown texture kind {kind!r}; use one of {TEXTURE_KINDS}")
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64) / size
    period = (4, 8, 12, 16)[variant % 4]
    if kind == "plain":
        g = np.ones_like(xx)
    elif kind == "stripes":
        angle = np.pi * (variant % 4) / 4.0
        t = xx * np.cos(angle) + yy * np.sin(angle)
        g = (np.floor(t * period * 2) % 2).astype(float)
    elif kind == "checker":
        g = ((np.floor(xx * period) + np.floor(yy * period)) % 2).astype(float)
    else:  # noise: smooth value noise, upsampled from a small seeded grid
        rng = np.random.default_rng(1000 + variant)
        coarse = rng.random((period, period))
        idx = np.minimum((np.arange(size) * period) // size, period - 1)
        g = coarse[np.ix_(idx, idx)]
    grey = (110 + 145 * g).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=-1)


def _floor_uv(x: float, y: float) -> tuple[float, float]:
    """Texture coordinates of PyBullet's box top face (a quarter of the texture each way),
    for the floor square centred on (``_FLOOR_CENTRE_X``, 0) with half side ``_FLOOR_HALF``."""
    u = (x - (_FLOOR_CENTRE_X - _FLOOR_HALF)) / (2 * _FLOOR_HALF)
    v = (y + _FLOOR_HALF) / (2 * _FLOOR_HALF)
    return 0.75 + 0.25 * u, 0.25 - 0.25 * v


def _add_floor(world: World) -> None:
    """The floor: the top face of a 3 m square at ``_FLOOR_Z``, less the part under the table.

    The table hides the floor beneath it from any camera above the table, so that part is
    left out: TinyRenderer pays for every pixel a triangle covers, hidden or not, and the
    full square was a good part of a frame's render time. With the box face's own texture
    coordinates the frames match the full square's, up to the odd pixel where a texel edge
    crosses a pixel centre (tested).
    """
    t, m = world.scene.table, _FLOOR_UNDER_TABLE_M
    X0, X1 = _FLOOR_CENTRE_X - _FLOOR_HALF, _FLOOR_CENTRE_X + _FLOOR_HALF
    Y0, Y1 = -_FLOOR_HALF, _FLOOR_HALF
    hx0, hx1, hy0, hy1 = t.x_min + m, t.x_max - m, -t.half_width + m, t.half_width - m  # the hole
    rects = [(hx1, Y0, X1, Y1), (X0, Y0, hx0, Y1),  # beyond the far edge (the bucket side), behind the base
             (hx0, Y0, hx1, hy0), (hx0, hy1, hx1, Y1)]  # beside the table
    world.add_visual_rectangles("floor", rects, _FLOOR_Z + 0.01, _floor_uv, (0.5, 0.5, 0.5, 1))


class SceneStager:
    """Owns the extra bodies and textures of randomised scenes in one world.

    Args:
        world: the world to stage in.
        ball_radii: the radii a sample may ask for, metres: the world's own ball is
            parked and replaced by one static sphere per radius (rendering only; the
            physics is not stepped). None keeps the world's physical ball, whose
            radius cannot change (:meth:`apply_looks` then serves a live episode).
        distractor_slots: how many distractor bodies of each shape to make.
        distractor_sizes: half-size (box) or radius (sphere) of each slot, metres; the
            defaults stay clear of the ball's radii (23-27 mm).
        texture_variants: textures per kind in the bank.
        solid_distractors: make the distractors collide (a level's live episodes, where
            the ball may roll into one); False: visual only.
    """

    def __init__(
        self,
        world: World,
        ball_radii: tuple[float, ...] | None,
        distractor_slots: int = 4,
        distractor_sizes: tuple[float, ...] = DISTRACTOR_SIZES_M,
        texture_variants: int = 4,
        solid_distractors: bool = False,
    ) -> None:
        self.world = world
        self.physical_ball = ball_radii is None
        self.ball_radii = (world.scene.ball.radius,) if ball_radii is None else tuple(map(float, ball_radii))
        self.distractor_slots = distractor_slots
        self.texture_variants = texture_variants
        park = (0.0, 0.0, _PARK_Z)
        # The floor under the table and the bucket: labelled background, randomised too.
        # The floor is visual only, and so are the distractors unless solid_distractors.
        _add_floor(world)
        if not self.physical_ball:
            world.set_base_pose("ball", park)
            for i, r in enumerate(self.ball_radii):
                world.add_sphere(f"ball_r{i}", r, park, (1, 1, 1, 1), "ball", collide=False)
        for i in range(distractor_slots):
            size = distractor_sizes[i % len(distractor_sizes)]
            world.add_box(f"distractor_box{i}", (size, size, size), park, (1, 1, 1, 1),
                          collide=solid_distractors)
            world.add_sphere(f"distractor_sphere{i}", size, park, (1, 1, 1, 1), collide=solid_distractors)
        self.sizes = {i: distractor_sizes[i % len(distractor_sizes)] for i in range(distractor_slots)}
        self.textures: dict[tuple[str, int], int] = {}
        self.applied: dict[str, tuple[str, int]] = {}
        """Each body's texture as last applied, by name: ``(kind, variant)`` of :func:`make_texture`
        (PyBullet does not report a shape's texture)."""
        with tempfile.TemporaryDirectory(prefix="armstrike_tex_") as tmp:
            import imageio.v3 as iio

            for kind in TEXTURE_KINDS:
                for v in range(1 if kind == "plain" else texture_variants):
                    path = Path(tmp) / f"{kind}_{v}.png"
                    iio.imwrite(path, make_texture(kind, v))
                    self.textures[(kind, v)] = world.load_texture(path)

    def ball_name(self, radius: float) -> str:
        """Name of the ball body with this radius."""
        if self.physical_ball:
            return "ball"
        i = int(np.argmin(np.abs(np.asarray(self.ball_radii) - radius)))
        if abs(self.ball_radii[i] - radius) > 1e-9:
            raise ValueError(f"ball radius {radius} is not one of {self.ball_radii}")
        return f"ball_r{i}"

    def _appear(self, name: str, look: Appearance) -> None:
        key = (look.texture, 0 if look.texture == "plain" else look.variant % self.texture_variants)
        self.world.set_appearance(name, look.rgba, self.textures[key])
        self.applied[name] = key

    def apply(self, sample: SceneSample) -> str:
        """Move, colour and texture every staged body as ``sample`` says.

        Returns:
            The name of the ball body in use.
        """
        w = self.world
        ball = self.ball_name(sample.ball_radius)
        if self.physical_ball:
            w.set_base_pose(ball, sample.ball_xyz_world)
        else:
            for i in range(len(self.ball_radii)):
                name = f"ball_r{i}"
                w.set_base_pose(name, sample.ball_xyz_world if name == ball else (0.0, 0.0, _PARK_Z))
        w.set_base_pose("bucket", sample.bucket_xyz_world)
        w.place_obstacles(sample.obstacles)
        w.reset_arm(np.asarray(sample.q_rad))
        looks = {"table": sample.table, "ball": sample.ball, "bucket": sample.bucket,
                 "arm": sample.arm, "floor": sample.floor}
        self.apply_looks(looks, sample.distractors, ball)
        return ball

    def apply_looks(self, looks: dict[str, Appearance], distractors: tuple[DistractorSample, ...] = (),
                    ball: str = "ball") -> None:
        """Texture and colour the bodies named in ``looks`` (the ball as ``"ball"``) and place
        the distractors; positions of the arm, ball and bucket are left as they are."""
        w = self.world
        for name, look in looks.items():
            self._appear(ball if name == "ball" else name, look)
        used = {(d.shape, d.slot): d for d in distractors}
        for i in range(self.distractor_slots):
            for shape in ("box", "sphere"):
                name = f"distractor_{shape}{i}"
                d = used.get((shape, i))
                w.set_base_pose(name, d.xyz_world if d else (0.0, 0.0, _PARK_Z - i - 1))
                if d:
                    w.set_appearance(name, d.rgba, self.textures[("plain", 0)])
                    self.applied[name] = ("plain", 0)

    def render(self, sample: SceneSample) -> Frame:
        """Apply ``sample`` and render it through its camera and light."""
        self.apply(sample)
        return render(self.world, sample.camera, sample.light)
