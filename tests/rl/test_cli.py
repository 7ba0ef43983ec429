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
        (["evaluate", "--policy", "/no/such/run"], "not a run folder"),
        (["evaluate", "--episodes", "0"], "--episodes"),
    ],
)
def test_user_errors_print_one_line_and_exit_2(argv: list[str], message: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*argv, "--out", str(tmp_path / "x")] if argv[0] == "train" and "--resume" not in argv
                else argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and message in err[0]


EXPECTED_COMMANDS = ("train", "tune", "export", "evaluate", "benchmark", "report", "scan", "level-report",
                     "calibration-benchmark", "fit-noise", "scenes", "results", "budget")
"""The commands docs/cli.md and the README document (a command gone, or one added unlisted, fails)."""


def test_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    usage = capsys.readouterr().out.split("\n", 1)[0]  # usage: python -m rl [-h] {train,tune,...}
    assert usage[usage.index("{") + 1:usage.index("}")].split(",") == list(EXPECTED_COMMANDS)


@pytest.mark.parametrize("command", EXPECTED_COMMANDS)
def test_each_command_has_its_own_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command, "--help"]) == 0
    assert capsys.readouterr().out.startswith(f"usage: python -m rl {command} ")


def test_oracle_bench_measures_something() -> None:
    assert bench_oracle(300, "random") > 0 and bench_oracle(300, "striker") > 0


