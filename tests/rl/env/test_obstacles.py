"""The ``obstacles`` level: its posts, its id, the touch that fails, the striker that goes over them."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import rl
from armstrike import UserError
from rl.env.observation import OBSTACLE_LAYOUT
from rl.policies.aim_striker import AimStriker, LandingModel, ObstacleStriker
from rl.policies.baselines import NoAimPusher
from rl.registry import scripted_for
from rl.spec import resolve_spec
from sim import World
from sim.levels import LEVELS, OBSTACLE_SCENE, ObstacleScene, distance_to_segment
from tests.rl.env.episodes import play
from vision.checkpoint import CHECKPOINT_FORMAT, CHECKPOINT_VERSION

OBSTACLES = "BucketStrikeObstacles-Oracle-v0"


def test_post_a_stands_on_the_arms_way_and_every_post_keeps_clear_of_the_strike() -> None:
    level, rng, o = ObstacleScene(), np.random.default_rng(0), OBSTACLE_SCENE.obstacles
    draws = [level.draw(rng, OBSTACLE_SCENE) for _ in range(200)]
    counts = np.bincount([len(d.obstacles) for d in draws], minlength=3)
    assert counts[0] == 0 and counts[1] > 50 and counts[2] > 50  # one or two posts
    for d in draws:
        corridor = level.corridor(d)
        run_up = corridor[0][0]
        for k, (x, y, size) in enumerate(d.obstacles):
            r = o.radii_m[size]
            assert x >= level.view_x_min_m and x + r <= OBSTACLE_SCENE.table.x_max
            assert all(distance_to_segment(np.array([x, y]), a, b) >= r + level.clearance_m for a, b in corridor)
            if k == 0:  # A: on the straight way from the arm's start to the run-up point
                assert distance_to_segment(np.array([x, y]), np.array(OBSTACLE_SCENE.start_tip_xyz[:2]), run_up) < 1e-9
    again = ObstacleScene().draw(np.random.default_rng(0), OBSTACLE_SCENE)
    assert again.obstacles == draws[0].obstacles  # a seed gives one scene
    with pytest.raises(ValueError, match="needs a world with obstacle posts"):
        level.draw(rng, LEVELS["aim"].world)


def test_the_world_stands_the_drawn_posts_and_parks_the_rest() -> None:
    world = World(OBSTACLE_SCENE)
    try:
        o = OBSTACLE_SCENE.obstacles
        world.place_obstacles([(0.6, 0.1, 1)])
        top = OBSTACLE_SCENE.table.top_z
        np.testing.assert_allclose(world.position(o.name(0, 1)), [0.6, 0.1, top + o.height_m / 2])
        for name in o.names:
            if name != o.name(0, 1):
                assert world.position(name)[2] < -1
        with pytest.raises(ValueError, match="3 posts for 2 obstacle slots"):
            world.place_obstacles([(0.6, 0.1, 0)] * 3)
    finally:
        world.close()


def test_the_observation_carries_the_posts_and_a_touch_fails_theplay() -> None:
    assert {OBSTACLES, "BucketStrikeObstacles-Detector-v0", "BucketStrikeObstacles-Tracker-v0"} <= set(rl.ENV_IDS)
    env = gym.make(OBSTACLES)
    try:
        obs, _ = env.reset(seed=7)
        draw, o = env.unwrapped.task.draw, OBSTACLE_SCENE.obstacles
        posts = OBSTACLE_LAYOUT.posts(obs)
        assert len(posts) == len(draw.obstacles) and obs.shape == (29,)
        for (x, y, k), p in zip(sorted(draw.obstacles), posts, strict=True):  # in the order of their x
            np.testing.assert_allclose(p, [x, y, o.radii_m[k], OBSTACLE_SCENE.table.top_z + o.height_m], atol=1e-6)
        naive = AimStriker.for_env(env, LandingModel.load())  # hovers 5 cm above the ball: into post A
        infos = [play(env, naive, 10 + k) for k in range(10)]
    finally:
        env.close()
    assert sum(i["fouled"] and not i["contact"] for i in infos) >= 8


def test_the_obstacle_striker_goes_over_the_posts_and_the_pusher_does_not() -> None:
    assert scripted_for("obstacles") == (ObstacleStriker, None)
    env = gym.make(OBSTACLES)
    try:
        striker = ObstacleStriker.for_env(env, LandingModel.load())
        pusher = NoAimPusher.for_env(env, None, speed_mps=0.8)
        scored = [play(env, striker, 200 + k)["is_success"] for k in range(20)]
        pushed = [play(env, pusher, 200 + k)["is_success"] for k in range(20)]
    finally:
        env.close()
    assert np.mean(scored) >= 0.9 and np.mean(pushed) <= 0.2


@pytest.mark.parametrize("source", ["Detector", "Tracker"])
def test_perception_reads_the_posts_from_the_first_frame_and_keeps_them(source: str) -> None:
    """Through the colour stand-in (it thresholds the posts' grey): each episode's posts are
    read at reset, within 3 mm and 3 mm of radius, and held while the arm moves over them."""
    env = gym.make(f"BucketStrikeObstacles-{source}-v0", detector="colour")
    o, top = OBSTACLE_SCENE.obstacles, OBSTACLE_SCENE.table.top_z + OBSTACLE_SCENE.obstacles.height_m
    try:
        striker = ObstacleStriker.for_env(env, LandingModel.load())
        for seed in range(4):
            obs, _ = env.reset(seed=seed)
            truth = sorted((x, y, o.radii_m[k]) for x, y, k in env.unwrapped.task.draw.obstacles)
            read = OBSTACLE_LAYOUT.posts(obs)
            assert len(read) == len(truth)
            for (x, y, r), p in zip(truth, read, strict=True):
                assert np.hypot(p[0] - x, p[1] - y) < 0.003 and abs(p[2] - r) < 0.003 and p[3] == pytest.approx(top)
            for _ in range(30):
                obs, _, terminated, truncated, _ = env.step(striker.act(obs))
                np.testing.assert_array_equal(OBSTACLE_LAYOUT.posts(obs), read)
                if terminated or truncated:
                    break
    finally:
        env.close()


def test_a_checkpoint_without_the_obstacle_class_is_refused_in_one_line(tmp_path) -> None:  # noqa: ANN001
    old = tmp_path / "aim_vision"
    old.mkdir()
    names = ["background", "table", "arm", "ball", "bucket"]
    (old / "detector.json").write_text(json.dumps({
        "format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION,
        "classes": [{"id": i, "name": n} for i, n in enumerate(names)]}))
    with pytest.raises(UserError) as err:
        resolve_spec("BucketStrikeObstacles-Detector-v0", str(old))
    assert str(err.value) == (
        f"BucketStrikeObstacles-Detector-v0: detector {old} has the classes {tuple(names)}, without 'obstacle': "
        "the obstacles level needs a detector trained on its frames (python -m datagen render --level obstacles, "
        "then python -m vision train)")
    # where no posts stand (a named runtime: "auto" would measure, and this folder holds no weights)
    assert resolve_spec("BucketStrikeAim-Detector-v0", str(old), detector_backend="torch").detector is not None
