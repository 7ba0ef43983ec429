"""Sequence datasets: determinism, resume, validation, phases, the strike mix, mixing, motion blur."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from armstrike import UserError
from datagen import sequence
from datagen.cli import main
from datagen.episode import PHASES
from datagen.sequence import SequenceJob, dry_run, render_sequences
from datagen.strike import STRIKE_KINDS, StrikeMix, sample_strike
from datagen.validate import validate_dataset
from sim import World, render
from sim.levels import AIM_SCENE
from tests.datagen.conftest import assert_same_tree

SEQ = SequenceJob(episodes=3, seed=1, resolution=48, shard_size=2)
"""Episode 0 passes over the ball (hidden frames), episode 2 is an aimed strike into the bucket."""


@pytest.fixture(scope="module")
def seq_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("seq") / "data"
    render_sequences(SEQ, out, workers=1)
    return out


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _frames(root: Path) -> list[dict]:
    doc = json.loads((root / "dataset.json").read_text())
    return [m for s in doc["shards"] for m in _lines(root / s["meta"])]


def _episodes(root: Path) -> list[dict]:
    doc = json.loads((root / "dataset.json").read_text())
    return [e for s in doc["shards"] for e in _lines(root / s["episodes_meta"])]


@pytest.mark.slow
def test_same_bytes_whatever_the_worker_count(seq_dataset: Path, tmp_path: Path) -> None:
    render_sequences(SEQ, tmp_path / "two", workers=2)
    assert_same_tree(seq_dataset, tmp_path / "two")


HISTORY = SequenceJob(episodes=2, seed=36, resolution=32, shard_size=1)
"""Episode 1's strike came out otherwise (its ball 1.6 mm apart in the end) after episode 0 in
the same world than in a fresh one, while Bullet's broadphase kept stale pairs."""
HISTORY_ARGS = ["--episodes", "2", "--seed", "36", "--resolution", "32", "--shard-size", "1", "--workers", "1"]


@pytest.mark.slow
def test_same_bytes_whatever_the_process_rendered_before(tmp_path: Path) -> None:
    # One worker renders episode 1 after episode 0 (and after this process's other renders),
    # each of two workers renders one episode in a fresh world.
    render_sequences(HISTORY, tmp_path / "one", workers=1)
    render_sequences(HISTORY, tmp_path / "two", workers=2)
    assert_same_tree(tmp_path / "one", tmp_path / "two")


@pytest.mark.slow
def test_a_shard_draws_the_same_pixels_whatever_its_worker_drew_before(tmp_path: Path) -> None:
    # TinyRenderer normalises a shape's stored normals each time it draws it: in a world kept
    # from shard to shard, frame 000015_0045 of shard 7 came out one level off in one arm pixel
    # with one worker against two (the job at 64 px); each shard now starts a fresh world
    job = ["render-seq", "--episodes", "16", "--seed", "91", "--shard-size", "2", "--resolution", "64"]
    assert main([*job, "--workers", "1", "--out", str(tmp_path / "one")]) == 0
    assert main([*job, "--workers", "2", "--out", str(tmp_path / "two")]) == 0
    assert_same_tree(tmp_path / "one", tmp_path / "two")


def _killed_in_shard_1(whole: Path, out: Path, frame: str) -> None:
    """``whole`` copied to ``out`` as a kill in shard 1 leaves it: the shard half-written (``frame``
    junk), the manifest incomplete."""
    shutil.copytree(whole, out)
    (out / "shards" / "00001").rename(out / "shards" / "00001.partial")
    (out / "shards" / "00001.partial" / frame).write_bytes(b"junk")
    doc = json.loads((out / "dataset.json").read_text())
    doc.update(status="incomplete", shards=[], frames=None, outcomes=None)
    (out / "dataset.json").write_text(json.dumps(doc))


@pytest.mark.slow
def test_a_resume_in_a_fresh_process_gives_the_uninterrupted_bytes(tmp_path: Path) -> None:
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    cmd = [sys.executable, "-m", "datagen", "render-seq", *HISTORY_ARGS, "--out"]
    subprocess.run([*cmd, str(whole)], check=True, capture_output=True)
    _killed_in_shard_1(whole, resumed, "000001_0003.rgb.png")
    subprocess.run([*cmd, str(resumed)], check=True, capture_output=True)  # episode 1 alone, in a new world
    assert_same_tree(whole, resumed)


def test_the_compositor_writes_tinyrenderers_bytes(seq_dataset: Path, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    class Tiny:  # every frame a plain TinyRenderer render of the whole scene
        def __init__(self, world: World) -> None:
            self.world = world

        def render(self, camera: object, light: object) -> object:
            return render(self.world, camera, light)

    monkeypatch.setattr(sequence, "_renderer", Tiny)
    render_sequences(SEQ, tmp_path / "tiny", workers=1)
    assert_same_tree(seq_dataset, tmp_path / "tiny")


def test_manifest_and_lines(seq_dataset: Path) -> None:
    doc = json.loads((seq_dataset / "dataset.json").read_text())
    assert doc["format"] == "armstrike-sequences" and doc["status"] == "complete" and doc["fps"] == 60.0
    assert doc["phases"] == list(PHASES) and doc["episodes"] == 3 and len(doc["shards"]) == 2
    episodes, frames = _episodes(seq_dataset), _frames(seq_dataset)
    assert doc["frames"] == len(frames) == sum(e["frames"] for e in episodes)
    assert sum(doc["outcomes"].values()) == 3
    assert [(m["episode"], m["t"]) for m in frames] == [(e["episode"], t) for e in episodes
                                                        for t in range(e["frames"])]
    for m in frames[:: 7]:
        K, T = np.array(m["K"]), np.array(m["T_cam_world"])
        uvw = K @ (T[:3, :3] @ m["ball_xyz_world"] + T[:3, 3])
        np.testing.assert_allclose(uvw[:2] / uvw[2], m["ball_uv_px"], atol=1e-9)
        mask = cv2.imread(str(seq_dataset / m["mask"]), cv2.IMREAD_UNCHANGED)
        assert np.bincount(mask.ravel(), minlength=5).tolist() == m["class_pixels"]
        assert m["time_s"] == pytest.approx(m["t"] / 60.0)
    for e in episodes:  # one camera per episode
        cams = {json.dumps(m["T_cam_world"]) for m in frames if m["episode"] == e["episode"]}
        assert len(cams) == 1
        assert e["strike"]["kind"] in STRIKE_KINDS and e["contact_t"] is not None


def test_phases_are_sane(seq_dataset: Path) -> None:
    episodes, frames = _episodes(seq_dataset), _frames(seq_dataset)
    hidden = [m for m in frames if m["phase"] == "hidden"]
    assert hidden, "the arm never hid the ball"
    assert all(m["phase_physical"] == "resting" and m["ball_visible_fraction"] < 0.5 for m in hidden)
    assert all(m["phase"] == m["phase_physical"] for m in frames if m["phase"] != "hidden")
    for e in episodes:
        mine = [m for m in frames if m["episode"] == e["episode"]]
        assert mine[0]["phase"] == "resting" and mine[0]["ball_velocity_xyz_world"] == [0.0, 0.0, 0.0]
        contact = e["contact_t"]
        assert all(m["phase_physical"] == "resting" for m in mine[:contact - 1])
        assert mine[contact + 2]["phase_physical"] == "rolling"  # struck: it moves
        if e["outcome"] == "bucket":
            assert mine[-1]["phase"] == "in_bucket"
            assert np.linalg.norm(mine[-1]["ball_velocity_xyz_world"]) < 0.02
        assert "airborne" in {m["phase"] for m in mine}  # every ball here flies off the edge
    assert [e["outcome"] for e in episodes][2] == "bucket"


def test_resume_discards_a_partial_shard(seq_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "d"
    _killed_in_shard_1(seq_dataset, out, "000002_0003.rgb.png")
    result = render_sequences(SEQ, out, workers=1)
    assert result.rendered_episodes == 1
    assert_same_tree(seq_dataset, out)


def test_validate_passes_and_names_a_corrupt_file(seq_dataset: Path, tmp_path: Path, capsys) -> None:
    assert validate_dataset(seq_dataset) == []
    assert main(["validate", str(seq_dataset)]) == 0
    bad = tmp_path / "bad"
    shutil.copytree(seq_dataset, bad)
    victim = bad / "shards" / "00000" / "000001_0004.mask.png"
    victim.write_bytes(victim.read_bytes()[:-1] + b"\x00")
    meta = bad / "shards" / "00001" / "meta.jsonl"
    meta.write_text("".join(meta.read_text().splitlines(keepends=True)[:-1]))  # one frame lost
    problems = validate_dataset(bad)
    assert any(str(victim) in p and "hash" in p for p in problems)
    assert any("frames per episode" in p for p in problems)
    assert main(["validate", str(bad)]) == 1


def test_preview_writes_episode_strips(seq_dataset: Path, tmp_path: Path) -> None:
    assert main(["preview", str(seq_dataset), "--out", str(tmp_path / "s.png"), "--count", "2"]) == 0
    sheet = cv2.imread(str(tmp_path / "s.png"))
    assert sheet is not None and sheet.shape[0] > 2 * 2 * SEQ.resolution


def test_the_mix_misses_a_third_and_aims_well() -> None:
    mix, rng = StrikeMix(), np.random.default_rng(0)
    ball, bucket = np.array([0.7, 0.0, 0.0]), np.array([1.05, 0.1, -0.13])
    kinds = [sample_strike(rng, mix, ball, bucket, AIM_SCENE).kind for _ in range(3000)]
    assert 1 - kinds.count("aimed") / len(kinds) >= 1 / 3
    assert set(kinds) == set(STRIKE_KINDS)
    # The physics (no rendering) of a few drawn episodes: some in, a third out at least.
    job = dataclasses.replace(SEQ, episodes=16)
    outcomes = [dry_run(job, e)[1].outcome for e in range(16)]
    assert outcomes.count("bucket") >= 4
    assert len(outcomes) - outcomes.count("bucket") >= 16 / 3


def test_refuses_to_mix_configs_unless_overwrite(tmp_path: Path) -> None:
    one = dataclasses.replace(SEQ, episodes=1, resolution=32)
    render_sequences(one, tmp_path / "d", workers=1)
    other = dataclasses.replace(one, exposure_s=0.01)
    with pytest.raises(UserError, match="another config or seed.*exposure_s"):
        render_sequences(other, tmp_path / "d", workers=1)
    render_sequences(other, tmp_path / "d", workers=1, overwrite=True)
    assert json.loads((tmp_path / "d" / "dataset.json").read_text())["config"]["exposure_s"] == 0.01


def test_exposure_blurs_the_rgb_but_not_the_mask(seq_dataset: Path, tmp_path: Path) -> None:
    blurred = dataclasses.replace(SEQ, episodes=1, exposure_s=1 / 60)
    render_sequences(blurred, tmp_path / "b", workers=1)
    sharp = [m for m in _frames(seq_dataset) if m["episode"] == 0]
    blur = _frames(tmp_path / "b")
    assert [m["ball_xyz_world"] for m in blur] == [m["ball_xyz_world"] for m in sharp]
    changed = 0
    for a, b in zip(sharp, blur, strict=True):
        assert (seq_dataset / a["mask"]).read_bytes() == (tmp_path / "b" / b["mask"]).read_bytes()
        ra, rb = (cv2.imread(str(r / m["rgb"])) for r, m in ((seq_dataset, a), (tmp_path / "b", b)))
        changed += int(not np.array_equal(ra, rb))
    assert changed > len(sharp) // 3
    assert np.array_equal(cv2.imread(str(seq_dataset / sharp[0]["rgb"])),
                          cv2.imread(str(tmp_path / "b" / blur[0]["rgb"])))  # at rest: no blur
