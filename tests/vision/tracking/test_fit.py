"""``python -m vision fit-tracker``: the tracker's noise fitted to a detector's residuals."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from armstrike import UserError
from tests.vision.conftest import rehash
from vision.tracking.fit import fit_noise
from vision.tracking.noise import TRACKER_NOISE_FORMAT, read_tracker_noise
from vision.tracking.types import TrackerConfig


def test_the_fit_finds_a_wider_mask_and_a_noisier_centre() -> None:
    rng = np.random.default_rng(0)
    n = 4000
    true_r = rng.uniform(4.0, 6.0, n)
    true_uv = rng.uniform(10, 100, (n, 2))
    det_r = 1.05 * true_r + rng.normal(0, 0.3, n)  # masks 5 % wide, 0.3 px of radius noise
    det_uv = true_uv + rng.normal(0, 0.5, (n, 2))
    partial = np.zeros(n, bool)
    partial[:500] = True
    det_uv[:500] += rng.normal(0, 2.0, (500, 2))  # partly hidden balls: 2 px more
    base = TrackerConfig()
    fit = fit_noise(det_uv, true_uv, det_r, true_r, partial, base)["fields"]
    assert fit["radius_px_scale"] == pytest.approx(base.radius_px_scale * 1.05, rel=0.01)
    assert fit["sigma_r_px"] == pytest.approx(np.hypot(base.sigma_r_px, 0.3), rel=0.1)
    assert fit["sigma_uv_px"] == pytest.approx(np.hypot(base.sigma_uv_px, 0.5), rel=0.1)
    assert fit["sigma_uv_partial_px"] == pytest.approx(max(base.sigma_uv_partial_px, np.hypot(0.5, 2.0)), rel=0.1)
    few = fit_noise(det_uv[:10], true_uv[:10], det_r[:10], true_r[:10], partial[:10] & False, base)["fields"]
    assert few["sigma_uv_px"] == base.sigma_uv_px  # too few frames: the truth's value stays


def test_the_fit_finds_the_table_radius_error_per_episode_not_per_frame() -> None:
    """Each episode's ball seen on the table with a bias of its own (3 % std), in the air
    without: the radius the tracker carries into the flight is off by that bias times R,
    however many frames there are; per-frame noise (0.2 px) averages out."""
    rng = np.random.default_rng(1)
    episodes, frames, R = 40, 60, 0.025
    episode = np.repeat(np.arange(episodes), frames)
    on_table = np.tile(np.arange(frames) < 40, episodes)
    bias = rng.normal(0.0, 0.03, episodes)
    true_r = rng.uniform(4.0, 6.0, episode.size)
    det_r = true_r * (1 + np.where(on_table, bias[episode], 0.0)) + rng.normal(0, 0.2, episode.size)
    uv = rng.uniform(10, 100, (episode.size, 2))
    base = TrackerConfig()
    args = (uv, uv, det_r, true_r, np.zeros(episode.size, bool), base)
    fit = fit_noise(*args, episode=episode, on_table=on_table, radius_m=np.full(episode.size, R))["fields"]
    assert fit["radius_flight_sigma_m"] == pytest.approx(np.hypot(base.radius_flight_sigma_m, 0.03 * R), rel=0.25)
    assert fit_noise(*args)["fields"]["radius_flight_sigma_m"] == base.radius_flight_sigma_m  # no episodes given


def _blind_checkpoint(ckpt: Path, out: Path) -> Path:
    """A copy of ``ckpt`` whose segmentation head says "background" at every pixel, whatever
    the frame: a detector that never finds the ball, on any CPU."""
    from safetensors.numpy import load_file, save_file

    out = Path(shutil.copytree(ckpt, out))
    weights = load_file(out / "model.safetensors")
    head = sorted(k for k in weights if k.startswith("segmentation_head."))
    w, b = (k for k in head if k.endswith("weight")), (k for k in head if k.endswith("bias"))
    w_key, b_key = next(w), next(b)
    weights[w_key] = np.zeros_like(weights[w_key])
    bias = np.full_like(weights[b_key], -10.0)
    bias[0] = 10.0  # class 0: background
    weights[b_key] = bias
    save_file(weights, out / "model.safetensors")
    return rehash(out)


@pytest.mark.slow
def test_a_fitted_checkpoint_carries_its_noise_into_the_benchmark(tiny_run: Path, tiny_sequences: Path,
                                                                  tmp_path: Path) -> None:
    from vision.cli import main
    from vision.config import FitTrackerArgs
    from vision.detector import Detector
    from vision.tracking.fit import fit_tracker

    ckpt = Path(shutil.copytree(tiny_run / "best", tmp_path / "ckpt"))
    blind = _blind_checkpoint(ckpt, tmp_path / "blind")
    # a network that never finds a ball leaves nothing to fit: one clear line, nothing written
    with pytest.raises(UserError, match="where both found the ball"):
        fit_tracker(FitTrackerArgs(checkpoint=blind, data=tiny_sequences, threads=1, device="cpu"))
    assert not (blind / "tracker.json").exists()
    fields = {"radius_px_scale": 1.0, "sigma_r_px": 0.4, "sigma_uv_px": 0.6, "sigma_uv_partial_px": 2.0}
    (ckpt / "tracker.json").write_text(json.dumps({"format": TRACKER_NOISE_FORMAT, "fields": fields}))
    assert Detector.load(ckpt, device="cpu").tracker_noise == fields
    out = tmp_path / "bench"
    assert main(["track-benchmark", "--detector", str(ckpt), "--data", str(tiny_sequences), "--out", str(out),
                 "--max-episodes", "1", "--threads", "1", "--device", "cpu"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["tracker_noise"].startswith("fitted") and m["tracker_config"]["sigma_uv_px"] == 0.6
    assert main(["track-benchmark", "--detector", str(ckpt), "--data", str(tiny_sequences), "--out", str(out),
                 "--max-episodes", "1", "--threads", "1", "--device", "cpu", "--tracker-noise", "truth"]) == 0
    assert json.loads((out / "metrics.json").read_text())["tracker_config"]["sigma_uv_px"] == TrackerConfig().sigma_uv_px
    (ckpt / "tracker.json").write_text(json.dumps({"format": TRACKER_NOISE_FORMAT, "fields": {"sigma_typo": 1}}))
    with pytest.raises(UserError, match="unknown fields"):
        read_tracker_noise(ckpt)


def test_a_corrupt_tracker_json_does_not_stop_fit_tracker_from_rewriting_it(tiny_run: Path, tmp_path: Path) -> None:
    from vision.detector import Detector

    ckpt = Path(shutil.copytree(tiny_run / "best", tmp_path / "ckpt"))
    (ckpt / "tracker.json").write_text("{not json")
    with pytest.raises(UserError, match="fit-tracker"):
        Detector.load(ckpt, device="cpu")
    assert Detector.load(ckpt, device="cpu", tracker_noise=False).tracker_noise is None  # what fit-tracker loads
