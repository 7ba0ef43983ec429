"""Motion blur: a blurred frame measures the ball at mid-exposure, and the tracker says so."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tests.vision.tracking.test_tracker import CONFIG, observe, simulate, track
from vision.tracking.manifest import exposure_lag_s

LAG = 0.5 / 240  # 8 ms of exposure at 240 Hz physics: two renders, half a step apart on average


def test_a_blurred_rolling_ball_is_put_where_it_is_at_the_frames_time() -> None:
    xyz, v = simulate(0.025, (0.58, 0.0), (1.0, 0.1), rest=20, frames=22)
    seen = xyz - LAG * v  # the silhouette's centre: the ball at mid-exposure
    rolling = slice(28, 42)  # past the slide, before the edge (0.89 m)
    assert xyz[41, 0] < 0.89 and np.all(np.linalg.norm(v[rolling], axis=1) < 0.75)
    errors = {}
    for lag in (0.0, LAG):
        err = []
        for seed in range(4):
            _, states = track(observe(seen, 0.025, np.random.default_rng(seed)),
                              config=replace(CONFIG, exposure_lag_s=lag))
            err += [np.linalg.norm(s.xyz - p) for s, p in zip(states[rolling], xyz[rolling], strict=True)]
        errors[lag] = 1000 * np.median(err)
    assert errors[0.0] == pytest.approx(1000 * LAG * np.hypot(1.0, 0.1) * 5 / 7, rel=0.35)  # the lag, mm
    assert errors[LAG] < 0.5 * errors[0.0]


@pytest.mark.parametrize(("exposure", "lag"), [(0.0, 0.0), (0.004, 0.0), (0.008, 0.5 / 240), (1 / 60, 1.5 / 240)])
def test_the_lag_follows_the_renders_the_exposure_averages(exposure: float, lag: float) -> None:
    assert exposure_lag_s(exposure, {"time_step": 1 / 240, "substeps": 4}) == pytest.approx(lag)


def test_the_true_masks_are_not_blurred(tiny_sequences: Path, tmp_path: Path) -> None:
    import json

    from vision.cli import main

    blurred = Path(shutil.copytree(tiny_sequences, tmp_path / "blurred"))
    doc = json.loads((blurred / "dataset.json").read_text())
    doc["config"]["exposure_s"] = 0.008  # as render-seq --exposure-s 0.008 records it
    (blurred / "dataset.json").write_text(json.dumps(doc))
    assert main(["track-benchmark", "--detector", "truth", "--data", str(blurred), "--out", str(tmp_path / "r"),
                 "--threads", "1", "--max-episodes", "1"]) == 0
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["exposure_s"] == 0.008 and m["tracker_config"]["exposure_lag_s"] == 0.0
