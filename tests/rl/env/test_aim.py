"""The ``aim`` level: its scene, physics, observation, the striker and the baselines on it, its distractors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rl
from rl.env.config import env_config_from_dict
from rl.env.observation import AIM_LAYOUT
from rl.env.tasks import AimTask
from rl.policies.aim_striker import AimStriker, LandingModel
from rl.policies.baselines import NoAimPusher, RandomPolicy
from sim import SceneConfig
from sim.levels import AIM_SCENE, AimScene
from tests.rl.env.episodes import play

AIM = "BucketStrikeAim-Oracle-v0"


@pytest.fixture
def env():  # noqa: ANN201
    e = gym.make(AIM)
    yield e
    e.close()


def test_the_level_draws_over_its_ranges_in_a_fixed_order_and_options_pin_parts() -> None:
    level, rng = AimScene(), np.random.default_rng(0)
    draws = [level.draw(rng, AIM_SCENE) for _ in range(500)]
    ball = np.array([d.ball_xyz for d in draws])
    bucket = np.array([d.bucket_centre_xyz for d in draws])
    assert 0.60 <= ball[:, 0].min() and ball[:, 0].max() <= 0.82 and np.abs(ball[:, 1]).max() <= 0.12
    assert np.ptp(ball[:, 0]) > 0.2 and np.ptp(bucket[:, 1]) > 0.4  # really spread
    assert 1.00 <= bucket[:, 0].min() and bucket[:, 0].max() <= 1.10
    pinned = level.draw(np.random.default_rng(0), AIM_SCENE, {"ball_xy": (0.7, 0.01), "bucket_xy": (1.05, -0.1)})
    free = level.draw(np.random.default_rng(0), AIM_SCENE)
    assert tuple(pinned.ball_xyz[:2]) == (0.7, 0.01) and tuple(pinned.bucket_centre_xyz[:2]) == (1.05, -0.1)
    after_pinned = level.draw(np.random.default_rng(0), AIM_SCENE, {"ball_y_m": 0.0})
    assert after_pinned.bucket_centre_xyz[0] == free.bucket_centre_xyz[0]  # the stream stays aligned


def test_the_bucket_is_at_most_two_balls_wide_beyond_the_edge_and_below_the_table() -> None:
    k, t, b = AIM_SCENE.bucket, AIM_SCENE.table, AIM_SCENE.ball
    assert 2 * k.inner_half_extent <= 4 * b.radius + 1e-12
    assert k.rim_z < t.top_z - 0.03
    assert AimScene().bucket_x_range_m[0] - k.outer_half_extent > t.x_max  # past the far edge


def test_the_paper_ids_keep_the_paper_world() -> None:
    for env_id in ("BucketStrike-Oracle-v0", "BucketStrikePaper-Detector-v0"):
        assert rl.task_for(env_id).world is None  # sim.SceneConfig(): today's physics
    assert SceneConfig().contacts.arm_restitution == 0.0 and not SceneConfig().contacts.arm_table_collision
    assert not rl.env_config_for("BucketStrike-Oracle-v0").robot.interpolate


def test_the_observation_has_velocity_slots_that_are_zero_at_rest(env) -> None:  # noqa: ANN001
    obs, _ = env.reset(seed=3)
    assert obs.shape == (21,) and env.observation_space.shape == (21,)
    assert np.all(obs[AIM_LAYOUT.ball_velocity] == 0.0)
    assert rl.task_for(AIM) is AimTask


def test_the_bat_on_the_table_fails_the_episode(env) -> None:  # noqa: ANN001
    env.reset(seed=0)
    for _ in range(60):
        _, reward, term, trunc, info = env.step(np.array([0.0, 0.0, -1.0], np.float32))
        if term:
            break
    assert term and info["fouled"] and not info["is_success"] and not info["contact"]
    assert reward < 0.0


def test_too_soft_and_too_hard_both_miss_and_the_model_speed_scores(env) -> None:  # noqa: ANN001
    options = {"ball_xy": (0.72, 0.03), "bucket_xy": (1.06, -0.08)}
    base = env.unwrapped
    n, dt = base.robot.config.action_scale_m, base.robot.control_dt_s
    soft = play(env, AimStriker(n, dt, speed_mps=0.3), 0, options)
    hard = play(env, AimStriker(n, dt, speed_mps=1.6), 0, options)
    good = play(env, AimStriker(n, dt, LandingModel.load()), 0, options)
    assert soft["contact"] and hard["contact"] and not soft["is_success"] and not hard["is_success"]
    assert good["is_success"]
    assert soft["ball_final_xyz"][0] < 1.06 < hard["ball_final_xyz"][0]


def test_the_pusher_ignores_the_bucket_and_random_actions_do_not_score(env) -> None:  # noqa: ANN001
    base = env.unwrapped
    pusher = NoAimPusher(base.robot.config.action_scale_m, base.robot.control_dt_s, speed_mps=0.8)
    ball = np.array([0.7, 0.0, 0.0])
    for bucket in ([1.05, 0.2, -0.08], [1.05, -0.2, -0.08]):
        assert np.allclose(pusher.direction(ball, np.array(bucket)), [1.0, 0.0, 0.0])
    wide = play(env, pusher, 0, {"ball_xy": (0.7, 0.0), "bucket_xy": (1.05, 0.2)})
    assert wide["contact"] and not wide["is_success"] and abs(wide["ball_final_xyz"][1]) < 0.05
    a, _ = RandomPolicy(seed=1).predict(np.zeros((4, 21)))
    assert a.shape == (4, 3) and np.abs(a).max() <= 1.0 and len(np.unique(a)) == 12


def test_old_configs_with_the_aim_shaping_load_as_line() -> None:
    cfg = env_config_from_dict({"reward": {"shaping": "aim"}})
    assert cfg.reward.shaping == "line"


def test_the_interpolating_robot_ends_each_step_at_the_same_target() -> None:
    from sim import World
    from sim.robot import Robot, RobotConfig

    tips = []
    for interpolate in (False, True):
        with World(SceneConfig()) as world:
            robot = Robot(world, RobotConfig(interpolate=interpolate))
            robot.reset()
            for _ in range(30):
                robot.set_action(np.array([0.5, 0.2, -0.3]))
                robot.run_control_step(None)
            for _ in range(30):
                robot.set_action(np.zeros(3))
                robot.run_control_step(None)
            tips.append(robot.tip_xyz())
    assert np.allclose(tips[0], tips[1], atol=2e-3)


@pytest.mark.parametrize("solid", [True, False])
def test_solid_distractors_stop_the_ball_and_visual_ones_do_not(solid: bool) -> None:
    from sim import World
    from sim.looks import LookRandomizer
    from sim.randomization import PRESETS

    with World(AIM_SCENE) as world:
        looks = LookRandomizer(world, PRESETS["full"], solid_distractors=solid)
        size = looks.stager.sizes[0]
        world.set_base_pose("distractor_box0", np.array([0.75, 0.0, AIM_SCENE.table.top_z + size]))
        world.reset_ball(np.array([0.62, 0.0, AIM_SCENE.ball_start_xyz[2]]))
        world.set_velocity("ball", np.array([0.8, 0.0, 0.0]))
        world.step(120)
        passed = world.position("ball")[0] > 0.75
    assert passed != solid


def test_the_aim_levels_distractors_are_solid_and_keep_clear_of_the_strike_corridor() -> None:
    from sim.randomization import PRESETS
    from sim.sampling import clear_of_segments

    env = rl.BucketStrikeEnv(rl.env_config_for("BucketStrikeAim-Detector-v0"), task=AimTask, looks=PRESETS["full"])
    placed = 0
    try:
        assert env.looks.stager is not None and env.task.solid_distractors
        for seed in range(60):
            env.reset(seed=seed)
            corridor = env.task.corridor()
            for name, size in [(f"distractor_{s}{i}", env.looks.stager.sizes[i])
                               for i in env.looks.stager.sizes for s in ("box", "sphere")]:
                p = env.world.position(name)
                if p[2] > AIM_SCENE.table.top_z - 0.1:  # on the table, not parked
                    placed += 1
                    assert clear_of_segments(p[:2], size, corridor, 0.06 - 1e-9)
    finally:
        env.close()
    assert placed > 20
    assert not rl.task_for("BucketStrike-Detector-v0").solid_distractors
