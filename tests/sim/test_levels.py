"""Level scenes in sim: what a reset draws, in a fixed order of draws, and staged in a world."""

from __future__ import annotations

import numpy as np
import pytest

from sim import SceneConfig, World
from sim.levels import AimScene, PaperScene


def test_the_paper_scene_draws_the_ball_in_its_range_and_options_pin_it() -> None:
    scene, level = SceneConfig(), PaperScene(ball_y_range_m=0.02)
    draws = [level.draw(np.random.default_rng(s), scene) for s in range(50)]
    ys = np.array([d.ball_xyz[1] for d in draws])
    assert np.abs(ys).max() <= 0.02 and ys.std() > 0.004
    assert all(np.array_equal(d.bucket_centre_xyz, scene.bucket.centre_xyz) for d in draws)
    pinned = level.draw(np.random.default_rng(0), scene, {"ball_y_m": 0.07})
    np.testing.assert_allclose(pinned.ball_xyz, [0.8, 0.07, scene.ball_start_xyz[2]])
    again = level.draw(np.random.default_rng(3), scene)
    np.testing.assert_array_equal(again.ball_xyz, draws[3].ball_xyz)  # the same generator, the same draw


def test_bucket_jitter_moves_it_away_from_the_table_and_staging_puts_it_there() -> None:
    scene = SceneConfig()
    level = PaperScene(bucket_jitter_m=0.03)
    draw = level.draw(np.random.default_rng(1), scene)
    offset = draw.bucket_centre_xyz - np.asarray(scene.bucket.centre_xyz)
    assert 0 <= offset[0] <= 0.03 and abs(offset[1]) <= 0.03 and offset[2] == 0 and np.any(offset)
    np.testing.assert_allclose(draw.bucket_rim_xyz, [*draw.bucket_centre_xyz[:2], scene.bucket.rim_z])
    with World(scene) as world:
        level.stage(world, draw)
        np.testing.assert_allclose(world.position("bucket"), draw.bucket_centre_xyz, atol=1e-9)
        np.testing.assert_allclose(world.position("ball"), draw.ball_xyz, atol=1e-9)


def test_range_scale_shrinks_every_range_about_its_centre_and_one_is_the_level() -> None:
    scene, level = SceneConfig(), AimScene()
    full = [level.draw(np.random.default_rng(s), scene) for s in range(200)]
    same = [level.draw(np.random.default_rng(s), scene, {"range_scale": 1.0}) for s in range(200)]
    for a, b in zip(full, same, strict=True):  # scale 1 draws exactly the level's numbers
        np.testing.assert_array_equal(a.ball_xyz, b.ball_xyz)
        np.testing.assert_array_equal(a.bucket_centre_xyz, b.bucket_centre_xyz)
    narrow = [level.draw(np.random.default_rng(s), scene, {"range_scale": 0.25}) for s in range(200)]
    ball = np.array([d.ball_xyz[:2] for d in narrow])
    bucket = np.array([d.bucket_centre_xyz[:2] for d in narrow])
    (x0, x1), (b0, b1) = level.ball_x_range_m, level.bucket_x_range_m
    assert np.abs(ball[:, 0] - (x0 + x1) / 2).max() <= (x1 - x0) / 8 + 1e-12
    assert np.abs(ball[:, 1]).max() <= level.ball_y_range_m / 4
    assert np.abs(bucket[:, 0] - (b0 + b1) / 2).max() <= (b1 - b0) / 8 + 1e-12
    assert np.abs(bucket[:, 1]).max() <= level.bucket_y_range_m / 4
    assert np.abs(bucket[:, 1]).max() > level.bucket_y_range_m / 5  # it still spans its narrowed range
    paper = PaperScene(ball_y_range_m=0.1, bucket_jitter_m=0.04)
    d = [paper.draw(np.random.default_rng(s), scene, {"range_scale": 0.5}) for s in range(100)]
    assert max(abs(x.ball_xyz[1]) for x in d) <= 0.05
    assert max(abs(x.bucket_centre_xyz[1] - scene.bucket.centre_xyz[1]) for x in d) <= 0.02
    with pytest.raises(ValueError, match="range_scale 0.0"):
        level.draw(np.random.default_rng(0), scene, {"range_scale": 0.0})
