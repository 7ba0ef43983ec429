"""Perception as a wrapper of one env: detection, misses, the frame schedule, looks, noise, latency, calibration."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rl
from armstrike import UserError
from rl import EnvConfig
from rl.env.observation import AIM_LAYOUT, PAPER_LAYOUT
from rl.perception.config import EstimateNoise
from rl.perception.noise import EstimateNoiser
from rl.spec import resolve_spec
from rl.vec.factory import make_env
from tests.rl.conftest import BlindToBall, CountingDetector, colour_detector, perceived

AIM = "BucketStrikeAim-Oracle-v0"
BALL, BUCKET = PAPER_LAYOUT.ball, PAPER_LAYOUT.bucket


def test_detector_mode_observes_the_ball_within_a_few_millimetres() -> None:
    env = perceived(EnvConfig(), colour_detector(), source="detector")
    obs, info = env.reset(seed=0, options={"ball_y_m": 0.04})
    ball, bucket, _ = env.unwrapped.truth()
    assert info["ball_found"] and info["bucket_found"]
    assert np.linalg.norm(obs[BALL] - ball) < 0.005
    assert np.linalg.norm(obs[BUCKET][:2] - bucket[:2]) < 0.02  # walls seen in perspective
    env.close()


def test_a_detector_miss_keeps_the_last_estimate_and_is_flagged() -> None:
    blind = BlindToBall()
    env = perceived(EnvConfig(), blind, source="detector")
    obs, info = env.reset(seed=0, options={"ball_y_m": 0.05})
    assert not info["ball_found"] and info["bucket_found"]
    np.testing.assert_allclose(obs[BALL], env.unwrapped.scene.ball_start_xyz, atol=1e-9)  # the prior
    for _ in range(5):
        obs, _, _, _, info = env.step(np.array([0.5, 0.2, -0.5], np.float32))
        assert not info["ball_found"] and np.all(np.isfinite(obs))
    assert blind.calls == 6
    env.close()


def test_in_process_detection_runs_at_resets_and_every_kth_step() -> None:
    det = CountingDetector()
    env = perceived(EnvConfig(), det, source="detector", detect_every=3)
    _, info = env.reset(seed=0)
    assert info["detected"] and det.frames == 1
    seen = [env.step(np.zeros(3, np.float32))[4]["detected"] for _ in range(6)]
    assert seen == [False, False, True, False, False, True] and det.frames == 3
    env.close()


def test_full_randomisation_changes_look_and_camera_each_episode_not_physics() -> None:
    env = make_env(resolve_spec(EnvConfig(appearance="full"), "colour", source="detector"), batched=True)
    try:
        _, a = env.reset(seed=0, options={"ball_y_m": 0.0})
        ball_a = env.unwrapped.world.position("ball")
        _, b = env.reset(seed=1, options={"ball_y_m": 0.0})
        assert not np.array_equal(a["sight"].view.rgb, b["sight"].view.rgb)
        assert not np.allclose(a["sight"].view.T_cam_world, b["sight"].view.T_cam_world)
        np.testing.assert_allclose(env.unwrapped.world.position("ball"), ball_a)
        # Visual-only extras never touch the ball: it stays put while the arm waits.
        for _ in range(20):
            env.step(np.zeros(3, dtype=np.float32))
        np.testing.assert_allclose(env.unwrapped.world.position("ball"), ball_a, atol=1e-4)  # settles 10 um
    finally:
        env.close()


def test_injected_bias_and_noise_are_seeded_and_absent_when_zero() -> None:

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


def test_the_gaussian_models_draws_are_unchanged_by_the_quantile_parts() -> None:
    """A model of figures alone draws exactly as it always has (a trained chain's noise replays)."""
    model = EstimateNoise(ball_bias_m=0.001, ball_sigma_m=0.0002, bucket_bias_m=0.0015, bucket_sigma_m=0.0004)
    noiser = EstimateNoiser(model)
    noiser.reset(np.random.default_rng(3))
    got = [noiser(np.zeros(3), np.ones(3)) for _ in range(3)]
    rng = np.random.default_rng(int(np.random.default_rng(3).integers(2**63)))  # the draws, by hand
    angles = rng.uniform(0.0, 2.0 * np.pi, 2)
    bias = np.stack([np.cos(angles), np.sin(angles), np.zeros(2)], axis=1) * np.array([[0.001], [0.0015]])
    for ball, bucket in got:
        jitter = rng.normal(size=(2, 3)) * np.array([[0.0002, 0.0002, 0.0], [0.0004, 0.0004, 0.0]])
        assert np.allclose(ball, bias[0] + jitter[0]) and np.allclose(bucket, 1.0 + bias[1] + jitter[1])


def test_quantile_lengths_draw_the_measured_distribution() -> None:
    # the offset's length uniform on [0, 4] mm; each observation 1 mm from it; the bucket untouched
    noiser = EstimateNoiser(EstimateNoise(ball_bias_quantiles_m=(0.0, 0.002, 0.004),
                                          ball_jitter_quantiles_m=(0.001, 0.001)))
    rng = np.random.default_rng(0)
    lengths, about = [], []
    for _ in range(2000):
        noiser.reset(rng)
        first, bucket = noiser(np.zeros(3), np.zeros(3))
        second, _ = noiser(np.zeros(3), np.zeros(3))
        bias = noiser._bias[0]
        lengths.append(np.linalg.norm(bias))
        about += [np.linalg.norm(first - bias), np.linalg.norm(second - bias)]
        assert first[2] == 0.0 and not bucket.any()
    assert np.mean(lengths) == pytest.approx(0.002, rel=0.05) and max(lengths) <= 0.004
    assert np.percentile(lengths, 90) == pytest.approx(0.0036, rel=0.05)
    assert np.allclose(about, 0.001)


def test_the_model_scales_and_rejects_bad_quantiles() -> None:
    model = EstimateNoise(ball_bias_m=0.001, bucket_jitter_quantiles_m=[0.0, 0.002])  # a JSON list
    assert model.bucket_jitter_quantiles_m == (0.0, 0.002) and hash(model) and model.active
    assert model.scaled(3) == EstimateNoise(ball_bias_m=0.003, bucket_jitter_quantiles_m=(0.0, 0.006))
    assert EstimateNoise(ball_bias_quantiles_m=(0.0, 0.0)).active is False
    assert model.describe() == ("ball offset 1.000 mm, sigma 0.000 mm; bucket offset 0.000 mm, error median "
                                "1.000 mm, largest 2.000")
    for bad, needle in (((0.002, 0.001), "ascending"), ((0.001,), "at least two"), ((0.0, 0.5), "[0, 0.1]")):
        with pytest.raises(UserError, match=needle):
            EstimateNoise(ball_bias_quantiles_m=bad).check("--noise")
    with pytest.raises(UserError, match="--noise.ball-bias-quantiles-m"):
        EstimateNoise(ball_bias_quantiles_m=(0.2, 0.3)).check("--noise")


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
        env = perceived("BucketStrikeAim-Detector-v0", Recording(), looks=PRESETS["full"], calibration=calibration)
        try:
            env.reset(seed=1)
            K, T = seen[-1]
            base = env.unwrapped
            assert not np.allclose(base.camera.T_cam_world, base.base_camera.T_cam_world)  # the camera jittered
            told = base.base_camera if calibration == "nominal" else base.camera
            assert np.allclose(K, told.K) and np.allclose(T, told.T_cam_world)
        finally:
            env.close()
    assert rl.perception_config_for("BucketStrikeAim-Detector-v0").calibration == "scene"
    assert rl.perception_config_for("BucketStrike-Detector-v0").calibration == "frame"
