"""``rl train --normalize``: VecNormalize's statistics saved with every policy (no pickle),
applied wherever it is evaluated, and carried by a resume and by --init-from."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from armstrike import UserError
from rl.cli import main
from rl.policies.action_curve import action_curve
from rl.policies.format import load_policy, read_policy
from rl.training.export import export_policy
from rl.training.run import load_run_config

TINY = ["--env", "BucketStrikeAim-Oracle-v0", "--recipe", "none", "--n-envs", "2", "--vec", "dummy", "--eval-freq", "64",
        "--eval-episodes", "1", "--checkpoint-freq", "64", "--no-progress", "--ppo.n-steps", "32",
        "--ppo.batch-size", "32", "--ppo.n-epochs", "1", "--ppo.net-arch", "8"]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("norm") / "run"
    assert main(["train", *TINY, "--normalize", "obs_reward", "--total-timesteps", "128", "--out", str(out)]) == 0
    return out


def test_the_saved_policy_normalises_as_training_did(run: Path) -> None:
    from stable_baselines3 import PPO

    meta, tensors = read_policy(run / "model.zip")
    norm = meta["obs_normalization"]
    assert norm["kind"] == "VecNormalize" and norm["norm_obs"] and norm["norm_reward"] and norm["obs_count"] > 100
    mean, var = tensors["obs_rms.mean"].numpy(), tensors["obs_rms.var"].numpy()
    assert mean.shape == (21,) and np.all(var >= 0) and np.any(mean != 0)
    saved = load_policy(run / "model.zip")
    model = PPO.load(run / "model.zip", device="cpu")  # the test's own file: unpickling is fine here
    obs = np.random.default_rng(0).uniform(-0.5, 0.5, (5, 21)).astype(np.float32)
    by_hand = np.clip((obs - mean) / np.sqrt(var + norm["epsilon"]), -norm["clip_obs"], norm["clip_obs"])
    np.testing.assert_allclose(saved.predict(obs, deterministic=True)[0],
                               model.predict(by_hand.astype(np.float32), deterministic=True)[0], atol=1e-5)
    # without the statistics the same weights act differently: the normalisation matters
    assert not np.allclose(saved.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_a_resume_carries_the_statistics_on(run: Path, tmp_path: Path) -> None:
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    before = read_policy(copy / "model.zip")[0]["obs_normalization"]["obs_count"]
    assert main(["train", "--resume", str(copy), "--total-timesteps", "192", "--vec", "dummy", "--no-progress"]) == 0
    after = read_policy(copy / "model.zip")[0]["obs_normalization"]["obs_count"]
    assert after == pytest.approx(before + 64, abs=2)  # went on counting, not from zero


def test_init_from_a_normalised_run_needs_normalize(run: Path, tmp_path: Path, capsys) -> None:
    assert main(["train", *TINY, "--init-from", str(run), "--total-timesteps", "64", "--out",
                 str(tmp_path / "off")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pass --normalize obs_reward" in err[0], err
    out = tmp_path / "on"
    assert main(["train", *TINY, "--normalize", "obs_reward", "--init-from", str(run), "--total-timesteps", "64",
                 "--out", str(out)]) == 0
    start = read_policy(run / "model.zip")[0]["obs_normalization"]["obs_count"]
    assert read_policy(out / "model.zip")[0]["obs_normalization"]["obs_count"] > start


def test_the_spread_floor_goes_with_the_run_and_its_policy(run: Path, tmp_path: Path) -> None:
    # a new run records the floor it used, and its policy saves it as VecNormalize's epsilon
    assert load_run_config(run)["args"]["obs_std_floor"] == 0.01
    assert read_policy(run / "model.zip")[0]["obs_normalization"]["epsilon"] == pytest.approx(1e-4)
    # a slot that never varied (the ball's height) takes a millimetre's error as a tenth of a spread, not the clip
    meta, tensors = read_policy(run / "model.zip")
    var = float(tensors["obs_rms.var"].numpy()[2])
    assert var < 1e-6
    normalizer = load_policy(run / "model.zip").normalizer
    obs = tensors["obs_rms.mean"].numpy().astype(np.float32)[None].copy()
    obs[0, 2] += 0.001
    assert normalizer(obs)[0, 2] == pytest.approx(0.001 / np.sqrt(var + 1e-4), rel=1e-3)
    assert normalizer(obs)[0, 2] < 0.11
    # a policy saved before the floor (epsilon 1e-8) keeps its own through --init-from and a resume
    old = tmp_path / "old"
    shutil.copytree(run, old)
    for name in ("model.json", "best_model.json"):
        m = json.loads((old / name).read_text())
        m["obs_normalization"]["epsilon"] = 1e-8
        (old / name).write_text(json.dumps(m))
    out = tmp_path / "from_old"
    assert main(["train", *TINY, "--normalize", "obs_reward", "--init-from", str(old), "--total-timesteps", "64",
                 "--out", str(out)]) == 0
    assert read_policy(out / "model.zip")[0]["obs_normalization"]["epsilon"] == 1e-8
    assert load_run_config(out)["args"]["obs_std_floor"] is None
    assert main(["train", "--resume", str(out), "--total-timesteps", "128", "--vec", "dummy", "--no-progress"]) == 0
    assert read_policy(out / "model.zip")[0]["obs_normalization"]["epsilon"] == 1e-8
    # given, the floor applies to it too; 0 is SB3's own
    for floor, eps in (("0.02", 4e-4), ("0", 1e-8)):
        out = tmp_path / f"floor{floor}"
        assert main(["train", *TINY, "--normalize", "obs_reward", "--init-from", str(old), "--obs-std-floor", floor,
                     "--total-timesteps", "64", "--out", str(out)]) == 0
        assert read_policy(out / "model.zip")[0]["obs_normalization"]["epsilon"] == pytest.approx(eps)


def test_a_policy_json_with_broken_statistics_is_refused(run: Path, tmp_path: Path) -> None:
    for name in ("model.zip", "model.json", "model.safetensors"):
        shutil.copy(run / name, tmp_path / name)
    meta = json.loads((tmp_path / "model.json").read_text())
    del meta["obs_normalization"]["clip_obs"]
    (tmp_path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(UserError, match="obs_normalization is not a VecNormalize's"):
        load_policy(tmp_path / "model.zip")


def test_the_action_curve_is_saved_with_the_policy_and_applied_by_it(tmp_path: Path) -> None:
    np.testing.assert_allclose(action_curve(np.array([-1.0, -0.5, 0.0, 0.5, 2.0]), 2.0), [-1, -0.25, 0, 0.25, 1])
    out = tmp_path / "curve"
    assert main(["train", *TINY, "--action-power", "2", "--total-timesteps", "64", "--out", str(out)]) == 0
    saved = load_policy(out / "model.zip")
    assert saved.action_power == 2.0 and saved.normalizer is None
    obs = np.random.default_rng(1).uniform(-0.5, 0.5, (4, 21)).astype(np.float32)
    raw = saved.policy.predict(obs, deterministic=True)[0]
    np.testing.assert_allclose(saved.predict(obs, deterministic=True)[0], np.sign(raw) * raw ** 2, rtol=1e-5)


@pytest.mark.slow
def test_an_exported_policy_is_small_pickle_free_and_evaluates_as_its_run(run: Path, tmp_path: Path) -> None:
    out = tmp_path / "models" / "aim_ppo_s0.json"
    assert main(["export", "--policy", str(run), "--out", str(out)]) == 0
    meta, tensors = read_policy(out)
    assert not any(k.startswith("optimizer.") for k in tensors) and "obs_rms.mean" in tensors
    assert meta["run"]["env_id"] == "BucketStrikeAim-Oracle-v0" and meta["run"]["args"]["normalize"] == "obs_reward"
    assert meta["run"]["learning"]["eval_steps"]  # the run's learning curve goes with it
    obs = np.random.default_rng(2).uniform(-0.5, 0.5, (3, 21)).astype(np.float32)
    np.testing.assert_array_equal(load_policy(out).predict(obs, deterministic=True)[0],
                                  load_policy(run / "model.zip").predict(obs, deterministic=True)[0])
    report = tmp_path / "report"
    assert main(["level-report", "--policies", str(out), "--episodes", "2", "--tolerance-episodes", "0", "--ys", "0.05",
                 "--pusher-speeds", "0.8", "--out", str(report), "--no-progress"]) == 0
    metrics = json.loads((report / "metrics.json").read_text())
    assert metrics["learners"] == ["ppo"] and len(metrics["pooled"]["ppo"]["oracle"]) == 1
    assert metrics["training"][0]["cpu"] and metrics["training"][0]["run"] == str(out)
    assert main(["evaluate", "--policy", str(out), "--episodes", "2", "--ys", "0.05", "--modes", "oracle",
                 "--no-striker", "--no-baselines", "--out", str(tmp_path / "eval"), "--no-progress"]) == 0
    with pytest.raises(UserError, match="not a policy exported by"):
        load_run_config(run / "model.json")


def test_a_checkpoint_exports_with_its_own_steps_and_curve(run: Path, tmp_path: Path) -> None:
    ckpt = run / "checkpoints" / "ppo_64_steps.zip"
    out = tmp_path / "ckpt.json"
    assert main(["export", "--policy", str(ckpt), "--out", str(out)]) == 0
    meta, _ = read_policy(out)
    assert meta["num_timesteps"] == meta["run"]["timesteps"] == 64 and meta["run"]["run_timesteps"] == 128
    assert meta["run"]["wall_time_s"] is None and meta["run"]["run_wall_time_s"] > 0
    assert meta["run"]["learning"]["eval_steps"] and max(meta["run"]["learning"]["eval_steps"]) <= 64
    obs = np.random.default_rng(3).uniform(-0.5, 0.5, (3, 21)).astype(np.float32)
    np.testing.assert_array_equal(load_policy(out).predict(obs, deterministic=True)[0],
                                  load_policy(ckpt).predict(obs, deterministic=True)[0])
    with pytest.raises(UserError, match="a checkpoint is one policy"):
        export_policy(ckpt, tmp_path / "x.json", best=True)
    with pytest.raises(UserError, match="pass a run folder or one of its checkpoints"):
        export_policy(run / "model.zip", tmp_path / "x.json")


def test_a_linear_step_size_falls_to_zero_at_the_run_s_end(tmp_path: Path) -> None:
    out = tmp_path / "lin"
    assert main(["train", *TINY, "--ppo.lr-schedule", "linear", "--ppo.learning-rate", "0.001",
                 "--total-timesteps", "128", "--out", str(out)]) == 0
    lr = [g["lr"] for g in read_policy(out / "model.zip")[0]["optimizer"]["param_groups"]]
    assert lr and all(0 <= x < 0.001 * 0.6 for x in lr)  # two updates: 1e-3 x 0.5, then x 0
