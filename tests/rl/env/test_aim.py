"""The ``aim`` level: its scene, physics, observation, striker, baselines and landing model."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import rl
from rl.env.config import env_config_from_dict
from rl.env.observation import AIM_LAYOUT
from rl.env.tasks import AimTask
from rl.policies.aim_striker import DEFAULT_MODEL_PATH, AimStriker, LandingModel, geometry_key
from rl.policies.baselines import NoAimPusher, RandomPolicy
from sim import SceneConfig
from sim.levels import AIM_SCENE, AimScene

AIM = "BucketStrikeAim-Oracle-v0"


@pytest.fixture
def env():  # noqa: ANN201
    e = gym.make(AIM)
    yield e
    e.close()


def _episode(env, policy, options) -> dict:  # noqa: ANN001
    obs, _ = env.reset(seed=0, options=options)
    for _ in range(env.unwrapped.config.max_steps):
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        if term or trunc:
            return info
    return info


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
    soft = _episode(env, AimStriker(n, dt, speed_mps=0.3), options)
    hard = _episode(env, AimStriker(n, dt, speed_mps=1.6), options)
    good = _episode(env, AimStriker(n, dt, LandingModel.load()), options)
    assert soft["contact"] and hard["contact"] and not soft["is_success"] and not hard["is_success"]
    assert good["is_success"]
    assert soft["ball_final_xyz"][0] < 1.06 < hard["ball_final_xyz"][0]


def test_the_pusher_ignores_the_bucket_and_random_actions_do_not_score(env) -> None:  # noqa: ANN001
    base = env.unwrapped
    pusher = NoAimPusher(base.robot.config.action_scale_m, base.robot.control_dt_s, speed_mps=0.8)
    ball = np.array([0.7, 0.0, 0.0])
    for bucket in ([1.05, 0.2, -0.08], [1.05, -0.2, -0.08]):
        assert np.allclose(pusher.direction(ball, np.array(bucket)), [1.0, 0.0, 0.0])
    wide = _episode(env, pusher, {"ball_xy": (0.7, 0.0), "bucket_xy": (1.05, 0.2)})
    assert wide["contact"] and not wide["is_success"] and abs(wide["ball_final_xyz"][1]) < 0.05
    a, _ = RandomPolicy(seed=1).predict(np.zeros((4, 21)))
    assert a.shape == (4, 3) and np.abs(a).max() <= 1.0 and len(np.unique(a)) == 12


def test_the_committed_landing_model_was_fitted_on_this_geometry() -> None:
    model = LandingModel.load(DEFAULT_MODEL_PATH)
    key = geometry_key(AIM_SCENE, rl.env_config_for(AIM).robot)
    assert model.geometry == key, "the aim level's geometry changed: refit with `python -m rl scan`"
    moved = replace(AIM_SCENE, bucket=replace(AIM_SCENE.bucket, inner_half_extent=0.04))
    assert geometry_key(moved, rl.env_config_for(AIM).robot) != key
    assert model.rms_m < 0.015 and model.points >= 300


def test_the_model_speed_grows_with_the_distance() -> None:
    model = LandingModel.load()
    near = model.speed_for(np.array([0.80, 0.0]), np.array([1.0, 0.0]))
    far = model.speed_for(np.array([0.62, 0.0]), np.array([1.10, 0.0]))
    assert model.speed_range_mps[0] < near < far < model.speed_range_mps[1]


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


def test_injected_bias_and_noise_are_seeded_and_absent_when_zero() -> None:
    from rl.env.config import EstimateNoise

    truth = gym.make(AIM)
    biased = gym.make(AIM, noise=EstimateNoise(ball_bias_m=0.02))
    noisy = gym.make(AIM, noise=EstimateNoise(bucket_sigma_m=0.005))
    try:
        o0, _ = truth.reset(seed=5)
        o1, _ = biased.reset(seed=5)
        assert np.allclose(o0[AIM_LAYOUT.tip], o1[AIM_LAYOUT.tip])
        assert np.linalg.norm((o1 - o0)[AIM_LAYOUT.ball]) == pytest.approx(0.02, abs=1e-6)  # exactly the bias
        assert np.allclose(o0[AIM_LAYOUT.bucket], o1[AIM_LAYOUT.bucket])
        assert np.allclose(biased.reset(seed=5)[0], o1)  # the same seed, the same error
        steps = [noisy.reset(seed=5)[0]] + [noisy.step(np.zeros(3, np.float32))[0] for _ in range(3)]
        bucket = np.array([s[AIM_LAYOUT.bucket] for s in steps])
        assert np.all(np.std(bucket[:, :2], axis=0) > 1e-4) and np.ptp(bucket[:, 2]) == 0.0
        assert np.allclose(truth.reset(seed=5)[0], o0)  # no noise: nothing changed
    finally:
        for e in (truth, biased, noisy):
            e.close()


def test_one_frame_of_latency_shows_the_previous_state() -> None:
    env = gym.make(AIM, latency_frames=1)
    try:
        obs, _ = env.reset(seed=0)
        start = obs[AIM_LAYOUT.ball].copy()
        world = env.unwrapped.world
        moved = world.position("ball") + np.array([0.0, 0.05, 0.0])
        world.reset_ball(moved)
        first = env.step(np.zeros(3, np.float32))[0]
        second = env.step(np.zeros(3, np.float32))[0]
        assert np.allclose(first[AIM_LAYOUT.ball], start)  # still the frame before the move
        assert np.allclose(second[AIM_LAYOUT.ball], moved, atol=1e-3)
    finally:
        env.close()


def test_nominal_calibration_hands_the_detector_the_rigs_camera_not_the_episodes() -> None:
    from sim.randomization import PRESETS
    from tests.rl.conftest import colour_detector, perceived

    seen = []

    class Recording:
        def __init__(self) -> None:
            self.inner = colour_detector()

        def detect_batch(self, rgbs, Ks, Ts):  # noqa: ANN001, ANN201
            seen.append((np.array(Ks[0]), np.array(Ts[0])))
            return self.inner.detect_batch(rgbs, Ks, Ts)

    for calibration in ("frame", "nominal"):
        cfg = replace(rl.env_config_for("BucketStrikeAim-Detector-v0"), calibration=calibration)
        env = perceived(cfg, Recording(), looks=PRESETS["full"])
        try:
            env.reset(seed=1)
            K, T = seen[-1]
            base = env.unwrapped
            assert not np.allclose(base.camera.T_cam_world, base.base_camera.T_cam_world)  # the camera jittered
            told = base.base_camera if calibration == "nominal" else base.camera
            assert np.allclose(K, told.K) and np.allclose(T, told.T_cam_world)
        finally:
            env.close()
    assert rl.env_config_for("BucketStrikeAim-Detector-v0").calibration == "nominal"
    assert rl.env_config_for("BucketStrike-Detector-v0").calibration == "frame"


@pytest.mark.slow
def test_the_level_report_holds_every_baseline_both_protocols_and_the_curves(tmp_path) -> None:  # noqa: ANN001
    import json

    from rl.cli import main
    from tests.rl.test_cli import _train

    run = tmp_path / "run"
    assert _train(run, "--env", AIM) == 0
    out = tmp_path / "report"
    checkpoint = sorted((run / "checkpoints").glob("ppo_*_steps.zip"))[0]  # a run still training
    assert main(["level-report", "--runs", str(run), "--fig9-runs", str(checkpoint), "--detector", "colour",
                 "--episodes", "3", "--tolerance-episodes", "2", "--error-episodes", "3", "--ys", "0.005",
                 "--biases-mm", "0", "30", "--sigmas-mm", "0", "--n-envs", "1", "--out", str(out),
                 "--no-progress"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert {"random", "scripted striker", "ppo", "ppo (Fig. 9 training)"} <= set(m["pooled"])
    assert any(k.startswith("no-aim pusher") for k in m["pooled"]) and len(m["pusher_speeds"]) == 3
    assert m["pooled"]["scripted striker"]["oracle"]["episodes"] == 3
    rnd = m["pooled"]["random"]["oracle"]
    assert sum(rnd["failures"].values()) == rnd["episodes"] - rnd["successes"]
    assert set(m["pooled"]["ppo"]) == {"oracle", "detector"} and "gap_points" in m
    assert set(m["pooled"]["ppo (Fig. 9 training)"]) == {"oracle"}
    assert m["detector_error"]["ball"]["n"] >= 1
    assert [r["mm"] for r in m["tolerance"]["bias"]["scripted striker"]] == [0.0, 30.0]
    assert [t["timesteps"] for t in m["training"]] == [256, int(checkpoint.stem.split("_")[1])]
    text = (out / "report.md").read_text()
    assert "Our protocol" in text and "y grid" in text and "How PPO was trained" in text
    assert (out / "tolerance.png").is_file() and (out / "success_vs_y.png").is_file()
    assert set(m["learning"]) == {"seed 0", "Fig. 9 training, seed 0"}  # both from the one run
    assert m["learning"]["seed 0"]["eval_steps"] == [128.0, 256.0]
    assert "PPO through training" in text and (out / "learning.png").is_file()
    assert "How the episodes failed" in text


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
    from sim.randomization import PRESETS, clear_of_segments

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


@pytest.mark.slow
def test_the_scan_refits_a_model_the_striker_can_use_and_writes_the_tolerance(tmp_path) -> None:  # noqa: ANN001
    import json

    from rl.cli import main

    model = tmp_path / "landing.json"
    assert main(["scan", "--strikes", "40", "--model", str(model), "--episodes", "2", "--n-envs", "1",
                 "--speed-scales", "1.0", "1.6", "--angles-deg", "0", "8", "--out", str(tmp_path / "scan")]) == 0
    fitted = LandingModel.load(model)
    assert fitted.geometry == LandingModel.load().geometry and fitted.points >= 20
    assert abs(fitted.speed_for(np.array([0.7, 0.0]), np.array([1.05, 0.0]))
               - LandingModel.load().speed_for(np.array([0.7, 0.0]), np.array([1.05, 0.0]))) < 0.15
    tol = json.loads((tmp_path / "scan" / "tolerance.json").read_text())
    assert [r["value"] for r in tol["curves"]["speed_scale"]] == [1.0, 1.6]
    assert (tmp_path / "scan" / "tolerance.png").is_file() and (tmp_path / "scan" / "landing.csv").is_file()
    assert main(["scan", "--strikes", "5", "--model", str(model)]) == 2  # one error line
