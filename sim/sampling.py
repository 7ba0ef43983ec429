"""Draws from a :class:`~sim.randomization.RandomizationConfig`'s ranges: the looks of table,
ball, bucket, arm and floor, the light, the camera and the distractors.

Every sampler draws from an explicit ``numpy.random.Generator`` in a fixed order, so a seed
gives the same scene in :mod:`datagen`'s datasets and in :mod:`rl`'s episodes
(:class:`sim.looks.LookRandomizer`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from kinematics import CameraConfig
from sim.camera import LightConfig
from sim.config import SceneConfig
from sim.randomization import ARM_RGBA, FLOOR_RGBA, RandomizationConfig
from sim.stager import TEXTURE_KINDS, Appearance, DistractorSample

__all__ = ["clear_of_segments", "random_colour", "sample_appearance", "sample_camera", "sample_distractors",
           "sample_light", "sample_looks", "uniform"]

_TEXTURED = TEXTURE_KINDS[1:]


def uniform(rng: np.random.Generator, r: tuple[float, float]) -> float:
    """One uniform draw from the range ``r``."""
    return float(rng.uniform(r[0], r[1]))


def random_colour(rng: np.random.Generator, avoid_rgb: np.ndarray | None, distance: float) -> np.ndarray:
    """A uniform RGB colour in [0.05, 1]^3 at least ``distance`` from ``avoid_rgb`` (if given)."""
    rgb = rng.uniform(0.05, 1.0, 3)
    while avoid_rgb is not None and np.linalg.norm(rgb - avoid_rgb) < distance:
        rgb = rng.uniform(0.05, 1.0, 3)
    return rgb


def sample_appearance(
    rng: np.random.Generator, base: tuple[float, ...], cfg: RandomizationConfig,
    avoid_rgb: np.ndarray | None = None,
) -> Appearance:
    """A texture and a colour: the class's base colour jittered, or (sometimes) a random one.

    ``avoid_rgb``: random colours keep away from it (the ball's colour, for every other
    body); None: no random colour at all (the ball itself keeps its colour family).
    """
    if avoid_rgb is not None and rng.random() < cfg.p_random_colour:
        rgb = random_colour(rng, avoid_rgb, 0.35)
    else:
        rgb = np.clip(np.asarray(base[:3]) + rng.uniform(-cfg.colour_jitter, cfg.colour_jitter, 3), 0.0, 1.0)
    textured = rng.random() < cfg.p_texture
    kind = _TEXTURED[int(rng.integers(len(_TEXTURED)))] if textured else "plain"
    variant = int(rng.integers(4)) if textured else 0
    return Appearance(rgba=(*map(float, rgb), 1.0), texture=kind, variant=variant)


def sample_looks(
    rng: np.random.Generator, cfg: RandomizationConfig, scene: SceneConfig
) -> dict[str, Appearance]:
    """Appearances of table, ball, bucket, arm and floor, drawn in that order."""
    ball_rgb = np.asarray(scene.ball.rgba[:3])
    return {
        "table": sample_appearance(rng, scene.table.rgba, cfg, ball_rgb),
        "ball": sample_appearance(rng, scene.ball.rgba, cfg, None),
        "bucket": sample_appearance(rng, scene.bucket.rgba, cfg, ball_rgb),
        "arm": sample_appearance(rng, ARM_RGBA, cfg, ball_rgb),
        "floor": sample_appearance(rng, FLOOR_RGBA, cfg, ball_rgb),
    }


def sample_light(rng: np.random.Generator, cfg: RandomizationConfig) -> LightConfig:
    """Direction, colour, coefficients and shadows of TinyRenderer's light."""
    az = math.radians(uniform(rng, cfg.light_azimuth_deg))
    el = math.radians(uniform(rng, cfg.light_elevation_deg))
    colour = 1.0 - rng.uniform(0.0, cfg.light_colour_jitter, 3)
    return LightConfig(
        direction=(math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)),
        color=tuple(map(float, colour)),
        ambient=uniform(rng, cfg.ambient),
        diffuse=uniform(rng, cfg.diffuse),
        specular=uniform(rng, cfg.specular),
        shadow=bool(rng.random() < cfg.p_shadow),
    )


def sample_camera(rng: np.random.Generator, cfg: RandomizationConfig, base: CameraConfig) -> CameraConfig:
    """``base`` with its position, aim and FOV jittered (same size)."""
    eye = np.asarray(base.eye_xyz) + rng.uniform(-cfg.camera_jitter_m, cfg.camera_jitter_m, 3)
    target = np.asarray(base.target_xyz) + rng.uniform(
        -cfg.camera_target_jitter_m, cfg.camera_target_jitter_m, 3
    )
    fov = base.fov_deg + uniform(rng, (-cfg.fov_jitter_deg, cfg.fov_jitter_deg))
    return dataclasses.replace(
        base, eye_xyz=tuple(map(float, eye)), target_xyz=tuple(map(float, target)), fov_deg=fov
    )


def clear_of_segments(xy: np.ndarray, size: float, segments: Sequence[tuple[np.ndarray, np.ndarray]],
                      clearance_m: float) -> bool:
    """Whether an object of half-size ``size`` at ``xy`` keeps ``clearance_m`` (plus 1.5 sizes)
    from every ``(a, b)`` segment of the table plane."""
    for a, b in segments:
        a, b = np.asarray(a, float)[:2], np.asarray(b, float)[:2]
        ab = b - a
        t = float(np.clip((xy - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
        if float(np.linalg.norm(xy - (a + t * ab))) < clearance_m + 1.5 * size:
            return False
    return True


def sample_distractors(rng: np.random.Generator, cfg: RandomizationConfig, scene: SceneConfig,
                 ball_xyz: np.ndarray, radius: float, sizes: dict[int, float],
                 keep_clear: Sequence[tuple[np.ndarray, np.ndarray]] = (),
                 clearance_m: float = 0.06) -> list[DistractorSample]:
    """0 to ``max_distractors`` objects on the table, clear of the ball; one per slot.

    Their colours keep away from the ball's (at least 0.35 in RGB distance), so that a
    distractor sphere is never a second, identical ball. ``keep_clear`` adds segments
    (a level's strike corridor) that they keep ``clearance_m`` away from; with none the
    draws are what they always were.
    """
    out = []
    ball_rgb = np.asarray(scene.ball.rgba[:3])
    for slot in range(int(rng.integers(cfg.max_distractors + 1))):
        shape = "box" if rng.random() < 0.5 else "sphere"
        size = sizes[slot]
        rgba = (*map(float, random_colour(rng, ball_rgb, 0.35 + cfg.colour_jitter)), 1.0)
        for _ in range(20):
            xy = np.array([uniform(rng, (0.5, scene.table.x_max - size)), uniform(rng, (-0.26, 0.26))])
            if np.linalg.norm(xy - ball_xyz[:2]) > radius + 1.5 * size + 0.01 and (
                    not keep_clear or clear_of_segments(xy, size, keep_clear, clearance_m)):
                xyz = (float(xy[0]), float(xy[1]), scene.table.top_z + size)
                out.append(DistractorSample(shape=shape, slot=slot, xyz_world=xyz, rgba=rgba))
                break
    return out
