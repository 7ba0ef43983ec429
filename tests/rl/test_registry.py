"""The registered ids: every one through gymnasium's and SB3's checkers, a perceiving id's detector."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from armstrike import UserError
from rl import ENV_IDS

PERCEIVING = [i for i in ENV_IDS if i.endswith(("-Detector-v0", "-Tracker-v0"))]


def _make(env_id: str) -> gym.Env:
    return gym.make(env_id, **({"detector": "colour"} if env_id in PERCEIVING else {}))


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")  # the wrappers are the env
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_and_sb3_checkers_pass_on_what_make_gives(env_id: str) -> None:
    env = _make(env_id)
    try:
        gym_check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", PERCEIVING)
def test_a_perceiving_id_without_a_detector_says_so(env_id: str) -> None:
    with pytest.raises(UserError, match=f"^{env_id} needs detector="):
        gym.make(env_id)


@pytest.mark.parametrize("env_id", PERCEIVING)
def test_a_perceiving_id_sees_the_ball_where_it_is_not_its_prior(env_id: str) -> None:
    env = _make(env_id)
    try:
        base = env.unwrapped
        layout = base.task.layout
        for seed in (1, 2):
            obs, info = env.reset(seed=seed, options={"ball_y_m": 0.06})
            truth = base.truth()[0]
            assert info["ball_found"] and info["detected"] and "sight" not in info
            assert np.linalg.norm(obs[layout.ball][:2] - truth[:2]) < 0.01  # metres
            assert abs(obs[layout.ball][1] - base.scene.ball_start_xyz[1]) > 0.03  # not the prior
    finally:
        env.close()


def test_importing_rl_registers_the_ids_without_torch() -> None:
    code = "import sys, gymnasium, rl; assert set(rl.ENV_IDS) <= set(gymnasium.registry); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"  # SB3 and torch load with the vector envs and the detector, not with the ids


def test_a_level_is_named_by_its_short_name_or_its_ids_prefix() -> None:
    from rl.evaluation.level_report import LevelReportArgs
    from rl.registry import LEVEL_NAMES, level_prefix

    assert LEVEL_NAMES == {"paper": "BucketStrike", "aim": "BucketStrikeAim", "rolling": "BucketStrikeRolling",
                           "obstacles": "BucketStrikeObstacles"}
    for short, prefix in LEVEL_NAMES.items():
        assert level_prefix(short) == level_prefix(prefix) == prefix
    assert LevelReportArgs(level="obstacles").level == LevelReportArgs(level="BucketStrikeObstacles").level
    with pytest.raises(UserError, match="--level nowhere: no such level"):
        level_prefix("nowhere")


def test_each_level_is_one_record_its_ids_and_its_striker() -> None:
    from rl.registry import LEVELS, Level, register_level, scripted_for

    for level in LEVELS:
        ids = [i for i in ENV_IDS if i.rsplit("-", 2)[0] == level.prefix]
        assert [i.rsplit("-", 2)[1].lower() for i in ids] == list(level.sources)
        assert scripted_for(level.task.name) == (level.striker, level.leading_pusher)
    with pytest.raises(ValueError, match="give oracle"):
        register_level(Level("BucketStrikeNoOracle", LEVELS[0].task, sources=("detector",)))
    with pytest.raises(ValueError, match="level name 'aim' is taken"):
        register_level(Level("BucketStrikeAim2", LEVELS[0].task, "aim"))
