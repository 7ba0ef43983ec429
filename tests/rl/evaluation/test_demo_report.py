"""``python -m rl report``: the demo page joins the stages' files, and says which one is missing."""

from __future__ import annotations

import json
from pathlib import Path

from rl.cli import main


def _write(path: Path, obj: dict) -> None:
    path.mkdir(parents=True, exist_ok=True)
    (path / "metrics.json" if path.suffix != ".json" else path).write_text(json.dumps(obj))


def _stages(demo: Path) -> list[str]:
    (demo / "data" / "train").mkdir(parents=True)
    (demo / "data" / "train" / "dataset.json").write_text(json.dumps({
        "frames": 12, "resolution": 64, "seed": 1, "config": {"preset": "full"},
        "class_fraction": {"background": 0.2, "table": 0.7, "arm": 0.05, "ball": 0.01, "bucket": 0.04}}))
    err = {"mm": {"median": 0.91, "p95": 2.5}}
    _write(demo / "vision", {
        "data": "test", "frames": 5, "checkpoint": "ckpt", "miou": 0.951,
        "iou": {"background": 0.99, "table": 0.99, "arm": 0.9, "ball": 0.91, "bucket": 0.97},
        "ball_detection": {"found_rate": 0.996, "frames_should_find": 5},
        "ball_error_on_table": {"unet_refined": err}, "bucket_error": {"unet_fit": err}})
    _write(demo / "eval", {"ys": [0.005, 0.1], "episodes_per_condition": 20, "results": {
        "ppo (detector)": [{"success_rate": 0.95, "ci_low": 0.76, "ci_high": 0.99}] * 2}})
    return ["report", "--demo", str(demo), "--dataset", str(demo / "data" / "train"),
            "--vision", str(demo / "vision"), "--evaluation", str(demo / "eval")]


def test_report_joins_the_stages(tmp_path: Path, capsys) -> None:
    argv = _stages(tmp_path)
    assert main(argv) == 0
    page = (tmp_path / "report.md").read_text()
    assert "0.951" in page and "0.91" in page and "95% (76%-99%)" in page and "12 frames" in page
    assert str(tmp_path / "report.md") in capsys.readouterr().out


def test_report_names_the_missing_stage(tmp_path: Path, capsys) -> None:
    argv = _stages(tmp_path)
    (tmp_path / "eval" / "metrics.json").unlink()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "eval/metrics.json: missing" in err[0]
