"""``python -m vision``: help, user errors in one line, an end-to-end benchmark."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from vision.cli import main


@pytest.mark.parametrize("command", ["train", "benchmark"])
def test_every_command_has_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command, "--help"]) == 0
    text = capsys.readouterr().out
    for option in {"train": ["--data", "--val", "--out", "--epochs", "--batch-size", "--image-size",
                             "--seed", "--resume", "--crop"],
                   "benchmark": ["--detector", "--data", "--out"]}[command]:
        assert option in text


def test_a_missing_dataset_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--data", str(tmp_path / "nope"), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0]


@pytest.mark.slow
def test_benchmark_writes_its_report(tiny_run: Path, tiny_dataset: Path, tmp_path: Path) -> None:
    out, run = tmp_path / "report", Path(shutil.copytree(tiny_run, tmp_path / "run"))  # ONNX writes model.onnx
    assert main(["benchmark", "--detector", str(run), "--data", str(tiny_dataset),
                 "--out", str(out), "--latency-repeats", "2", "--gallery", "4"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["iou"]) == {"background", "table", "arm", "ball", "bucket"}
    assert 0.0 <= metrics["miou"] <= 1.0
    assert {"unet_hough", "unet_refined", "gt_hough", "gt_moments"} <= set(metrics["ball_error_on_table"])
    native = metrics["precision"]["bf16_native"]
    assert {"fp32_batch1", "fp32_batch8", "onnxruntime_batch8"} <= set(metrics["latency"])
    assert ("bf16_batch8" in metrics["latency"]) == native  # emulated bf16 is not timed
    # the geometry on ground-truth masks is accurate even at 64x64
    assert metrics["ball_error_on_table"]["gt_moments"]["px"]["median"] < 0.5
    text = (out / "report.md").read_text()
    assert "mIoU" in text and "unet_refined" in text
    for name in ("error_histograms.png", "worst_frames.png"):
        assert (out / name).stat().st_size > 1000


def test_benchmark_refuses_a_resolution_mismatch(tiny_run: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from tests.vision.conftest import render

    data = render(tmp_path / "d32", frames=2, resolution=32)
    assert main(["benchmark", "--detector", str(tiny_run), "--data", str(data), "--out", str(tmp_path / "r"),
                 "--no-latency"]) == 2
    assert "input size" in capsys.readouterr().err
