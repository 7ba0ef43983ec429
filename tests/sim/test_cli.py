"""``python -m sim`` in-process: outputs, and one clear line for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from sim.cli import main


def test_snapshot_writes_frame_mask_and_pictures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["snapshot", "--out", str(tmp_path), "--resolution", "64"]) == 0
    frame = iio.imread(tmp_path / "frame.png")
    assert frame.shape == (64, 64, 3)
    assert iio.imread(tmp_path / "mask.png").shape == (64, 64, 3)
    assert iio.imread(tmp_path / "arm.png").ndim == 3
    meta = json.loads((tmp_path / "snapshot.json").read_text())
    assert np.allclose(meta["tip_xyz_world"], [0.72, 0.0, 0.0])
    assert all(n > 0 for n in meta["class_pixels"])  # the bat is in view
    assert str(tmp_path) in capsys.readouterr().out
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary files left behind


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["snapshot", "--resolution", "8"], "--resolution 8: must lie in [32, 1024]"),
        (["snapshot", "--tip-xyz", "3", "0", "0"], "not reachable"),
        (["snapshot", "--tip-xyz", "nan", "0", "0"], "--tip-xyz x nan: must be a finite number"),
    ],
)
def test_bad_input_gives_one_line_and_status_2(argv, message, tmp_path, capsys) -> None:
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "o").exists()  # refused before the folder was made


def test_unwritable_output_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["snapshot", "--out", str(blocker / "sub")]) == 2
    assert "cannot create output folder" in capsys.readouterr().err


def test_help_exits_zero(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["snapshot", "--help"]) == 0
    assert "--resolution" in capsys.readouterr().out
