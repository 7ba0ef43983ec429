"""Configuration of dataset rendering: the randomisation ranges and the presets.

Every range is a ``(low, high)`` pair sampled uniformly unless its docstring
says otherwise. The values drawn for each frame are recorded in its metadata.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["PRESETS", "RandomizationConfig", "preset"]

Range = tuple[float, float]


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
    """Probability a body gets a uniformly random colour instead of a jittered base colour."""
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
"""Named randomisation presets: "full" (the default) and "none" (the nominal scene)."""
PRESETS["light"] = dataclasses.replace(
    PRESETS["full"], p_texture=0.2, p_random_colour=0.0, max_distractors=1, p_shadow=0.0
)


def preset(name: str) -> RandomizationConfig:
    """The preset called ``name``; raises KeyError naming the known presets."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r}: use one of {', '.join(sorted(PRESETS))}") from None

