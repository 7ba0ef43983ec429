"""Configuration of dataset rendering: the randomisation ranges and the presets.

Every range is a ``(low, high)`` pair sampled uniformly unless its docstring
says otherwise. The values drawn for each frame are recorded in its metadata.
"""

from __future__ import annotations

import dataclasses

from sim.randomization import RandomizationConfig

__all__ = ["PRESETS", "RandomizationConfig", "preset"]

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

