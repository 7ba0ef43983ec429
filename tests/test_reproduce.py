"""make reproduce's smoke profile end to end: DVC runs every stage once, writes the results page,
skips everything the second time, and reruns only what a changed budget touches."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from rl.evaluation.results_page import _warm_start_s, budget_rows

ROOT = Path(__file__).resolve().parents[1]
DVC = Path(sys.executable).with_name("dvc")
PACKAGES = ("kinematics", "sim", "datagen", "vision", "rl", "armstrike")


def _repro(cwd: Path, *args: str) -> str:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    r = subprocess.run([str(DVC), "repro", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return r.stdout


@pytest.mark.slow
def test_the_smoke_profile_runs_every_stage_once_then_only_what_a_change_touches(tmp_path: Path) -> None:
    if not DVC.is_file():
        pytest.fail(f"{DVC} is missing: make venv installs dvc (the dev extra)")
    # a copy of the stages' code and files: DVC hashes the packages' folders as their code
    for name in PACKAGES:
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in ("dvc.yaml", "reproduce.yaml", ".dvcignore", ".gitignore"):
        shutil.copy(ROOT / name, tmp_path / name)
    # as in a clone: a Git work tree with the project's own ignores and DVC config (which must not
    # trip over its own git-ignored dvc.lock)
    subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
    (tmp_path / ".dvc").mkdir()
    for name in ("config", ".gitignore"):
        shutil.copy(ROOT / ".dvc" / name, tmp_path / ".dvc" / name)

    first = _repro(tmp_path, "results@smoke")
    page = (tmp_path / "runs/reproduce/smoke/results/results.md").read_text()
    assert "smoke profile" in page and "## The detector" in page and "## The aim level" in page
    prov = json.loads((tmp_path / "runs/reproduce/smoke/results/provenance.json").read_text())
    assert {"data", "detector", "aim_oracle", "aim_report", "paper_report", "tracking", "aim_perception",
            "aim_perception_report", "aim_data", "aim_detector"} <= set(prov["stages"])
    assert all(rec["done"] and rec["cpu"] and rec["commit"] for rec in prov["stages"].values())
    unmeasured = {f["figure"] for f in prov["figures"] if f["value"] == "not measured"}
    # a detector of one smoke epoch finds no ball, so it has no ball error; every other figure is there
    assert unmeasured <= {"ball world error on the table, median / p95"}, unmeasured
    assert "| ppo at y = 0.005 m (Fig. 9) |" in page and "| scripted striker, the level's resets, oracle |" in page
    # aim's PPO is the shipped chain's, and the page says so from its runs' config.json; the paper level's is not
    assert "| ppo (warm-started from the striker), the level's resets, oracle |" in page
    assert page.count("warm-started from the striker") == 1
    # the shipped chain's last stage: each seed of aim's stage from the state, then through the tracker
    # of the profile's detector trained on aim's own frames, the two reported on the same episodes
    section = page.split("## The aim level through the tracker")[1].split("\n## ")[0]
    for row in ("ppo from the state, the level's resets, tracker (scene)",
                "ppo then through the tracker, the level's resets, tracker (scene)"):
        assert f"| {row} | " in section and f"| {row} | not measured" not in section, section
    tuned = json.loads((tmp_path / "runs/reproduce/smoke/aim_perception/s0/config.json").read_text())
    assert tuned["env_id"] == "BucketStrikeAim-Tracker-v0" and tuned["args"]["init_from"].endswith("aim_oracle/s0")
    assert tuned["args"]["detector"].endswith("aim_detector/run")
    assert "Running stage 'data@smoke'" in first

    again = _repro(tmp_path, "results@smoke")
    assert "Running stage" not in again  # nothing changed: every stage is skipped

    spec = yaml.safe_load((tmp_path / "reproduce.yaml").read_text())
    spec["profiles"]["smoke"]["bench_frames"] = 32
    (tmp_path / "reproduce.yaml").write_text(yaml.safe_dump(spec))
    changed = _repro(tmp_path, "results@smoke")
    ran = {line.split("'")[1] for line in changed.splitlines() if line.startswith("Running stage")}
    assert ran == {"render_benchmark@smoke", "results@smoke"}, changed[-2000:]


def test_the_budget_table_covers_every_stage_of_a_profile_and_scales() -> None:
    rows = budget_rows("quick")
    stages = [s for s, _, _ in rows]
    assert stages[:3] == ["data", "detector", "detector_benchmark"] and "oracle@quick-aim" in stages
    assert "perception@quick-aim" in stages and "perception_report@quick-aim" in stages
    assert all(h > 0 for _, _, h in rows)
    doubled = budget_rows("quick", 2.0)
    assert [round(2 * h, 9) for _, _, h in rows] == [round(h, 9) for _, _, h in doubled]
    assert "warm-started" in next(what for s, what, _ in rows if s == "oracle@quick-aim")
    full, quick = sum(h for *_, h in budget_rows("full")), sum(h for *_, h in rows)
    smoke = sum(h for *_, h in budget_rows("smoke"))
    assert full > quick > smoke > 0


def test_a_warm_start_counts_its_episodes_and_its_fit_in_the_budget() -> None:
    assert _warm_start_s("--vec dummy") == 0.0
    small = _warm_start_s("--warm-start striker --warm-start-episodes 4 --warm-start-updates 20")
    assert _warm_start_s("--warm-start striker") > _warm_start_s("--warm-start striker --warm-start-updates 20") > small > 0
