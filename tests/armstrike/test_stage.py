"""armstrike.stage: a stage's folder remembers its command; a killed stage goes on, a changed one starts over."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from armstrike.stage import main, read_record


def _cmd(tmp_path: Path, text: str) -> list[str]:
    """A command that appends ``text`` to OUT/log and writes OUT/part (a stand-in for a tool's output)."""
    code = (f"import pathlib; p = pathlib.Path({str(tmp_path / 'out')!r}); "
            f"(p / 'log').open('a').write({text!r}); (p / 'part').write_text('x')")
    return [sys.executable, "-c", code]


def test_a_stage_runs_once_and_records_its_provenance(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main([str(out), "--", *_cmd(tmp_path, "a")]) == 0
    rec = read_record(out)
    assert rec is not None and rec["done"] is True and rec["wall_time_s"] >= 0
    assert {"commit", "cpu", "cores", "command"} <= set(rec)
    assert main([str(out), "--", *_cmd(tmp_path, "a")]) == 0  # done: nothing runs again
    assert (out / "log").read_text() == "a"


def test_a_killed_stage_goes_on_with_its_resume_command_and_keeps_its_files(tmp_path: Path) -> None:
    out = tmp_path / "out"
    fail = [sys.executable, "-c", f"import pathlib; (pathlib.Path({str(out)!r}) / 'log').write_text('1'); raise SystemExit(3)"]
    assert main([str(out), "--", *fail]) == 3
    rec = read_record(out)
    assert rec is not None and rec["done"] is False
    resume = f"{sys.executable} -c \"import pathlib; (pathlib.Path('{out}') / 'log').open('a').write('2')\""
    assert main([str(out), "--resume", resume, "--", *fail]) == 0  # the same command: it goes on
    assert (out / "log").read_text() == "12"
    assert read_record(out)["done"] is True  # type: ignore[index]


def test_another_command_starts_the_folder_over(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main([str(out), "--", *_cmd(tmp_path, "a")]) == 0
    (out / "stale").write_text("from the earlier inputs")
    assert main([str(out), "--", *_cmd(tmp_path, "b")]) == 0
    assert (out / "log").read_text() == "b" and not (out / "stale").exists()


def test_a_killed_stage_that_cannot_go_on_starts_over_and_one_that_can_runs_again(tmp_path: Path) -> None:
    out = tmp_path / "out"
    fail = [sys.executable, "-c", f"import pathlib; (pathlib.Path({str(out)!r}) / 'log').open('a').write('1'); raise SystemExit(3)"]
    assert main([str(out), "--", *fail]) == 3
    (out / "half-written").write_text("x")
    assert main([str(out), "--", *fail]) == 3  # no --resume: the folder starts over
    assert (out / "log").read_text() == "1" and not (out / "half-written").exists()
    assert main([str(out), "--resume", "same", "--", *fail]) == 3  # the same command again, the folder kept
    assert (out / "log").read_text() == "11"


@pytest.mark.parametrize("argv", [[], ["out"], ["out", "--"], ["out", "--resume", "--", "true"], ["--", "true"]])
def test_a_malformed_call_is_one_usage_line_and_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    assert capsys.readouterr().err.startswith("usage: python -m armstrike.stage OUT")
