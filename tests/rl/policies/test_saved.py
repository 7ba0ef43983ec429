"""rl.policies.format: a PPO policy saved as safetensors plus JSON acts as SB3's own load of its
zip does, loads without unpickling, and refuses files that are not what the JSON says."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from armstrike import UserError
from rl.policies import load_policy, policy_for, save_policy


class _Box(gym.Env):
    """A tiny env with BucketStrike's kind of spaces: bounded Box observations and actions."""

    observation_space = gym.spaces.Box(-2.0, 2.0, (5,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        return self.observation_space.sample(), -float(np.abs(action).sum()), False, False, {}


def _model(tmp_path: Path, **policy_kwargs: object) -> tuple[PPO, Path]:
    """A PPO model trained a little, with weights no fresh start has, and its zip."""
    model = PPO("MlpPolicy", _Box(), n_steps=32, batch_size=16, n_epochs=1, seed=3, device="cpu",
                policy_kwargs={"net_arch": [8, 8], "log_std_init": -0.3, **policy_kwargs})
    model.learn(64)
    with torch.no_grad():
        model.policy.action_net.bias.copy_(torch.tensor([0.7, -1.4]))  # one action clipped at -1
    zip_path = tmp_path / "model.zip"
    model.save(zip_path)
    save_policy(model, zip_path, 1.0)
    return model, zip_path


@pytest.mark.parametrize("activation", [None, torch.nn.ReLU])
def test_the_saved_policy_acts_as_sb3s_own_load(tmp_path: Path, activation: type | None) -> None:
    _, zip_path = _model(tmp_path, **({"activation_fn": activation} if activation else {}))
    sb3, ours = PPO.load(zip_path, device="cpu"), load_policy(zip_path.with_suffix(".json"))
    obs = np.random.default_rng(0).uniform(-2, 2, (200, 5)).astype(np.float32)
    a_sb3, _ = sb3.predict(obs, deterministic=True)
    a_ours, _ = ours.predict(obs, deterministic=True)
    assert a_ours.dtype == a_sb3.dtype and np.array_equal(a_ours, a_sb3)
    assert (a_ours[:, 1] == -1).any()  # the clipping to the action space is SB3's too
    assert np.array_equal(ours.predict(obs[0], deterministic=True)[0], sb3.predict(obs[0], deterministic=True)[0])
    assert ours.num_timesteps == sb3.num_timesteps == 64
    assert type(ours.policy.mlp_extractor.policy_net[1]) is (activation or torch.nn.Tanh)


def test_the_json_describes_the_policy_and_holds_no_nan(tmp_path: Path) -> None:
    _, zip_path = _model(tmp_path)
    text = zip_path.with_suffix(".json").read_text()
    meta = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in the policy JSON"))
    assert meta["policy_class"] == "ActorCriticPolicy" and meta["policy_kwargs"]["net_arch"] == [8, 8]
    assert meta["policy_kwargs"]["activation_fn"] == "Tanh" and meta["policy_kwargs"]["log_std_init"] == -0.3
    assert meta["observation_space"]["shape"] == [5] and meta["action_space"]["high"] == [1.0, 1.0]
    assert meta["obs_normalization"] is None and meta["weights"] == "model.safetensors"


def test_loading_unpickles_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _, zip_path = _model(tmp_path)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("unpickled")

    monkeypatch.setattr(torch, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    zip_path.unlink()  # the zip is not even read
    assert load_policy(zip_path).predict(np.zeros(5, np.float32), deterministic=True)[0].shape == (2,)


def test_weights_that_are_not_the_jsons_are_refused(tmp_path: Path) -> None:
    _, zip_path = _model(tmp_path)
    weights = zip_path.with_suffix(".safetensors")
    weights.write_bytes(weights.read_bytes()[:-1] + b" ")
    with pytest.raises(UserError, match="SHA-256"):
        load_policy(zip_path)


def test_a_zip_with_no_json_beside_it_needs_allow_pickle(tmp_path: Path) -> None:
    model, zip_path = _model(tmp_path)
    zip_path.with_suffix(".json").unlink()
    with pytest.raises(UserError, match="--allow-pickle"):
        policy_for(zip_path)
    assert policy_for(zip_path, allow_pickle=True).num_timesteps == model.num_timesteps
