"""``python -m rl evaluate`` in-process: the scripted striker alone, in oracle and tracker mode."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rl.cli import main


@pytest.mark.slow
def test_the_striker_can_be_evaluated_in_tracker_mode(tmp_path: Path) -> None:
    out = tmp_path / "t"
    assert main(["evaluate", "--episodes", "2", "--ys", "0.05", "--modes", "tracker", "--detector", "colour",
                 "--no-gif", "--n-envs", "2", "--vec", "dummy", "--out", str(out), "--no-progress"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics["results"]) == ["striker (tracker)"]
    assert metrics["results"]["striker (tracker)"][0]["success_rate"] == 1.0


def test_the_striker_alone_can_be_evaluated(tmp_path: Path) -> None:
    out = tmp_path / "s"
    assert main(["evaluate", "--episodes", "2", "--ys", "0.05", "--modes", "oracle", "--no-gif",
                 "--no-baselines", "--n-envs", "2", "--out", str(out), "--no-progress"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics["results"]) == ["striker (oracle)"]
    prov = metrics["provenance"]  # where and on what it ran
    assert prov["cpu_model"] and prov["commit"] and prov["cores"] >= 1 and prov["wall_s"] > 0
