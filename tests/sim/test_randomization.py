"""Look randomisation: the rules that keep a single, recognisable ball (checked over
thousands of draws), and choosing a config by preset name, JSON file or dict."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from armstrike import UserError
from sim import SceneConfig
from sim.randomization import (
    LIMITS,
    PRESETS,
    RandomizationConfig,
    load_randomization,
    randomization_from_dict,
)
from sim.sampling import sample_distractors, sample_looks

DRAWS = 2000
SCENE = SceneConfig()
BALL_RGB = np.asarray(SCENE.ball.rgba[:3])
# Every body but the ball takes a random colour on every draw: the rule is tested each time.
ALWAYS_RANDOM = dataclasses.replace(RandomizationConfig(), p_random_colour=1.0)
SIZES = {0: 0.010, 1: 0.015, 2: 0.035, 3: 0.045}  # the stager's default slot sizes


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([20240607, seed]))


@pytest.mark.parametrize("cfg", [RandomizationConfig(), ALWAYS_RANDOM], ids=["full", "always-random"])
def test_the_ball_keeps_its_colour_family(cfg: RandomizationConfig) -> None:
    rgb = np.array([sample_looks(_rng(s), cfg, SCENE)["ball"].rgba[:3] for s in range(DRAWS)])
    low = np.clip(BALL_RGB - cfg.colour_jitter, 0.0, 1.0)
    high = np.clip(BALL_RGB + cfg.colour_jitter, 0.0, 1.0)
    assert np.all((rgb >= low - 1e-12) & (rgb <= high + 1e-12))
    assert rgb.std(axis=0).min() > 0.05  # jittered, not a fixed colour


def test_other_bodies_random_colours_keep_away_from_the_balls() -> None:
    nearest = np.inf
    for s in range(DRAWS):
        looks = sample_looks(_rng(s), ALWAYS_RANDOM, SCENE)
        for name in ("table", "bucket", "arm", "floor"):
            nearest = min(nearest, float(np.linalg.norm(np.asarray(looks[name].rgba[:3]) - BALL_RGB)))
    assert nearest >= 0.35
    assert nearest < 0.45  # the bound is met, not avoided by colours that never come near


def test_distractor_colours_keep_away_from_the_balls_jittered_colour() -> None:
    cfg = RandomizationConfig()
    nearest, count = np.inf, 0
    for s in range(DRAWS):
        rng = _rng(s)
        ball_xyz = np.array([rng.uniform(0.55, 0.85), rng.uniform(-0.15, 0.15), 0.025])
        for d in sample_distractors(rng, cfg, SCENE, ball_xyz, 0.025, SIZES):
            nearest = min(nearest, float(np.linalg.norm(np.asarray(d.rgba[:3]) - BALL_RGB)))
            count += 1
    assert count > DRAWS  # 0 to 3 a frame: about 1.5 on average
    assert nearest >= 0.35 + cfg.colour_jitter


@pytest.mark.parametrize("radius", RandomizationConfig().ball_radii)
def test_distractors_stay_clear_of_the_ball(radius: float) -> None:
    cfg = RandomizationConfig()
    placed = 0
    for s in range(DRAWS):
        rng = _rng(s)
        ball_xyz = np.array([rng.uniform(0.50, SCENE.table.x_max), rng.uniform(-0.26, 0.26), radius])
        for d in sample_distractors(rng, cfg, SCENE, ball_xyz, radius, SIZES):
            size = SIZES[d.slot]
            gap = np.linalg.norm(np.asarray(d.xyz_world[:2]) - ball_xyz[:2]) - radius - np.sqrt(2) * size
            assert gap > 0.005, (s, d)  # a box's corner too stays off the ball, seen from above
            placed += 1
    assert placed > DRAWS


# ---------------------------------------------------------------- choosing a config
@pytest.mark.parametrize("name", sorted(PRESETS))
def test_load_randomization_by_preset_name(name: str) -> None:
    assert load_randomization(name) == PRESETS[name]


def test_load_randomization_from_a_json_file_of_overrides(tmp_path: Path) -> None:
    path = tmp_path / "looks.json"
    path.write_text(json.dumps({"max_distractors": 0, "ball_radii": [0.024, 0.026], "p_texture": 1}))
    cfg = load_randomization(path)
    assert cfg == dataclasses.replace(PRESETS["full"], max_distractors=0, ball_radii=(0.024, 0.026), p_texture=1)
    assert isinstance(cfg.ball_radii, tuple)
    assert load_randomization(str(path)) == cfg  # a str path works as well
    light = load_randomization(path, base="light")
    assert light.p_random_colour == PRESETS["light"].p_random_colour and light.max_distractors == 0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"max_distractors": 0, "nope": 1, "colour": 2}', r"looks\.json: unknown RandomizationConfig fields colour, nope"),
        ('{"max_distractors": ', r"looks\.json: not valid JSON"),
        ('[1, 2]', r"looks\.json: expected an object"),
        ('{"ball_radii": 0.025}', r"field ball_radii must be a list of numbers"),
        ('{"max_distractors": 1.5}', r"field max_distractors must be an integer"),
        ('{"p_texture": "half"}', r"field p_texture must be a number"),
        # every field is range-checked as the config is built, naming the file and the field
        ('{"max_distractors": -1}', r"looks\.json: max_distractors -1: must lie in \[0, 16\]"),
        ('{"max_distractors": 100000}', r"looks\.json: max_distractors 100000: must lie in \[0, 16\]"),
        ('{"ball_radii": []}', r"looks\.json: ball_radii \[\]: give 1 to 16 radii, metres"),
        ('{"ball_radii": [0.025, -0.02]}', r"looks\.json: ball_radii -0\.02: must lie in \(0, 0\.05\]"),
        ('{"ball_radii": [0.5]}', r"looks\.json: ball_radii 0\.5: must lie in \(0, 0\.05\]"),
        ('{"strike_x": [0.85, 0.55]}', r"looks\.json: strike_x \[0\.85, 0\.55\]: give the low end first, \[low, high\]"),
        ('{"ambient": [0.5]}', r"looks\.json: ambient \[0\.5\]: give a range of two numbers, \[low, high\]"),
        ('{"arm_tip_z": [0, Infinity]}', r"looks\.json: arm_tip_z inf: must be a finite number"),
        ('{"light_elevation_deg": [35, 120]}', r"looks\.json: light_elevation_deg 120: must lie in \[0, 90\]"),
        ('{"p_shadow": 1.5}', r"looks\.json: p_shadow 1\.5: must lie in \[0, 1\]"),
        ('{"p_texture": -0.1}', r"looks\.json: p_texture -0\.1: must lie in \[0, 1\]"),
        ('{"p_random_colour": NaN}', r"looks\.json: p_random_colour nan: must be a finite number"),
        ('{"p_strike": 0.9, "p_edge": 0.2}', r"looks\.json: p_strike \+ p_edge \+ p_falling 1\.2: must be at most 1"),
        ('{"colour_jitter": 2}', r"looks\.json: colour_jitter 2: must lie in \[0, 0\.5\]"),
        ('{"camera_jitter_m": -0.004}', r"looks\.json: camera_jitter_m -0\.004: must lie in \[0, 0\.1\]"),
        ('{"fov_jitter_deg": 45}', r"looks\.json: fov_jitter_deg 45: must lie in \[0, 10\]"),
    ],
)
def test_bad_config_files_are_one_line_user_errors(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "looks.json"
    path.write_text(text)
    with pytest.raises(UserError, match=message) as info:
        load_randomization(path)
    assert "\n" not in str(info.value)


def test_every_field_has_a_range_and_every_preset_lies_in_it() -> None:
    assert set(LIMITS) == {f.name for f in dataclasses.fields(RandomizationConfig)}
    for cfg in PRESETS.values():
        assert RandomizationConfig(**dataclasses.asdict(cfg)) == cfg


def test_a_config_built_in_code_is_checked_too() -> None:
    with pytest.raises(UserError, match=r"^max_distractors -2: must lie in \[0, 16\]$"):
        RandomizationConfig(max_distractors=-2)
    with pytest.raises(UserError, match=r"^max_distractors 1\.5: must be a whole number$"):
        RandomizationConfig(max_distractors=1.5)
    with pytest.raises(UserError, match=r"^ball_radii 0\.0: must lie in \(0, 0\.05\]$"):
        randomization_from_dict({"ball_radii": [0.025, 0.0]})  # a manifest's or a checkpoint's config


def test_unknown_names_and_missing_files_are_user_errors(tmp_path: Path) -> None:
    with pytest.raises(UserError, match=r"unknown randomisation 'fancy': use a preset \(full, light, none\)"):
        load_randomization("fancy")
    with pytest.raises(UserError, match=r"missing\.json: missing: pass an existing JSON file"):
        load_randomization(tmp_path / "missing.json")
    with pytest.raises(UserError, match="unknown randomisation preset 'heavy'"):
        load_randomization("full", base="heavy")


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_randomization_from_dict_inverts_asdict_through_json(name: str) -> None:
    doc = json.loads(json.dumps(dataclasses.asdict(PRESETS[name])))
    cfg = randomization_from_dict(doc)
    assert cfg == PRESETS[name]
    assert all(isinstance(getattr(cfg, k), tuple) for k, v in doc.items() if isinstance(v, list))


def test_randomization_from_dict_names_unknown_keys_and_fills_defaults() -> None:
    with pytest.raises(ValueError, match="unknown RandomizationConfig fields bogus, extra"):
        randomization_from_dict({"p_strike": 0.5, "extra": 1, "bogus": 2})
    assert randomization_from_dict({"max_distractors": 1}) == RandomizationConfig(max_distractors=1)
