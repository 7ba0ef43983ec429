"""``python -m rl`` in-process: the commands, their user errors, bench (train: tests/rl/training)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rl.cli import main
from rl.evaluation.timing import bench_oracle


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--env", "Nope-v0"], "is not registered"),
        (["train", "--env", "BucketStrike-Detector-v0"], "--detector"),
        (["train", "--env", "BucketStrike-Detector-v0", "--detector", "/no/such.ckpt"], "does not exist"),
        (["train", "--resume", "/no/such/run"], "not a run folder"),
        (["train", "--init-from", "/no/such/run"], "has no model.zip"),
        (["train", "--init-from", "/a", "--resume", "/b"], "not both"),
        (["evaluate", "--model", "/no/such/run"], "not a run folder"),
        (["evaluate", "--episodes", "0"], "--episodes"),
    ],
)
def test_user_errors_print_one_line_and_exit_2(argv: list[str], message: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*argv, "--out", str(tmp_path / "x")] if argv[0] == "train" and "--resume" not in argv
                else argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and message in err[0]


def test_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    assert all(c in text for c in ("train", "evaluate", "bench"))


def test_oracle_bench_measures_something() -> None:
    assert bench_oracle(300, "random") > 0 and bench_oracle(300, "striker") > 0


