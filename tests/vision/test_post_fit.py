"""Obstacle posts: the top disc's fit on the true masks, and networks with the ``obstacle`` class
beside those without it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from armstrike import UserError
from kinematics import PinholeCamera
from tests.vision.conftest import render
from vision.benchmark import benchmark
from vision.checkpoint import _load_tensors, load_matching_state
from vision.config import BenchmarkArgs, DetectorTrainArgs
from vision.data import BASE_CLASS_NAMES, CLASS_NAMES, read_dataset, read_frame
from vision.detector import Detector
from vision.model import build_model
from vision.post_fit import posts_from_mask
from vision.train import train


def test_the_top_disc_fit_finds_every_post_on_the_true_masks(tiny_obstacles: Path) -> None:
    index = read_dataset(tiny_obstacles)
    assert index.class_names == CLASS_NAMES
    scene = index.manifest["config"]["scene"]
    top, radii = scene["table"]["top_z"] + scene["obstacles"]["height_m"], scene["obstacles"]["radii_m"]
    errors, radius_errors = [], []
    for i, meta in enumerate(index.frames):
        _, mask = read_frame(index, i)
        cam = PinholeCamera(np.asarray(meta["K"]), np.asarray(meta["T_cam_world"]), 128, 128)
        found = posts_from_mask(mask == CLASS_NAMES.index("obstacle"), cam, top)
        for x, y, size in meta["randomization"]["obstacles"]:
            if not found:
                continue  # hidden under the arm
            fx, fy, fr = min(found, key=lambda p: np.hypot(p[0] - x, p[1] - y))
            if np.hypot(fx - x, fy - y) < 0.02:  # not merged with a neighbour or cut by the arm
                errors.append(np.hypot(fx - x, fy - y))
                radius_errors.append(fr - radii[size])
    assert len(errors) >= 12
    assert np.median(errors) < 0.0015 and np.median(np.abs(radius_errors)) < 0.003
    assert posts_from_mask(np.zeros((128, 128), bool), cam, top) == []


@pytest.mark.slow
def test_a_net_with_the_obstacle_class_starts_from_one_without(tiny_run: Path, tiny_obstacles: Path,
                                                                tmp_path: Path) -> None:
    old = Detector.load(tiny_run)
    assert old.class_names == BASE_CLASS_NAMES
    model = build_model(classes=len(CLASS_NAMES))
    loaded, total = load_matching_state(tiny_run / "best", model)
    assert loaded == total  # every tensor: the head's first five rows from the old network
    before, after = _load_tensors(tiny_run / "best" / "model.safetensors"), model.state_dict()
    for key in ("segmentation_head.0.weight", "segmentation_head.0.bias"):
        assert before[key].shape[0] == 5 and after[key].shape[0] == 6
        torch.testing.assert_close(after[key][:5], before[key])
    out = tmp_path / "obstacles"
    train(DetectorTrainArgs(data=tiny_obstacles, out=out, init=tiny_run, epochs=1, batch_size=4, val_fraction=0.25,
                    tensorboard=False, keep_epochs=False, seed=0))
    det = Detector.load(out)
    assert det.class_names == CLASS_NAMES and "obstacle_top_z_world" in det.config
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert set(history[-1]["val_iou"]) == set(CLASS_NAMES)
    rgb, _ = read_frame(read_dataset(tiny_obstacles), 0)
    assert isinstance(det.detect(rgb).obstacles, tuple)


def test_frames_with_posts_cannot_join_a_training_set_without_the_class(tiny_dataset: Path, tiny_obstacles: Path,
                                                                        tmp_path: Path) -> None:
    aim = render(tmp_path / "aim", frames=4, resolution=128, level="aim")  # five classes, at the same size
    with pytest.raises(UserError, match="has the classes .* only .*render it with --level obstacles"):
        train(DetectorTrainArgs(data=aim, extra_data=(tiny_obstacles,), out=tmp_path / "r", epochs=1, batch_size=4,
                        tensorboard=False))
    bad = tmp_path / "bad"
    shutil.copytree(tiny_dataset, bad)
    doc = json.loads((bad / "dataset.json").read_text())
    doc["classes"] = doc["classes"][:4]
    (bad / "dataset.json").write_text(json.dumps(doc))
    with pytest.raises(UserError, match=r"classes .* expected .* or its first five: render it again"):
        read_dataset(bad)


@pytest.mark.slow
def test_the_benchmark_reports_the_posts_of_a_dataset_that_has_them(tiny_obstacles: Path, tmp_path: Path) -> None:
    """A five-class network on frames with posts: its IoU covers six classes (none of its labels is
    an obstacle) and the posts' rows give the true masks' fit beside it."""
    aim128 = render(tmp_path / "aim", frames=4, resolution=128, level="aim")
    run = tmp_path / "run128"
    train(DetectorTrainArgs(data=aim128, out=run, epochs=1, batch_size=4, val_fraction=0.25, tensorboard=False, seed=0))
    metrics = benchmark(BenchmarkArgs(checkpoint=run, data=tiny_obstacles, out=tmp_path / "bench", latency=False,
                                      gallery=2))
    assert list(metrics["iou"]) == list(CLASS_NAMES) and metrics["iou"]["obstacle"] == 0.0
    gt, unet = metrics["posts"]["gt_mask"], metrics["posts"]["unet"]
    assert gt["posts"] == unet["posts"] >= 12 and gt["found_rate"] >= 0.8 and gt["position_mm"]["median"] < 1.5
    assert unet["found_rate"] == 0.0
    assert "## Obstacle posts" in (tmp_path / "bench" / "report.md").read_text()
