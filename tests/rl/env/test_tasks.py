"""Tasks, levels and the roles around them: a new level is one class and one registration line."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import rl
from armstrike import UserError
from rl import BucketStrikeEnv, EnvConfig, Recorder, ScriptedStriker
from rl.env.config import env_config_from_dict
from rl.env.observation import PAPER_LAYOUT, ObservationLayout
from rl.env.tasks import TASKS, RolloutState
from rl.perception.config import configs_from_dict

ROOT = Path(__file__).resolve().parents[3]


def _readme_example() -> str:
    text = (ROOT / "docs" / "levels.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    found = [b for b in blocks if "register_level(" in b]
    assert found, "docs/levels.md's new-level example is missing"
    return found[0]


@pytest.fixture
def registry_restored():  # noqa: ANN201 - a level registered by a test is gone after it
    ids, tasks = list(rl.ENV_IDS), dict(TASKS)
    levels, names = dict(rl.registry._LEVELS), dict(rl.registry.LEVEL_NAMES)
    yield
    for env_id in set(rl.ENV_IDS) - set(ids):
        gym.registry.pop(env_id, None)
        rl.registry._REGISTERED.pop(env_id, None)
    rl.ENV_IDS[:] = ids
    TASKS.clear()
    TASKS.update(tasks)
    for table, kept in ((rl.registry._LEVELS, levels), (rl.registry.LEVEL_NAMES, names)):
        table.clear()
        table.update(kept)


@pytest.mark.usefixtures("registry_restored")
def test_the_readme_adds_a_level_in_one_class_and_one_line() -> None:
    code = _readme_example()
    body = [ln for ln in code.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert len(body) <= 12, "docs/levels.md promises a ten-line example"
    namespace: dict = {}
    exec(compile(code, "docs/levels.md", "exec"), namespace)  # noqa: S102 - our own docs
    ids = [i for i in rl.ENV_IDS if i.startswith("BucketStrikeFar-")]
    assert ids == ["BucketStrikeFar-Oracle-v0", "BucketStrikeFar-Detector-v0"]
    env = gym.make("BucketStrikeFar-Oracle-v0")
    try:
        xs = {round(float(env.reset(seed=s)[0][PAPER_LAYOUT.bucket][0]), 4) for s in range(5)}
        assert len(xs) > 1 and min(xs) >= 0.97  # the bucket moves away from the table, per episode
        assert env.unwrapped.task.name in TASKS
        assert rl.registry.level_prefix("far") == "BucketStrikeFar"  # its short name, declared in its record
        assert rl.registry.scripted_for("far_bucket") == (rl.registry.AimStriker, None)
    finally:
        env.close()


def test_each_registered_id_builds_its_own_task() -> None:
    for env_id in rl.ENV_IDS:
        assert rl.task_for(env_id).name == rl.env_config_for(env_id).task
        assert env_id.endswith(("-Oracle-v0", "-Detector-v0", "-Tracker-v0", "-Pixels-v0"))
    assert rl.perception_config_for("BucketStrikeAim-Tracker-v0").source == "tracker"
    assert [i for i in rl.ENV_IDS if i.endswith("-Pixels-v0")] == ["BucketStrikeAim-Pixels-v0"]
    assert not any(i.startswith("BucketStrike-Tracker") for i in rl.ENV_IDS)  # the paper layout has no velocity


def test_the_layout_names_every_slot_and_rewrites_only_the_estimate() -> None:
    L = ObservationLayout()
    ball, tip, bucket, target = np.array([0.8, 0.01, 0]), np.array([0.5, 0, 0.2]), np.array([0.97, 0, -0.04]), \
        np.array([0.52, 0, 0.2])
    obs = L.build(ball, tip, bucket, target)
    assert obs.shape == (L.size,) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[L.ball_to_tip], ball - tip, atol=1e-7)
    np.testing.assert_allclose(obs[L.lag], target - tip, atol=1e-7)
    moved = L.with_estimate(obs, ball + 0.01, bucket)
    np.testing.assert_allclose(moved[L.ball], ball + 0.01, atol=1e-7)
    np.testing.assert_array_equal(moved[L.tip], obs[L.tip])
    np.testing.assert_allclose(moved[L.bucket_to_ball], bucket - ball - 0.01, atol=1e-7)
    for got, want in zip(L.read(obs), (ball, tip, bucket, target), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-6)


@pytest.mark.slow
def test_the_roll_out_reports_each_checked_state_to_the_hooks_inside_step() -> None:
    env = BucketStrikeEnv()
    seen: list[RolloutState] = []
    env.rollout_hooks.append(seen.append)
    striker = ScriptedStriker.for_env(env)
    obs, _ = env.reset(seed=1, options={"ball_y_m": 0.0})
    done, info = False, {}
    while not done:
        steps_before = len(seen)
        obs, _, term, trunc, info = env.step(striker.act(obs))
        done = term or trunc
        if not done:
            assert len(seen) == steps_before  # no roll-out before contact
    assert info["contact"] and len(seen) > 5
    assert [s.check for s in seen] == list(range(len(seen)))
    assert np.all(np.diff([s.t_s for s in seen]) > 0)
    np.testing.assert_allclose(seen[-1].ball_xyz, info["ball_final_xyz"])
    env.close()


@pytest.mark.slow
def test_the_recorder_is_a_wrapper_with_the_roll_out_in_its_trace() -> None:
    env = Recorder(BucketStrikeEnv(), frames=True)
    striker = ScriptedStriker.for_env(env)
    obs, _ = env.reset(seed=1, options={"ball_y_m": 0.05})
    done, steps = False, 0
    while not done:
        obs, _, term, trunc, info = env.step(striker.act(obs))
        done, steps = term or trunc, steps + 1
    trace = env.trace
    assert len(trace["tip_xyz"]) == len(trace["ball_xyz"]) == len(trace["frames"]) > steps + 1  # + roll-out
    assert trace["frames"][0].shape == (128, 128, 3) and trace["detections"][0] is None
    assert trace["ball_xyz"][-1][2] < 0.0  # it followed the ball down into the bucket
    env.reset(seed=2)
    assert len(env.trace["tip_xyz"]) == 1
    env.close()


def test_older_run_configs_still_load(caplog: pytest.LogCaptureFixture) -> None:
    old = {"source": "detector", "control_substeps": 4, "randomize_appearance": None, "appearance": "jitter",
           "reward": {"shaping": "paper"}, "rollout": {}, "workspace_min_xyz": [0.35, -0.25, 0.0]}
    cfg, seeing = configs_from_dict(old)
    assert seeing.source == "detector" and cfg.appearance is None and cfg.task == "paper"
    assert cfg.robot.workspace_min_xyz == (0.35, -0.25, 0.0)
    assert "jitter" in caplog.text
    assert EnvConfig().robot == cfg.robot
    with pytest.raises(UserError, match="start a new run"):
        env_config_from_dict({"no_such_field": 1})


@pytest.mark.usefixtures("registry_restored")
def test_a_task_name_cannot_be_taken_twice() -> None:
    class Forgetful(rl.PaperTask):  # no name of its own: it would replace the paper's task
        pass

    with pytest.raises(ValueError, match="taken by PaperTask"):
        rl.register_task("BucketStrikeForgetful", Forgetful)
    assert TASKS["paper"] is rl.PaperTask and not any("Forgetful" in i for i in rl.ENV_IDS)


def test_wrapping_an_env_again_keeps_one_recorder_and_close_removes_it() -> None:
    base = BucketStrikeEnv()
    Recorder(base)  # a first recorder, then the env is wrapped again
    second = Recorder(base)
    assert len(base.rollout_hooks) == 1 and base.rollout_hooks[0].__self__ is second
    second.close()
    assert base.rollout_hooks == []
