"""``python -m rl calibration-benchmark``: a few episodes, its outputs and its baseline."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rl.cli import main


def test_a_few_episodes_write_the_figures_beside_the_nominal_baseline(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "calib"
    assert main(["calibration-benchmark", "--episodes", "3", "--native-px", "0", "--out", str(out)]) == 0
    doc = json.loads((out / "calibration.json").read_text())
    nominal, scene = doc["summary"]["nominal"], doc["summary"]["scene (128 px frame)"]
    assert doc["markers"] == 14 and "cores, commit" in doc["machine"]
    assert scene["table_mm"]["max"] < 1.5 < nominal["table_mm"]["median"]  # it beats the uncalibrated camera
    assert scene["fallbacks"] == 0 and scene["markers_used"]["min"] >= 10 and scene["cost_ms"]["median"] > 0
    assert "| table plane error, mm |" in (out / "calibration.md").read_text()
    assert "calibration.json" in capsys.readouterr().out


def test_a_native_resolution_below_the_frame_is_refused_in_one_line(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture) -> None:
    assert main(["calibration-benchmark", "--native-px", "64", "--out", str(tmp_path / "x")]) == 2
    assert "--native-px 64" in capsys.readouterr().err and not (tmp_path / "x").exists()
