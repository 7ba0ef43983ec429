"""``--level``: the aim level's scene and bucket range; the paper level's draws unchanged."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from datagen.cli import main
from datagen.render import iter_frames
from datagen.sampler import sample_scene
from kinematics import CameraConfig
from sim import CLASS_IDS, CLASS_NAMES, SceneConfig, class_names_of
from sim.levels import AIM_SCENE, LEVELS, OBSTACLE_SCENE, bucket_range
from sim.randomization import RandomizationConfig


def test_aim_render_spreads_its_buckets_over_the_level_range(tmp_path: Path, capsys) -> None:
    out = tmp_path / "aim"
    argv = ["--frames", "16", "--resolution", "32", "--shard-size", "8", "--workers", "1", "--seed", "4"]
    assert main(["render", "--out", str(out), "--level", "aim", *argv]) == 0
    (x0, x1), (y0, y1) = bucket_range(LEVELS["aim"].scene)
    config = json.loads((out / "dataset.json").read_text())["config"]
    scene = dataclasses.asdict(AIM_SCENE)
    assert scene.pop("obstacles") is None  # a world without them writes no such key (older manifests' bytes)
    assert config["scene"] == json.loads(json.dumps(scene))
    assert config["bucket_xy_range_m"] == [[x0, x1], [y0, y1]]
    nominal = np.asarray(AIM_SCENE.bucket.centre_xyz)
    xyz = []
    for meta in iter_frames(out):
        b = np.asarray(meta["bucket_xyz_world"])
        np.testing.assert_allclose(meta["randomization"]["bucket_offset_xy_m"], b[:2] - nominal[:2])
        np.testing.assert_allclose(meta["bucket_rim_xyz_world"], [*b[:2], AIM_SCENE.bucket.rim_z])
        xyz.append(b)
    xyz = np.array(xyz)
    assert np.all((x0 <= xyz[:, 0]) & (xyz[:, 0] <= x1) & (y0 <= xyz[:, 1]) & (xyz[:, 1] <= y1))
    assert np.all(xyz[:, 2] == nominal[2])
    assert np.ptp(xyz[:, 0]) > 0.5 * (x1 - x0) and np.ptp(xyz[:, 1]) > 0.5 * (y1 - y0)
    assert main(["validate", str(out)]) == 0
    # The same folder at the paper level is another dataset: refused, not mixed.
    assert main(["render", "--out", str(out), *argv]) == 2
    assert "bucket_xy_range_m" in capsys.readouterr().err


def test_a_bucket_range_takes_the_jitters_two_draws() -> None:
    """The range replaces the jitter's two uniforms: the rest of the stream is unchanged."""
    cfg, scene = RandomizationConfig(), SceneConfig()
    (cx, cy, _), j = scene.bucket.centre_xyz, cfg.bucket_jitter_xy
    sizes = {0: 0.010, 1: 0.015, 2: 0.035, 3: 0.045}
    for seed in range(20):
        _, plain = sample_scene(np.random.default_rng(seed), cfg, scene, CameraConfig(), sizes)
        _, ranged = sample_scene(np.random.default_rng(seed), cfg, scene, CameraConfig(), sizes,
                                 bucket_xy_range=((cx - j, cx + j), (cy - j, cy + j)))
        assert json.loads(json.dumps(ranged), parse_float=lambda s: round(float(s), 9)) == \
            json.loads(json.dumps(plain), parse_float=lambda s: round(float(s), 9))


def _rounded(x):
    if isinstance(x, float):
        return round(x, 9)
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    return x


def test_paper_draws_are_as_before_the_levels(tiny_dataset: Path) -> None:
    # Golden values, from TINY rendered before --level existed. If they change, every
    # paper dataset changes: bump FORMAT_VERSION rather than the numbers.
    assert "bucket_xy_range_m" not in json.loads((tiny_dataset / "dataset.json").read_text())["config"]
    frames = list(iter_frames(tiny_dataset))
    m = frames[0]
    assert m["randomization"]["ball_mode"] == "strike"
    assert m["ball_xyz_world"] == pytest.approx([0.737453476774197, -0.13737185267295263, 0.001], abs=1e-12)
    assert m["bucket_xyz_world"] == pytest.approx([0.9729468199228318, -0.010909083672793727, -0.1], abs=1e-12)
    assert m["randomization"]["bucket_offset_xy_m"] == pytest.approx(
        [0.002946819922831863, -0.010909083672793727], abs=1e-12)
    assert frames[2]["bucket_xyz_world"] == pytest.approx([0.9739234126886586, 0.006734419707521477, -0.1],
                                                          abs=1e-12)
    assert [f["randomization"]["ball_mode"] for f in frames] == ["strike"] * 3 + ["bucket"] + ["strike"] * 3 + [
        "falling", "strike", "strike"]
    blob = json.dumps(_rounded([[f["ball_xyz_world"], f["bucket_xyz_world"], f["randomization"]] for f in frames]),
                      sort_keys=True)
    assert hashlib.sha256(blob.encode()).hexdigest() == \
        "135ba0b497b2d6e8ecd310a370e01925049df6be657b7c5e926013671aab1c3c"


def test_the_rolling_level_and_strikes_round_posts_are_refused_in_one_line(tmp_path: Path, capsys) -> None:
    assert main(["render", "--out", str(tmp_path / "r"), "--level", "rolling", "--frames", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: unknown --level 'rolling': use one of paper, aim, obstacles; the rolling level's "
                   "frames are aim's"]
    assert main(["render-seq", "--out", str(tmp_path / "o"), "--level", "obstacles", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: unknown --level 'obstacles': use one of paper, aim; the rolling level's frames are "
                   "aim's; render-seq's strikes do not go round posts"]
    assert not (tmp_path / "r").exists() and not (tmp_path / "o").exists()


def test_obstacle_frames_label_their_posts_and_list_the_class(tmp_path: Path) -> None:
    out = tmp_path / "obstacles"
    argv = ["--frames", "12", "--resolution", "64", "--shard-size", "6", "--workers", "1", "--seed", "3"]
    assert main(["render", "--out", str(out), "--level", "obstacles", *argv]) == 0
    doc = json.loads((out / "dataset.json").read_text())
    assert [c["name"] for c in doc["classes"]] == list(CLASS_NAMES) and CLASS_NAMES[5] == "obstacle"
    assert len(doc["class_pixels"]) == 6 and doc["class_pixels"][5] > 0
    o, seen = OBSTACLE_SCENE.obstacles, 0
    for meta in iter_frames(out):
        posts = meta["randomization"]["obstacles"]
        assert 1 <= len(posts) <= o.slots
        for x, y, size in posts:
            assert 0.58 <= x <= OBSTACLE_SCENE.table.x_max - o.radii_m[size] and abs(y) <= 0.28 - o.radii_m[size]
        mask = cv2.imread(str(out / meta["mask"]), cv2.IMREAD_UNCHANGED)
        seen += int(np.count_nonzero(mask == CLASS_IDS["obstacle"]) > 0)
    assert seen >= 10  # a post may hide under the arm
    assert main(["validate", str(out)]) == 0
    aim = json.loads(json.dumps(dataclasses.asdict(AIM_SCENE)))
    assert [c for c in class_names_of(AIM_SCENE)] == list(CLASS_NAMES[:5]) and aim["obstacles"] is None
