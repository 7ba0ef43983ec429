"""The pixels source (rl.perception.pixels): the frame itself and the arm's slots, a CNN policy
on them trained by `rl train`, saved without pickle and loaded back to act as SB3's own."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from armstrike import UserError
from rl import ENV_IDS
from rl.perception.pixels import ARM_KEY, PIXELS_KEY
from rl.policies import load_policy, save_policy
from rl.policies.format.files import read_policy
from rl.policies.format.normalization import check_normalization
from rl.spec import resolve_spec
from rl.training.config import TrainArgs
from rl.vec.factory import make_env

PIXELS = "BucketStrikeAim-Pixels-v0"


def test_the_pixels_id_shows_the_frame_and_the_arm_and_not_the_ball() -> None:
    assert PIXELS in ENV_IDS
    env, oracle = make_env(resolve_spec(PIXELS, pixels_px=48)), make_env(resolve_spec("BucketStrikeAim-Oracle-v0"))
    try:
        layout = env.unwrapped.task.layout
        for seed in (1, 2):
            obs, info = env.reset(seed=seed)
            vec, _ = oracle.reset(seed=seed)
            assert set(obs) == {PIXELS_KEY, ARM_KEY} and env.observation_space.contains(obs)
            assert obs[PIXELS_KEY].shape == (3, 48, 48) and obs[PIXELS_KEY].dtype == np.uint8
            assert np.array_equal(obs[PIXELS_KEY], env.unwrapped.render_frame(px=48).transpose(2, 0, 1))
            assert np.array_equal(obs[ARM_KEY], np.r_[vec[layout.tip], vec[layout.lag]].astype(np.float32))
            assert info["ball_found"]  # what the oracle's sensor says: nothing is estimated
        first = env.reset(seed=1)[0][PIXELS_KEY]
        assert not np.array_equal(first, env.reset(seed=2)[0][PIXELS_KEY])  # the ball is in the frame only
    finally:
        env.close()
        oracle.close()


@pytest.mark.parametrize("options", [["--algo", "sac"], ["--warm-start", "striker"], ["--noise.ball-sigma-m", "0.001"],
                                     ["--detector", "colour"]])
def test_training_from_pixels_refuses_what_acts_on_estimates(options: list[str]) -> None:
    kwargs: dict = {}
    for flag, value in zip(options[::2], options[1::2], strict=True):
        name = flag.removeprefix("--").replace("-", "_")
        if name.startswith("noise."):
            from rl.perception.config import EstimateNoise

            kwargs["noise"] = EstimateNoise(ball_sigma_m=float(value))
        else:
            kwargs[name] = value
    with pytest.raises(UserError, match="pixels|Pixels"):
        TrainArgs(env=PIXELS, **kwargs)


def test_the_frame_side_is_checked_where_it_is_given() -> None:
    from rl.perception.pixels import MIN_PX

    with pytest.raises(UserError, match="--pixels-px 35"):
        TrainArgs(env=PIXELS, pixels_px=MIN_PX - 1)
    with pytest.raises(UserError, match="--pixels-px does nothing"):
        TrainArgs(env="BucketStrikeAim-Oracle-v0", pixels_px=MIN_PX)
    with pytest.raises(UserError, match="pixels_px=35"):
        make_env(resolve_spec(PIXELS, pixels_px=MIN_PX - 1))


def test_a_cnn_policy_saved_without_pickle_acts_as_sb3s_own_load(tmp_path: Path) -> None:
    spec = resolve_spec(PIXELS, pixels_px=36)
    venv = VecNormalize(DummyVecEnv([lambda: make_env(spec)]), norm_obs_keys=[ARM_KEY], gamma=0.98)
    model = PPO("MultiInputPolicy", venv, n_steps=32, batch_size=16, n_epochs=1, seed=3, device="cpu",
                policy_kwargs={"net_arch": [8]})
    model.learn(64)
    zip_path = tmp_path / "model.zip"
    model.save(zip_path)
    json_path = save_policy(model, zip_path, 1.0)
    meta = json.loads(json_path.read_text())
    assert meta["policy_class"] == "MultiInputActorCriticPolicy" and meta["features_extractor"] == "CombinedExtractor"
    assert meta["tensor_aliases"]  # the CNN the actor and the critic share, stored once
    assert meta["observation_space"]["spaces"][PIXELS_KEY]["low"] == 0  # a frame's bounds, once each
    assert meta["obs_normalization"]["norm_obs_keys"] == [ARM_KEY]
    ours = load_policy(json_path)
    assert ours.policy.observation_space == venv.observation_space
    rng = np.random.default_rng(0)
    obs = {PIXELS_KEY: rng.integers(0, 256, (6, 3, 36, 36), dtype=np.uint8),
           ARM_KEY: rng.uniform(-0.5, 0.5, (6, 6)).astype(np.float32)}
    expected, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    got, _ = ours.predict(obs, deterministic=True)
    assert np.array_equal(got, expected)
    venv.close()

    meta, tensors = read_policy(json_path)
    meta["obs_normalization"]["norm_obs_keys"] = ["ball"]
    with pytest.raises(UserError, match="norm_obs_keys"):
        check_normalization(meta, tensors, "model.json")


def test_rl_train_trains_from_pixels_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rl.cli import main

    out = tmp_path / "px"
    common = ["--env", PIXELS, "--n-envs", "2", "--ppo.n-steps", "16", "--ppo.batch-size", "16", "--ppo.n-epochs",
              "1", "--eval-freq", "32", "--eval-episodes", "1", "--checkpoint-freq", "32", "--vec", "dummy",
              "--no-progress"]
    assert main(["train", *common, "--total-timesteps", "32", "--out", str(out), "--pixels-px", "36"]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["perception"]["source"] == "pixels" and cfg["perception"]["pixels_px"] == 36
    assert "windowed" not in capsys.readouterr().out  # nothing was perceived
    assert main(["train", "--resume", str(out), "--total-timesteps", "64", "--no-progress"]) == 0
    policy = load_policy(out / "model.json")
    assert policy.num_timesteps == 64
    env = gym.wrappers.TimeLimit(make_env(resolve_spec(PIXELS, pixels_px=36)), 5)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs, deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
    env.close()

    # the level report plays it in pixels mode, its own row, beside the striker from the state
    report = tmp_path / "report"
    words = ["level-report", "--episodes", "2", "--tolerance-episodes", "0", "--ys", "0.005", "--n-envs", "1",
             "--pixels-policies", str(out), "--no-progress"]
    assert main([*words, "--out", str(tmp_path / "no")]) == 2  # not the run's frame side
    assert "--pixels-px 36" in capsys.readouterr().err and not (tmp_path / "no").exists()
    assert main([*words, "--pixels-px", "36", "--out", str(report)]) == 0
    m = json.loads((report / "metrics.json").read_text())
    assert m["modes"] == ["oracle", "pixels"] and set(m["pooled"]["ppo from pixels"]) == {"pixels"}
    assert m["pooled"]["ppo from pixels"]["pixels"][0]["episodes"] == 2
    assert "pixels" not in m["pooled"]["scripted striker"]
    assert m["learning_groups"] == {"ppo from pixels": ["ppo from pixels seed 0"]}
    assert "| ppo from pixels | - |" in (report / "report.md").read_text()
