"""The aim striker's landing model: fitted on this geometry, its speed grows with the distance."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import rl
from rl.policies.aim_striker import DEFAULT_MODEL_PATH, LandingModel, geometry_key
from sim.levels import AIM_SCENE

AIM = "BucketStrikeAim-Oracle-v0"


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
