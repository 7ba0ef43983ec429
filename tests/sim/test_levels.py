"""Level scenes in sim: what a reset draws, in a fixed order of draws, and staged in a world."""

from __future__ import annotations

import numpy as np

from sim import SceneConfig, World
from sim.levels import PaperScene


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
