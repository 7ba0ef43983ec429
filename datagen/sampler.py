"""Draw one randomised scene from a frame's own random generator.

:func:`sample_scene` turns ``(rng, ranges)`` into a :class:`sim.randomize.SceneSample`
plus a JSON-ready record of every value drawn. The order of draws is fixed, so
the same per-frame seed always gives the same scene.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from datagen.config import RandomizationConfig
from kinematics import CameraConfig, inverse
from sim import LightConfig, SceneConfig
from sim.randomize import TEXTURE_KINDS, Appearance, DistractorSample, SceneSample

__all__ = ["frame_seed", "sample_scene"]

_TEXTURED = TEXTURE_KINDS[1:]
_ARM_RGBA = (0.80, 0.80, 0.82, 1.0)
_FLOOR_RGBA = (0.92, 0.92, 0.92, 1.0)


def frame_seed(seed: int, index: int) -> int:
    """The per-frame seed: ``SeedSequence(seed, spawn_key=(index,))`` as one uint32.

    Independent of worker count and order, so frames can be rendered anywhere.
    """
    return int(np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1)[0])


def _u(rng: np.random.Generator, r: tuple[float, float]) -> float:
    return float(rng.uniform(r[0], r[1]))


def _appearance(
    rng: np.random.Generator, base: tuple[float, ...], cfg: RandomizationConfig
) -> Appearance:
    if rng.random() < cfg.p_random_colour:
        rgb = rng.uniform(0.05, 1.0, 3)
    else:
        rgb = np.clip(np.asarray(base[:3]) + rng.uniform(-cfg.colour_jitter, cfg.colour_jitter, 3), 0.0, 1.0)
    textured = rng.random() < cfg.p_texture
    kind = _TEXTURED[int(rng.integers(len(_TEXTURED)))] if textured else "plain"
    variant = int(rng.integers(4)) if textured else 0
    return Appearance(rgba=(*map(float, rgb), 1.0), texture=kind, variant=variant)


def _ball(rng: np.random.Generator, cfg: RandomizationConfig, scene: SceneConfig,
          bucket_xyz: np.ndarray, radius: float) -> tuple[str, np.ndarray]:
    top, edge = scene.table.top_z, scene.table.x_max
    b = scene.bucket
    mode_u = rng.random()
    if mode_u < cfg.p_strike:
        mode = "strike"
        xyz = [_u(rng, cfg.strike_x), _u(rng, cfg.strike_y), top + radius]
    elif mode_u < cfg.p_strike + cfg.p_edge:
        mode = "edge"
        xyz = [_u(rng, (edge - 0.05, edge)), _u(rng, cfg.strike_y), top + radius]
    elif mode_u < cfg.p_strike + cfg.p_edge + cfg.p_falling:
        mode = "falling"
        x = _u(rng, (edge, bucket_xyz[0]))
        y = bucket_xyz[1] + _u(rng, (-b.inner_half_extent, b.inner_half_extent))
        z = _u(rng, (b.rim_z - 0.02 + radius, top + radius))
        xyz = [x, y, z]
    else:
        mode = "bucket"
        room = b.inner_half_extent - radius
        xyz = [bucket_xyz[0] + _u(rng, (-room, room)), bucket_xyz[1] + _u(rng, (-room, room)),
               b.floor_top_z + (bucket_xyz[2] - b.centre_xyz[2]) + radius]
    return mode, np.asarray(xyz, dtype=float)


def _arm(rng: np.random.Generator, cfg: RandomizationConfig, scene: SceneConfig,
         ball_xyz: np.ndarray, radius: float) -> tuple[str, np.ndarray, float, np.ndarray]:
    bat_r = scene.arm.bat.barrel_radius
    if rng.random() < cfg.p_arm_over_ball:
        mode, phi = "over_ball", 0.0
        offset = rng.uniform(-0.03, 0.03, 2)
        tip = np.array([ball_xyz[0] + offset[0], ball_xyz[1] + offset[1],
                        ball_xyz[2] + radius + bat_r + _u(rng, (0.003, 0.05))])
    else:
        mode = "random"
        tip = np.array([_u(rng, cfg.arm_tip_x), _u(rng, cfg.arm_tip_y), _u(rng, cfg.arm_tip_z)])
        phi = _u(rng, cfg.arm_phi)
        if np.linalg.norm(tip - ball_xyz) < radius + bat_r + 0.01:  # no bat inside the ball
            tip[2] = ball_xyz[2] + radius + bat_r + 0.02
    q = inverse(tip, phi=phi, arm=scene.arm).q_rad
    return mode, tip, phi, q


def _light(rng: np.random.Generator, cfg: RandomizationConfig) -> LightConfig:
    az = math.radians(_u(rng, cfg.light_azimuth_deg))
    el = math.radians(_u(rng, cfg.light_elevation_deg))
    colour = 1.0 - rng.uniform(0.0, cfg.light_colour_jitter, 3)
    return LightConfig(
        direction=(math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)),
        color=tuple(map(float, colour)),
        ambient=_u(rng, cfg.ambient),
        diffuse=_u(rng, cfg.diffuse),
        specular=_u(rng, cfg.specular),
        shadow=bool(rng.random() < cfg.p_shadow),
    )


def _camera(rng: np.random.Generator, cfg: RandomizationConfig, base: CameraConfig) -> CameraConfig:
    eye = np.asarray(base.eye_xyz) + rng.uniform(-cfg.camera_jitter_m, cfg.camera_jitter_m, 3)
    target = np.asarray(base.target_xyz) + rng.uniform(
        -cfg.camera_target_jitter_m, cfg.camera_target_jitter_m, 3
    )
    fov = base.fov_deg + _u(rng, (-cfg.fov_jitter_deg, cfg.fov_jitter_deg))
    return dataclasses.replace(
        base, eye_xyz=tuple(map(float, eye)), target_xyz=tuple(map(float, target)), fov_deg=fov
    )


def _distractors(rng: np.random.Generator, cfg: RandomizationConfig, scene: SceneConfig,
                 ball_xyz: np.ndarray, radius: float, sizes: dict[int, float]) -> list[DistractorSample]:
    out = []
    for slot in range(int(rng.integers(cfg.max_distractors + 1))):
        shape = "box" if rng.random() < 0.5 else "sphere"
        size = sizes[slot]
        rgba = (*map(float, rng.uniform(0.05, 1.0, 3)), 1.0)
        for _ in range(20):
            xy = np.array([_u(rng, (0.5, scene.table.x_max - size)), _u(rng, (-0.26, 0.26))])
            if np.linalg.norm(xy - ball_xyz[:2]) > radius + 1.5 * size + 0.01:
                xyz = (float(xy[0]), float(xy[1]), scene.table.top_z + size)
                out.append(DistractorSample(shape=shape, slot=slot, xyz_world=xyz, rgba=rgba))
                break
    return out


def sample_scene(
    rng: np.random.Generator,
    cfg: RandomizationConfig,
    scene: SceneConfig,
    camera: CameraConfig,
    distractor_sizes: dict[int, float],
) -> tuple[SceneSample, dict[str, Any]]:
    """Draw one scene.

    Args:
        rng: the frame's own generator (from :func:`frame_seed`).
        cfg: randomisation ranges.
        scene: the nominal scene (table, ball colours, bucket position, arm).
        camera: the nominal camera at the dataset's resolution.
        distractor_sizes: size of each distractor slot, metres (from the stager).

    Returns:
        The :class:`SceneSample` to stage, and a JSON-ready dict of every value drawn.
    """
    radius = float(cfg.ball_radii[int(rng.integers(len(cfg.ball_radii)))])
    jitter = rng.uniform(-cfg.bucket_jitter_xy, cfg.bucket_jitter_xy, 2)
    bucket_xyz = np.asarray(scene.bucket.centre_xyz) + np.array([jitter[0], jitter[1], 0.0])
    ball_mode, ball_xyz = _ball(rng, cfg, scene, bucket_xyz, radius)
    arm_mode, tip_target, phi, q = _arm(rng, cfg, scene, ball_xyz, radius)
    looks = {
        "table": _appearance(rng, scene.table.rgba, cfg),
        "ball": _appearance(rng, scene.ball.rgba, cfg),
        "bucket": _appearance(rng, scene.bucket.rgba, cfg),
        "arm": _appearance(rng, _ARM_RGBA, cfg),
        "floor": _appearance(rng, _FLOOR_RGBA, cfg),
    }
    light = _light(rng, cfg)
    cam = _camera(rng, cfg, camera)
    distractors = _distractors(rng, cfg, scene, ball_xyz, radius, distractor_sizes)
    sample = SceneSample(
        ball_xyz_world=tuple(map(float, ball_xyz)),
        ball_radius=radius,
        bucket_xyz_world=tuple(map(float, bucket_xyz)),
        q_rad=tuple(map(float, q)),
        camera=cam,
        light=light,
        distractors=tuple(distractors),
        **looks,
    )
    record = {
        "ball_mode": ball_mode,
        "ball_radius_m": radius,
        "bucket_offset_xy_m": jitter.tolist(),
        "arm_mode": arm_mode,
        "arm_tip_target_xyz": tip_target.tolist(),
        "arm_phi_rad": phi,
        "appearance": {k: dataclasses.asdict(v) for k, v in looks.items()},
        "light": dataclasses.asdict(light),
        "camera": {"eye_xyz": list(cam.eye_xyz), "target_xyz": list(cam.target_xyz), "fov_deg": cam.fov_deg},
        "distractors": [dataclasses.asdict(d) for d in distractors],
    }
    return sample, record
