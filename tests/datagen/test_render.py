"""Rendering: determinism across workers, resume after kill -9, refusing to mix, metadata."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from armstrike import UserError
from datagen.frames import RenderJob, render_dataset
from datagen.render import iter_frames
from datagen.sampler import frame_seed
from sim import CLASS_IDS
from tests.datagen.conftest import TINY, assert_same_tree


@pytest.mark.slow
def test_same_bytes_whatever_the_worker_count(tiny_dataset: Path, tmp_path: Path) -> None:
    render_dataset(TINY, tmp_path / "two", workers=2)
    assert_same_tree(tiny_dataset, tmp_path / "two")


def test_frame_seeds_are_distinct_and_stable() -> None:
    seeds = [frame_seed(7, i) for i in range(1000)]
    assert len(set(seeds)) == 1000
    # Golden values, computed once with frame_seed as of commit bbe757a
    # (SeedSequence(seed, spawn_key=(index,)).generate_state(1)[0]). If they change,
    # every dataset's frames change: bump FORMAT_VERSION rather than the numbers.
    assert seeds[:3] == [1201125462, 3618983171, 3831650445]
    assert frame_seed(8, 0) == 3257320810


def test_manifest_and_metadata(tiny_dataset: Path) -> None:
    doc = json.loads((tiny_dataset / "dataset.json").read_text())
    assert doc["status"] == "complete" and doc["format_version"] == 1
    assert doc["frames"] == 10 and len(doc["shards"]) == 3 and doc["seed"] == 7
    assert [c["name"] for c in doc["classes"]] == ["background", "table", "arm", "ball", "bucket"]
    assert doc["config"]["randomization"]["ball_radii"] == [0.023, 0.024, 0.025, 0.026, 0.027]
    frames = list(iter_frames(tiny_dataset))
    assert [m["index"] for m in frames] == list(range(10))
    for meta in frames:
        mask = cv2.imread(str(tiny_dataset / meta["mask"]), cv2.IMREAD_UNCHANGED)
        assert np.bincount(mask.ravel(), minlength=5).tolist() == meta["class_pixels"]
        K, T = np.array(meta["K"]), np.array(meta["T_cam_world"])
        uvw = K @ (T[:3, :3] @ meta["ball_xyz_world"] + T[:3, 3])
        np.testing.assert_allclose(uvw[:2] / uvw[2], meta["ball_uv_px"], atol=1e-9)
        assert meta["seed"] == frame_seed(7, meta["index"])
        r = meta["randomization"]
        assert {"ball_mode", "light", "camera", "appearance", "distractors"} <= set(r)


def test_ball_true_centre_lies_in_its_mask_when_visible(tmp_path: Path) -> None:
    job = RenderJob(frames=60, seed=3, resolution=64, shard_size=60)
    render_dataset(job, tmp_path / "d", workers=1)
    checked = 0
    for meta in iter_frames(tmp_path / "d"):
        if meta["ball_in_view"] and meta["ball_visible_fraction"] > 0.9:
            mask = cv2.imread(str(tmp_path / "d" / meta["mask"]), cv2.IMREAD_UNCHANGED)
            u, v = np.round(meta["ball_uv_px"]).astype(int)
            assert mask[v, u] == CLASS_IDS["ball"], meta["index"]
            checked += 1
        if not meta["ball_in_view"]:
            assert meta["ball_pixels"] < np.pi * meta["ball_radius_px"] ** 2
    assert checked > 30


def _render_cmd(out: Path, frames: int = 150) -> list[str]:
    """A render long enough (50 shards) that a kill after its second shard lands mid-render on
    a fast CPU too."""
    return [sys.executable, "-m", "datagen", "render", "--out", str(out), "--frames", str(frames),
            "--seed", "5", "--resolution", "64", "--shard-size", "3", "--workers", "1"]


@pytest.mark.slow
def test_resume_after_kill_9_gives_identical_bytes(tmp_path: Path) -> None:
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    subprocess.run(_render_cmd(whole), check=True, capture_output=True)
    proc = subprocess.Popen(_render_cmd(killed), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list((killed / "shards").glob("0000[0-9]"))) < 2:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    doc = json.loads((killed / "dataset.json").read_text())
    assert doc["status"] == "incomplete"  # it really was interrupted
    # Nothing half-written under a final name: every finished shard checks out.
    for shard in (killed / "shards").glob("0000?"):
        for line in (shard / "SHA256SUMS").read_text().splitlines():
            digest, name = line.split("  ")
            import hashlib

            assert hashlib.sha256((shard / name).read_bytes()).hexdigest() == digest
    subprocess.run(_render_cmd(killed), check=True, capture_output=True)
    assert_same_tree(whole, killed)


def test_resume_discards_a_partial_shard(tiny_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "d"
    render_dataset(TINY, out, workers=1)
    # Simulate a crash mid-shard: shard 1 back to .partial with a junk file, manifest incomplete.
    (out / "shards" / "00001").rename(out / "shards" / "00001.partial")
    (out / "shards" / "00001.partial" / "000004.rgb.png").write_bytes(b"junk")
    doc = json.loads((out / "dataset.json").read_text())
    doc.update(status="incomplete", shards=[])
    (out / "dataset.json").write_text(json.dumps(doc))
    result = render_dataset(TINY, out, workers=1)
    assert result.rendered_frames == 4
    assert_same_tree(tiny_dataset, out)


def test_refuses_to_mix_configs_unless_overwrite(tiny_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "d"
    render_dataset(TINY, out, workers=1)
    other = dataclasses.replace(TINY, seed=8)
    with pytest.raises(UserError, match="another config or seed.*seed"):
        render_dataset(other, out, workers=1)
    render_dataset(other, out, workers=1, overwrite=True)
    assert json.loads((out / "dataset.json").read_text())["seed"] == 8


def test_refuses_a_non_empty_folder_that_is_no_dataset(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(UserError, match="not empty"):
        render_dataset(TINY, tmp_path, workers=1)
    assert (tmp_path / "notes.txt").read_text() == "mine"


@pytest.mark.slow
def test_ray_backend_gives_the_same_bytes(tiny_dataset: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray")
    render_dataset(TINY, tmp_path / "ray", backend="ray")
    assert_same_tree(tiny_dataset, tmp_path / "ray")
