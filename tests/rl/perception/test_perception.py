"""One perception path: sources, the last-estimate filter, the look randomiser's choice."""

from __future__ import annotations

import numpy as np
import pytest

from rl import EnvConfig
from rl.env.observation import PAPER_LAYOUT
from rl.perception.colour_detector import COLOUR_PRESET
from rl.perception.core import DetectorSource, Job, OracleSource, Perception, View, nominal_priors
from rl.spec import resolve_spec
from rl.vec.factory import make_env
from sim import SceneConfig
from tests.rl.conftest import BlindToBall, colour_detector, perceived


def _view(x: float) -> View:
    return View(np.array([x, 0.0, 0.0]), np.array([0.97, 0.0, -0.04]))


def test_jobs_are_filled_in_order_with_one_source_call() -> None:
    calls = []

    class Counting(OracleSource):
        def estimate(self, views):  # noqa: ANN001, ANN202
            calls.append(len(views))
            return super().estimate(views)

    p = Perception(Counting(), PAPER_LAYOUT, nominal_priors(SceneConfig()), n_envs=2)
    obs = np.zeros((3, PAPER_LAYOUT.size), np.float32)
    est = p.apply(obs, [Job(0, 0, _view(0.7)), Job(1, 1, None), Job(2, 0, _view(0.6), new_episode=True)])
    assert calls == [2]  # the two views in one call; the job without one keeps env 1's prior
    assert [e.ball_xyz_world[0] for e in est] == pytest.approx([0.7, 0.8, 0.6])
    assert [e.ball_found for e in est] == [True, False, True]
    np.testing.assert_allclose(obs[:, PAPER_LAYOUT.ball][:, 0], [0.7, 0.8, 0.6], atol=1e-6)


def test_a_miss_keeps_the_last_estimate_until_the_next_episode() -> None:
    det = colour_detector()
    env = perceived(EnvConfig(), det, source="detector")
    obs, info = env.reset(seed=0, options={"ball_y_m": 0.05})
    seen = obs[PAPER_LAYOUT.ball].copy()
    env.close()
    p = Perception(DetectorSource(BlindToBall()), PAPER_LAYOUT, nominal_priors(SceneConfig()))
    p.filters[0].ball_xyz = seen.astype(float)
    rgb = np.zeros((128, 128, 3), np.uint8)
    cam = SceneConfig().camera
    est = p.apply(np.zeros((1, 18), np.float32), [Job(0, 0, View(seen, seen, rgb, cam.K, cam.T_cam_world))])[0]
    assert not est.ball_found
    np.testing.assert_allclose(est.ball_xyz_world, seen)


def test_the_colour_stand_in_needs_its_preset() -> None:
    def found(appearance: str) -> float:
        env = perceived(EnvConfig(appearance=appearance), colour_detector(), source="detector")
        hits = []
        for seed in range(30):
            obs, info = env.reset(seed=seed)
            close = np.linalg.norm(obs[PAPER_LAYOUT.ball] - env.unwrapped.world.position("ball")) < 0.005
            hits.append(info["ball_found"] and close)
        env.close()
        return float(np.mean(hits))

    assert found(COLOUR_PRESET) == 1.0
    assert found("full") < 0.9  # textures, random colours and light: thresholds fail


def test_a_perceiving_env_never_shows_the_simulators_state() -> None:
    env = perceived(EnvConfig(appearance=COLOUR_PRESET), BlindToBall(), source="detector")
    try:
        obs, info = env.reset(seed=0, options={"ball_y_m": 0.09})
        prior_ball, _ = nominal_priors(env.unwrapped.scene)
        np.testing.assert_allclose(obs[PAPER_LAYOUT.ball], prior_ball, atol=1e-7)  # not (0.8, 0.09)
        assert info["detected"] and not info["ball_found"] and "sight" not in info
    finally:
        env.close()


def test_a_sensed_env_hands_its_frame_over_in_the_info() -> None:
    env = make_env(resolve_spec(EnvConfig(), "colour", source="detector"), batched=True)
    try:
        _, info = env.reset(seed=0)
        cam, view = env.unwrapped.camera, info["sight"].view
        assert view.rgb.shape == (128, 128, 3) and np.allclose(view.K, cam.K)
        assert view.window is None and info["detected"]
        np.testing.assert_array_equal(info["sight"].tip_xyz, env.unwrapped.robot.tip_xyz())
    finally:
        env.close()


def test_rewriting_the_estimate_keeps_every_other_slot() -> None:
    from rl.env.observation import ObservationLayout

    wide = ObservationLayout(size=21)  # a task with three slots of its own after the paper's 18
    obs = wide.build(np.array([0.8, 0, 0]), np.array([0.5, 0, 0.2]), np.array([0.97, 0, -0.04]),
                     np.array([0.5, 0, 0.2]))
    obs[18:] = [0.1, -0.2, 0.3]
    out = wide.with_estimate(obs, np.array([0.7, 0.05, 0]), np.array([1.0, 0.02, -0.04]))
    np.testing.assert_allclose(out[18:], [0.1, -0.2, 0.3], atol=1e-7)
    np.testing.assert_array_equal(out[wide.lag], obs[wide.lag])
    np.testing.assert_allclose(out[wide.ball_to_tip], [0.2, 0.05, -0.2], atol=1e-6)
