"""One word per concept across the CLIs: the earlier flags and subcommand names stay accepted."""

from __future__ import annotations

import pytest

from datagen.cli import main as datagen_main
from rl.cli import main as rl_main
from sim.cli import main as sim_main
from vision.cli import main as vision_main

_CASES = [
    (rl_main, ["evaluate", "--policy"], ["evaluate", "--model"]),
    (rl_main, ["level-report", "--policies"], ["level-report", "--runs"]),
    (rl_main, ["level-report", "--fig9-policies"], ["level-report", "--fig9-runs"]),
    (rl_main, ["export", "--policy"], ["export", "--run"]),
    (rl_main, ["train", "--looks"], ["train", "--appearance"]),
    (vision_main, ["benchmark", "--detector"], ["benchmark", "--checkpoint"]),
    (vision_main, ["train", "--init-from"], ["train", "--init"]),
    (vision_main, ["pareto", "--detectors"], ["pareto", "--checkpoints"]),
    (datagen_main, ["render", "--looks"], ["render", "--preset"]),
]


@pytest.mark.parametrize("main, new, old", _CASES)
def test_the_earlier_flag_names_the_same_option(main, new: list[str], old: list[str],  # noqa: ANN001
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*new[:1], "--help"]) == 0
    text = capsys.readouterr().out
    assert new[1] in text and old[1] in text  # listed together, the new word first in the docs


def test_an_earlier_subcommand_name_warns(caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture[str]) -> None:
    with caplog.at_level("WARNING", logger="armstrike"):
        assert rl_main(["bench", "--help"]) == 0
    assert [r.getMessage() for r in caplog.records] == ["bench is now benchmark (the earlier name still works)"]
    capsys.readouterr()


def test_an_earlier_flag_on_a_run_warns(tmp_path, caplog: pytest.LogCaptureFixture) -> None:  # noqa: ANN001
    with caplog.at_level("WARNING", logger="armstrike"):
        assert rl_main(["scenes", "--level", "aim", "--appearance", "none", "--detector", "colour", "--seeds", "5",
                        "--gates", "0.05", "--out", str(tmp_path / "s"), "--no-progress"]) == 0
    assert [r.getMessage() for r in caplog.records if "is now" in r.getMessage()] == [
        "--appearance is now --looks (the earlier name still works)"]


def test_a_word_another_command_still_uses_does_not_warn(tmp_path, caplog: pytest.LogCaptureFixture) -> None:  # noqa: ANN001
    with caplog.at_level("WARNING", logger="armstrike"):  # rl scan's --model is its landing model, not a policy
        assert rl_main(["scan", "--model", str(tmp_path / "none.json"), "--no-fit"]) == 2
    assert not [r for r in caplog.records if "is now" in r.getMessage()]


@pytest.mark.parametrize("main, old, new", [(rl_main, "bench", "benchmark"), (datagen_main, "bench", "benchmark"),
                                            (sim_main, "bench-render", "render-benchmark")])
def test_an_earlier_subcommand_name_runs_the_renamed_one(main, old: str, new: str,  # noqa: ANN001
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main([old, "--help"]) == 0
    assert f" {new} " in capsys.readouterr().out.split("\n", 1)[0] + " "
