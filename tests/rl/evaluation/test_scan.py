"""``python -m rl scan`` in-process: a refitted landing model the striker can use, the tolerance."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rl.cli import main
from rl.policies.aim_striker import LandingModel


@pytest.mark.slow
def test_the_scan_refits_a_model_the_striker_can_use_and_writes_the_tolerance(tmp_path) -> None:  # noqa: ANN001
    model = tmp_path / "landing.json"
    assert main(["scan", "--strikes", "40", "--model", str(model), "--episodes", "2", "--n-envs", "1",
                 "--speed-scales", "1.0", "1.6", "--angles-deg", "0", "8", "--out", str(tmp_path / "scan")]) == 0
    fitted = LandingModel.load(model)
    assert fitted.geometry == LandingModel.load().geometry and fitted.points >= 20
    assert abs(fitted.speed_for(np.array([0.7, 0.0]), np.array([1.05, 0.0]))
               - LandingModel.load().speed_for(np.array([0.7, 0.0]), np.array([1.05, 0.0]))) < 0.15
    tol = json.loads((tmp_path / "scan" / "tolerance.json").read_text())
    assert [r["value"] for r in tol["curves"]["speed_scale"]] == [1.0, 1.6]
    assert (tmp_path / "scan" / "tolerance.png").is_file() and (tmp_path / "scan" / "landing.csv").is_file()
    assert main(["scan", "--strikes", "5", "--model", str(model)]) == 2  # one error line


def test_no_fit_measures_another_levels_striker_with_the_committed_model(tmp_path, capsys) -> None:  # noqa: ANN001
    out = tmp_path / "scan"
    assert main(["scan", "--env", "BucketStrikeObstacles-Oracle-v0", "--no-fit", "--episodes", "4", "--n-envs", "1",
                 "--speed-scales", "1.0", "--angles-deg", "0", "--out", str(out)]) == 0
    tol = json.loads((out / "tolerance.json").read_text())
    assert tol["curves"]["speed_scale"][0]["success"] >= 0.75  # the obstacle striker, which crosses above the posts
    assert not (out / "landing.csv").exists()
    capsys.readouterr()
    assert main(["scan", "--env", "BucketStrikeRolling-Oracle-v0", "--out", str(out)]) == 2  # a fit off aim
    assert "pass --no-fit to measure this level's tolerance" in capsys.readouterr().err
