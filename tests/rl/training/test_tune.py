"""``python -m rl tune``: an Optuna study of tiny trials; its tables and best recipe, a resume,
several workers on one study, and a kill -9 whose trial is run again."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from rl.cli import main

TINY = ["--trial-timesteps", "1000", "--eval-freq", "500", "--eval-episodes", "1", "--n-startup-trials", "1"]


def _study(out: Path):
    import optuna

    return optuna.load_study(study_name="armstrike-aim-ppo", storage=f"sqlite:///{(out / 'study.db').resolve()}")


@pytest.mark.slow
def test_a_study_writes_its_table_and_a_recipe_rl_train_takes(tmp_path: Path, capsys) -> None:
    out = tmp_path / "tune"
    assert main(["tune", "--out", str(out), "--n-trials", "2", *TINY]) == 0
    printed = capsys.readouterr().out
    assert "| trial | state | success |" in printed and "2 trials finished" in printed
    rows = (out / "trials.csv").read_text().splitlines()
    assert rows[0].startswith("trial,state,success,timesteps") and len(rows) == 3
    for n in ("0000", "0001"):
        assert (out / "trials" / n / "config.json").is_file()  # each trial is an rl train run folder
    assert main(["tune", "--out", str(out), "--n-trials", "3", *TINY]) == 0  # resumes: one more
    study = _study(out)
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 3
    run = tmp_path / "run"
    assert main(["train", "--env", "BucketStrikeAim-Oracle-v0", "--recipe", str(out / "best.yml"),
                 "--total-timesteps", "64", "--n-envs", "2", "--ppo.n-steps", "32", "--ppo.batch-size", "32",
                 "--vec", "dummy", "--eval-freq", "64", "--eval-episodes", "1", "--no-progress",
                 "--out", str(run)]) == 0
    recipe = yaml.safe_load((out / "best.yml").read_text())["aim"]
    args = json.loads((run / "config.json").read_text())["args"]
    assert args["normalize"] == recipe["normalize"] and args["ppo"]["gamma"] == recipe["ppo"]["gamma"]


@pytest.mark.slow
def test_two_workers_share_one_study(tmp_path: Path) -> None:
    out = tmp_path / "tune"
    assert main(["tune", "--out", str(out), "--n-trials", "2", "--n-workers", "2", *TINY]) == 0
    study = _study(out)
    finished = [t for t in study.trials if t.state.name == "COMPLETE"]
    assert len(finished) >= 2 and len({t.number for t in finished}) == len(finished)


@pytest.mark.slow
def test_a_trial_killed_by_kill_9_is_run_again_with_its_recipe(tmp_path: Path) -> None:
    out = tmp_path / "tune"
    cmd = [sys.executable, "-m", "rl", "tune", "--out", str(out), "--n-trials", "1", "--heartbeat-grace-s", "3",
           "--trial-timesteps", "1000000", "--eval-freq", "500000", "--eval-episodes", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out / "trials" / "0000" / "config.json").exists():
        time.sleep(0.05)
    assert proc.poll() is None, "the study ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(4)  # past the grace period: the trial's heartbeat is stale
    short = [c if c != "1000000" else "1000" for c in cmd]
    short = [c if c != "500000" else "500" for c in short]
    rerun = subprocess.run(short, capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert "took over the lock" in rerun.stderr
    trials = _study(out).trials
    assert [t.state.name for t in trials] == ["FAIL", "COMPLETE"]
    assert trials[1].params == trials[0].params  # the same recipe, run again
