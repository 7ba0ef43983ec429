"""Scene randomisation: the ranges and the named presets (:mod:`sim.sampling` draws from them).

The one look randomiser of the project. :mod:`datagen` picks a preset (or a config
file) and adds the ball's and the arm's placement to write datasets; :mod:`rl`'s
detector mode draws each episode's look the same way, by default with the config of
the detector's own training set (stored in its checkpoint). Every sampler draws
from an explicit ``numpy.random.Generator`` in a fixed order.

Presets (:data:`PRESETS`): ``full`` (the default), ``light`` (fewer textures, no
random colours or shadows, at most one distractor) and ``none`` (the nominal scene:
fixed colours, light and camera; what the colour-threshold stand-in detector needs).
:func:`load_randomization` takes a preset name or a JSON file of field overrides;
:func:`randomization_from_dict` reads back ``dataclasses.asdict`` of a config (as
stored in dataset manifests and detector checkpoints).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from typing import Any

from armstrike import UserError, read_json
from armstrike.checks import check_at_least, check_range

__all__ = [
    "ARM_RGBA",
    "FLOOR_RGBA",
    "LIMITS",
    "MAX_BALL_RADII",
    "PRESETS",
    "RandomizationConfig",
    "load_randomization",
    "preset",
    "randomization_from_dict",
]

Range = tuple[float, float]
ARM_RGBA = (0.80, 0.80, 0.82, 1.0)
"""Base colour of the arm."""
FLOOR_RGBA = (0.92, 0.92, 0.92, 1.0)
"""Base colour of the floor under the table."""


@dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomisation ranges for one dataset."""

    # --- ball placement: where along its life the ball is
    p_strike: float = 0.70
    """Probability the ball rests in the strike region on the table."""
    p_edge: float = 0.10
    """Probability it rests near the table's far edge."""
    p_falling: float = 0.10
    """Probability it is in the air between the edge and the bucket (mid-roll off the edge)."""
    # the rest: resting in (or partly over) the bucket
    strike_x: Range = (0.55, 0.85)
    """Strike region along x, metres."""
    strike_y: Range = (-0.15, 0.15)
    """Strike region along y, metres."""
    ball_radii: tuple[float, ...] = (0.023, 0.024, 0.025, 0.026, 0.027)
    """Ball radii to choose from (uniformly), metres."""
    # --- bucket
    bucket_jitter_xy: float = 0.015
    """Bucket centre jitter along x and y, +- metres."""
    # --- arm
    p_arm_over_ball: float = 0.15
    """Probability the bat hovers over the ball, hiding part of it from the camera."""
    arm_tip_x: Range = (0.40, 0.90)
    """Random arm poses: tip x, metres."""
    arm_tip_y: Range = (-0.25, 0.25)
    """Random arm poses: tip y, metres."""
    arm_tip_z: Range = (0.0, 0.25)
    """Random arm poses: tip z, metres."""
    arm_phi: Range = (-0.4, 0.4)
    """Random arm poses: pitch of the last link, radians."""
    # --- appearance
    p_texture: float = 0.5
    """Probability a body gets a procedural texture (stripes, checker, noise) instead of plain."""
    colour_jitter: float = 0.25
    """Colour jitter around each class's base colour, +- per RGB channel."""
    p_random_colour: float = 0.2
    """Probability a body other than the ball gets a uniformly random colour instead of a
    jittered base colour (the ball keeps its own colour family: it is *the* ball)."""
    # --- lighting
    light_azimuth_deg: Range = (0.0, 360.0)
    """Light direction azimuth, degrees."""
    light_elevation_deg: Range = (35.0, 90.0)
    """Light direction elevation above the table, degrees."""
    light_colour_jitter: float = 0.15
    """Light colour: 1 minus up to this much per channel."""
    ambient: Range = (0.45, 0.75)
    """Ambient coefficient."""
    diffuse: Range = (0.2, 0.5)
    """Diffuse coefficient."""
    specular: Range = (0.0, 0.15)
    """Specular coefficient."""
    p_shadow: float = 0.3
    """Probability shadows are on."""
    # --- camera
    camera_jitter_m: float = 0.004
    """Camera position jitter, +- metres per axis."""
    camera_target_jitter_m: float = 0.006
    """Jitter of the point looked at (about 0.3 deg of tilt at 1 m), +- metres per axis."""
    fov_jitter_deg: float = 0.4
    """Field-of-view jitter, +- degrees."""
    # --- distractors
    max_distractors: int = 3
    """At most this many distractors (boxes and spheres, labelled background); 0 to this."""

    def __post_init__(self) -> None:
        """Refuse a value out of its range (:data:`LIMITS`) as the config is built: one
        :class:`~armstrike.UserError` line naming the field and the range."""
        for name, (low, high) in LIMITS.items():
            value = getattr(self, name)
            if name == "max_distractors":
                check_range(name, value, low, high)
                check_at_least(name, value, 0)  # a whole number
            elif name == "ball_radii":
                if not isinstance(value, tuple) or not 1 <= len(value) <= MAX_BALL_RADII:
                    raise UserError(f"ball_radii {_shown(value)}: give 1 to {MAX_BALL_RADII} radii, metres")
                for r in value:
                    check_range(name, r, low, high, low_open=True)
            elif name in _RANGES:
                if not isinstance(value, tuple) or len(value) != 2:
                    raise UserError(f"{name} {_shown(value)}: give a range of two numbers, [low, high]")
                for v in value:
                    check_range(name, v, low, high)
                if value[0] > value[1]:
                    raise UserError(f"{name} {_shown(value)}: give the low end first, [low, high]")
            else:
                check_range(name, value, low, high)
        placed = self.p_strike + self.p_edge + self.p_falling
        if placed > 1.0 + 1e-9:
            raise UserError(f"p_strike + p_edge + p_falling {placed:g}: must be at most 1 "
                            "(the rest is the ball in the bucket)")


_P = (0.0, 1.0)
_ANY = (None, None)
MAX_BALL_RADII = 16
"""At most this many ball radii: the stager builds one body per radius."""
LIMITS: dict[str, tuple[float | None, float | None]] = {
    "p_strike": _P, "p_edge": _P, "p_falling": _P,
    "strike_x": _ANY, "strike_y": _ANY,
    "ball_radii": (0.0, 0.05),  # (0, 50 mm]: a ball that fits the bucket
    "bucket_jitter_xy": (0.0, 0.1),
    "p_arm_over_ball": _P,
    "arm_tip_x": _ANY, "arm_tip_y": _ANY, "arm_tip_z": _ANY, "arm_phi": _ANY,
    "p_texture": _P, "colour_jitter": (0.0, 0.5), "p_random_colour": _P,
    "light_azimuth_deg": (-360.0, 360.0), "light_elevation_deg": (0.0, 90.0), "light_colour_jitter": _P,
    "ambient": _P, "diffuse": _P, "specular": _P, "p_shadow": _P,
    "camera_jitter_m": (0.0, 0.1), "camera_target_jitter_m": (0.0, 0.1), "fov_jitter_deg": (0.0, 10.0),
    "max_distractors": (0, 16),  # two bodies a slot in every world
}
"""Each :class:`RandomizationConfig` field's allowed values, ``(low, high)``, None: unbounded
(finite all the same); for a range field, both of its ends; for ``ball_radii``, each radius
(above 0). A random colour keeps ``0.35 + colour_jitter`` from the ball's, so the jitter stays
at most 0.5."""
_RANGES = frozenset(f.name for f in dataclasses.fields(RandomizationConfig) if f.type == "Range")


def _shown(value: Any) -> str:
    """A tuple as the JSON list a config file gives it."""
    return repr(list(value)) if isinstance(value, tuple) else repr(value)


PRESETS: dict[str, RandomizationConfig] = {
    "full": RandomizationConfig(),
    "none": RandomizationConfig(
        p_strike=1.0,
        p_edge=0.0,
        p_falling=0.0,
        ball_radii=(0.025,),
        bucket_jitter_xy=0.0,
        p_arm_over_ball=0.0,
        p_texture=0.0,
        colour_jitter=0.0,
        p_random_colour=0.0,
        light_azimuth_deg=(53.13, 53.13),
        light_elevation_deg=(63.43, 63.43),
        light_colour_jitter=0.0,
        ambient=(0.6, 0.6),
        diffuse=(0.35, 0.35),
        specular=(0.05, 0.05),
        p_shadow=0.0,
        camera_jitter_m=0.0,
        camera_target_jitter_m=0.0,
        fov_jitter_deg=0.0,
        max_distractors=0,
    ),
}
"""Named randomisation presets: "full" (the default), "light" and "none" (the nominal scene)."""
PRESETS["light"] = dataclasses.replace(
    PRESETS["full"], p_texture=0.2, p_random_colour=0.0, max_distractors=1, p_shadow=0.0
)


def preset(name: str) -> RandomizationConfig:
    """The preset called ``name``; raises KeyError naming the known presets."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r}: use one of {', '.join(sorted(PRESETS))}") from None


_FIELD_NAMES = tuple(f.name for f in dataclasses.fields(RandomizationConfig))
_DEFAULTS = RandomizationConfig()


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _fields_from_json(d: dict[str, Any]) -> dict[str, Any]:
    """Check a JSON dict of RandomizationConfig fields; lists become tuples.

    Values keep their JSON types otherwise (an int stays an int), so a dataset's
    manifest records exactly what its config file said.

    Raises:
        ValueError: not a dict, unknown field names (all of them named), or a value of
            the wrong kind (a number where a list is expected, or the other way round).
    """
    if not isinstance(d, dict):
        raise ValueError(f"expected an object of RandomizationConfig fields, got {type(d).__name__}")
    unknown = sorted(set(d) - set(_FIELD_NAMES))
    if unknown:
        raise ValueError(f"unknown RandomizationConfig fields {', '.join(map(str, unknown))}")
    out: dict[str, Any] = {}
    for name, value in d.items():
        default = getattr(_DEFAULTS, name)
        if isinstance(default, tuple):
            if not isinstance(value, list | tuple) or not all(map(_is_number, value)):
                raise ValueError(f"field {name} must be a list of numbers, got {value!r}")
            value = tuple(value)
        elif isinstance(default, int):  # max_distractors
            if not isinstance(value, int) or isinstance(value, bool):
                raise ValueError(f"field {name} must be an integer, got {value!r}")
        elif not _is_number(value):
            raise ValueError(f"field {name} must be a number, got {value!r}")
        out[name] = value
    return out


def randomization_from_dict(d: dict[str, Any]) -> RandomizationConfig:
    """The inverse of ``dataclasses.asdict``: a config from a (JSON-read) dict of its fields.

    Lists become tuples; fields left out take :class:`RandomizationConfig`'s defaults.

    Raises:
        ValueError: unknown field names (naming them all), or a value of the wrong kind.
        UserError: a value out of its range (:data:`LIMITS`).
    """
    return RandomizationConfig(**_fields_from_json(d))


def load_randomization(spec: str | os.PathLike[str], base: str = "full") -> RandomizationConfig:
    """A randomisation config by preset name, or from a JSON file of field overrides.

    Args:
        spec: a preset name (``"full"``, ``"light"``, ``"none"``; only as a ``str``), or
            the path of a JSON object of :class:`RandomizationConfig` fields, e.g.
            ``{"max_distractors": 0, "ball_radii": [0.025]}``, each overriding ``base``.
        base: the preset that a file's overrides apply to.

    Raises:
        UserError: an unknown preset, a missing or invalid file, unknown fields, a value
            of the wrong kind or out of its range (:data:`LIMITS`); one line naming the
            file, the field and the fix.
    """
    names = ", ".join(sorted(PRESETS))
    if base not in PRESETS:
        raise UserError(f"unknown randomisation preset {base!r}: use one of {names}")
    if isinstance(spec, str) and spec in PRESETS:
        return PRESETS[spec]
    path = os.fspath(spec)
    if isinstance(spec, str) and not os.path.exists(path) and not path.endswith(".json") and os.sep not in path:
        raise UserError(f"unknown randomisation {spec!r}: use a preset ({names}) "
                        "or the path of a JSON file of RandomizationConfig fields")
    hint = "a JSON object of RandomizationConfig fields, e.g. {\"max_distractors\": 0}"
    overrides = read_json(path, missing_hint=f"pass an existing JSON file ({hint}) or a preset ({names})",
                          invalid_hint=f"write {hint}")
    try:
        return dataclasses.replace(PRESETS[base], **_fields_from_json(overrides))
    except ValueError as exc:
        raise UserError(f"{path}: {exc}: use the names and kinds of RandomizationConfig's fields "
                        "(sim/randomization.py)") from None
    except UserError as exc:  # a value out of its range
        raise UserError(f"{path}: {exc}") from None
