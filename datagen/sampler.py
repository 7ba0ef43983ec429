"""Draw one randomised scene from a frame's own random generator.

:func:`sample_scene` turns ``(rng, ranges)`` into a :class:`sim.stager.SceneSample`
plus a JSON-ready record of every value drawn. The order of draws is fixed, so
the same per-frame seed always gives the same scene.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from kinematics import CameraConfig, inverse
from sim import SceneConfig
from sim.levels import ObstacleScene
from sim.randomization import RandomizationConfig
from sim.sampling import sample_camera, sample_distractors, sample_light, sample_looks, uniform
from sim.stager import SceneSample

__all__ = ["frame_seed", "sample_scene"]

_POST_Y_M = 0.28
"""Posts stand at |y| <= this (the camera sees the table to |y| 0.31 m)."""

def frame_seed(seed: int, index: int) -> int:
    """The per-frame seed: ``SeedSequence(seed, spawn_key=(index,))`` as one uint32.

    Independent of worker count and order, so frames can be rendered anywhere.
    """
    return int(np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1)[0])


def _ball(rng: np.random.Generator, cfg: RandomizationConfig, scene: SceneConfig,
          bucket_xyz: np.ndarray, radius: float) -> tuple[str, np.ndarray]:
    top, edge = scene.table.top_z, scene.table.x_max
    b = scene.bucket
    mode_u = rng.random()
    if mode_u < cfg.p_strike:
        mode = "strike"
        xyz = [uniform(rng, cfg.strike_x), uniform(rng, cfg.strike_y), top + radius]
    elif mode_u < cfg.p_strike + cfg.p_edge:
        mode = "edge"
        xyz = [uniform(rng, (edge - 0.05, edge)), uniform(rng, cfg.strike_y), top + radius]
    elif mode_u < cfg.p_strike + cfg.p_edge + cfg.p_falling:
        mode = "falling"
        x = uniform(rng, (edge, bucket_xyz[0]))
        y = bucket_xyz[1] + uniform(rng, (-b.inner_half_extent, b.inner_half_extent))
        z = uniform(rng, (b.rim_z - 0.02 + radius, top + radius))
        xyz = [x, y, z]
    else:
        mode = "bucket"
        room = b.inner_half_extent - radius
        xyz = [bucket_xyz[0] + uniform(rng, (-room, room)), bucket_xyz[1] + uniform(rng, (-room, room)),
               b.floor_top_z + (bucket_xyz[2] - b.centre_xyz[2]) + radius]
    return mode, np.asarray(xyz, dtype=float)


def _arm(rng: np.random.Generator, cfg: RandomizationConfig, scene: SceneConfig,
         ball_xyz: np.ndarray, radius: float) -> tuple[str, np.ndarray, float, np.ndarray]:
    bat_r = scene.arm.bat.barrel_radius
    if rng.random() < cfg.p_arm_over_ball:
        mode, phi = "over_ball", 0.0
        offset = rng.uniform(-0.03, 0.03, 2)
        tip = np.array([ball_xyz[0] + offset[0], ball_xyz[1] + offset[1],
                        ball_xyz[2] + radius + bat_r + uniform(rng, (0.003, 0.05))])
    else:
        mode = "random"
        tip = np.array([uniform(rng, cfg.arm_tip_x), uniform(rng, cfg.arm_tip_y), uniform(rng, cfg.arm_tip_z)])
        phi = uniform(rng, cfg.arm_phi)
        if np.linalg.norm(tip - ball_xyz) < radius + bat_r + 0.01:  # no bat inside the ball
            tip[2] = ball_xyz[2] + radius + bat_r + 0.02
    q = inverse(tip, phi=phi, arm=scene.arm).q_rad
    return mode, tip, phi, q


def sample_scene(
    rng: np.random.Generator,
    cfg: RandomizationConfig,
    scene: SceneConfig,
    camera: CameraConfig,
    distractor_sizes: dict[int, float],
    bucket_xy_range: tuple[tuple[float, float], tuple[float, float]] | None = None,
) -> tuple[SceneSample, dict[str, Any]]:
    """Draw one scene.

    Args:
        rng: the frame's own generator (from :func:`frame_seed`).
        cfg: randomisation ranges.
        scene: the nominal scene (table, ball colours, bucket position, arm).
        camera: the nominal camera at the dataset's resolution.
        distractor_sizes: size of each distractor slot, metres (from the stager).
        bucket_xy_range: ``((x0, x1), (y0, y1))``: draw the bucket centre's x and y
            uniformly from this box (a level's, :func:`sim.levels.bucket_range`) instead of
            jittering it by ``cfg.bucket_jitter_xy`` about the nominal centre; the same two
            draws either way, so the rest of the stream is unchanged. Its z stays nominal.

    Returns:
        The :class:`SceneSample` to stage, and a JSON-ready dict of every value drawn.
    """
    radius = float(cfg.ball_radii[int(rng.integers(len(cfg.ball_radii)))])
    nominal = np.asarray(scene.bucket.centre_xyz)
    if bucket_xy_range is None:
        jitter = rng.uniform(-cfg.bucket_jitter_xy, cfg.bucket_jitter_xy, 2)
        bucket_xyz = nominal + np.array([jitter[0], jitter[1], 0.0])
    else:
        (x0, x1), (y0, y1) = bucket_xy_range
        xy = rng.uniform((x0, y0), (x1, y1))
        bucket_xyz = np.array([xy[0], xy[1], nominal[2]], dtype=float)
        jitter = xy - nominal[:2]  # recorded as the offset from the nominal centre, as for the jitter
    ball_mode, ball_xyz = _ball(rng, cfg, scene, bucket_xyz, radius)
    arm_mode, tip_target, phi, q = _arm(rng, cfg, scene, ball_xyz, radius)
    looks = sample_looks(rng, cfg, scene)
    light = sample_light(rng, cfg)
    cam = sample_camera(rng, cfg, camera)
    distractors = sample_distractors(rng, cfg, scene, ball_xyz, radius, distractor_sizes)
    obstacles = _obstacles(rng, scene, ball_xyz, radius)  # no draw for a world without posts
    sample = SceneSample(
        ball_xyz_world=tuple(map(float, ball_xyz)),
        ball_radius=radius,
        bucket_xyz_world=tuple(map(float, bucket_xyz)),
        q_rad=tuple(map(float, q)),
        camera=cam,
        light=light,
        distractors=tuple(distractors),
        obstacles=obstacles,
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
    } | ({"obstacles": [list(p) for p in obstacles]} if scene.obstacles is not None else {})
    return sample, record


def _obstacles(rng: np.random.Generator, scene: SceneConfig, ball_xyz: np.ndarray,
               radius: float) -> tuple[tuple[float, float, int], ...]:
    """One post per slot of a world that has them (none for any other world, and no draw):
    each of a random radius, standing on the table in the camera's view (x from the level's
    ``ObstacleScene.view_x_min_m``, |y| <= 0.28 m), clear of the other posts and of a ball on the
    table; a third of them beside the ball, 3-20 mm from its edge (the ``obstacles`` level puts
    one 3-8 mm from the ball's line)."""
    o, t, x0 = scene.obstacles, scene.table, ObstacleScene.view_x_min_m
    if o is None:
        return ()
    out: list[tuple[float, float, int]] = []
    for _ in range(o.slots):
        size = int(rng.integers(len(o.radii_m)))
        r, beside = o.radii_m[size], bool(rng.random() < 1 / 3)
        gap, heading = uniform(rng, (0.003, 0.02)), uniform(rng, (-np.pi, np.pi))
        for _ in range(20):
            if beside:
                xy = ball_xyz[:2] + (radius + gap + r) * np.array([np.cos(heading), np.sin(heading)])
                heading = uniform(rng, (-np.pi, np.pi))
            else:
                xy = np.array([uniform(rng, (x0, t.x_max - r)), uniform(rng, (r - _POST_Y_M, _POST_Y_M - r))])
            on_table = x0 <= xy[0] <= t.x_max - r and abs(xy[1]) <= _POST_Y_M - r
            off_ball = ball_xyz[2] < t.top_z or np.linalg.norm(xy - ball_xyz[:2]) > r + radius + 0.002
            apart = all(np.hypot(xy[0] - x, xy[1] - y) > r + o.radii_m[k] + 0.01 for x, y, k in out)
            if on_table and off_ball and apart:
                out.append((float(xy[0]), float(xy[1]), size))
                break
    return tuple(out)
