"""``python -m rl scenes``: named and scanned resets, each played once per jump gate; the gate
reaches detector mode's filter and is refused where the tracker gates its own."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from armstrike import UserError
from rl.cli import main
from rl.evaluation.scenes import _filters
from rl.perception.config import JUMP_M
from rl.spec import resolve_spec
from rl.vec.factory import make_env


@pytest.mark.parametrize("gate", [0.0, 0.12])
def test_the_jump_gate_reaches_the_filter(gate: float) -> None:
    env = make_env(resolve_spec("BucketStrikeAim-Detector-v0", "colour", jump_gate_m=gate))
    try:
        assert [f.jump_m for f in _filters(env)] == [gate]
    finally:
        env.close()


def test_the_tracker_refuses_the_detectors_gate() -> None:
    with pytest.raises(UserError, match="tracker mode gates"):
        make_env(resolve_spec("BucketStrikeAim-Tracker-v0", "colour", jump_gate_m=0.0))
    assert resolve_spec("BucketStrikeAim-Detector-v0", "colour").perception.jump_gate_m == JUMP_M
    from rl.perception.options import PerceptionArgs

    assert PerceptionArgs().jump_gate_m == JUMP_M  # the option's default is the filter's


def test_scenes_plays_named_and_scanned_resets_per_gate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "scenes"
    assert main(["scenes", "--level", "BucketStrikeAim", "--detector", "colour", "--seeds", "7", "--scan", "2",
                 "--scan-seed", "7", "--worst", "2", "--gates", "0", "0.05", "--out", str(out), "--no-progress"]) == 0
    doc = json.loads((out / "scenes.json").read_text())
    assert doc["gates"] == [0.0, 0.05] and doc["policies"] == ["striker"]
    assert doc["scan"]["resets"] == 2 and len(doc["scan"]["worst"]) == 2
    seeds = [r["seed"] for r in doc["rows"]]
    assert seeds[0] == 7 and seeds == [7, 8]  # the scan's 7 is the named one, played once
    assert [r["scanned"] for r in doc["rows"]] == [False, True]
    for row in doc["rows"]:
        for e in row["by_gate"].values():
            assert e["frames"] == e["steps"] + 1 and 0 <= e["ball_reads"] <= e["frames"]
            assert e["outcome"] in ("success", "no contact", "fouled", "short", "long", "wide")
    text = (out / "scenes.md").read_text()
    assert "| 7 | striker |" in text and "| 8 (scan) | striker |" in text and "Scanned 2 resets" in text
    assert doc["command"].startswith("python -m rl scenes --level BucketStrikeAim --detector colour")
    capsys.readouterr()


@pytest.mark.parametrize("words, message", [
    (["--seeds", "1"], "needs --detector"),
    (["--detector", "colour"], "give the resets to play"),
    (["--detector", "colour", "--seeds", "1", "--jump-gate-m", "0"], "give the gates there"),
    (["--detector", "colour", "--seeds", "1", "--gates", "2"], "--gates"),
    (["--detector", "colour", "--seeds", "1", "--level", "BucketStrikeRolling"], "no id BucketStrikeRolling-Detector-v0"),
])
def test_scenes_refuses_bad_input_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], words: list[str],
                                              message: str) -> None:
    assert main(["scenes", *words, "--out", str(tmp_path / "never")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "never").exists()
