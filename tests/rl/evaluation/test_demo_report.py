"""``python -m rl report``: the demo page joins the stages' files, and says which one is missing."""

from __future__ import annotations

import json
from pathlib import Path

from rl.cli import main
from rl.evaluation.demo_report import _level_section, demo_checks
from rl.evaluation.rollouts import wilson_interval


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


def test_the_level_section_counts_a_fine_tuned_policys_whole_chain(tmp_path: Path) -> None:
    chained = {"run": "rl/models/aim_ppo_s0.json", "algo": "ppo", "timesteps": 245_760, "init_timesteps": 2_752_944,
               "init_from": "runs/ft/ppo_s0/checkpoints/ppo_750000_steps.zip", "env_id": "BucketStrikeAim-Oracle-v0",
               "seed": 0}
    alone = {"run": "runs/x", "algo": "sac", "timesteps": 300_000, "env_id": "BucketStrikeAim-Oracle-v0", "seed": 1}
    lines = _level_section({"episodes": 300, "args": {"seed": 2024}, "pooled": {}, "training": [chained, alone]},
                           tmp_path / "level", tmp_path)
    page = "\n".join(lines)
    assert "trained 2,998,704 env steps (2,752,944 before its last fine-tuning, from `runs/ft/ppo_s0/" in page
    assert "SAC, trained 300,000 env steps on `BucketStrikeAim-Oracle-v0`, seed 1." in page


def _level(ppo_successes: int, pusher_successes: int) -> dict:
    def row(k: int) -> dict:
        lo, hi = wilson_interval(k, 20)
        return {"episodes": 20, "successes": k, "success_rate": k / 20, "ci_low": lo, "ci_high": hi}

    return {"learners": ["ppo"], "pooled": {"random": {"oracle": row(0)},
                                            "no-aim pusher (0.8 m/s)": {"oracle": row(pusher_successes)},
                                            "ppo": {"oracle": [row(ppo_successes)]}}}


def test_the_checks_say_which_step_missed_its_target(tmp_path: Path, capsys) -> None:
    argv = _stages(tmp_path)
    _write(tmp_path / "track", {"episodes": 12, "outcome": {"agreement": 10 / 12}})
    _write(tmp_path / "aim", {**_level(20, 2), "episodes": 20, "args": {"seed": 1}})
    assert main(argv + ["--tracking", str(tmp_path / "track"), "--level", str(tmp_path / "aim")]) == 0
    out = capsys.readouterr().out
    assert "met    the detector's mIoU (test set): 0.951" in out
    assert "met    PPO through the detector: 95%" in out
    assert "MISSED the tracker judges the outcomes: 10 of 12 episodes (target >= 90%)" in out
    assert "met    aim: the shipped policy beats the baselines" in out
    assert "| the tracker judges the outcomes | 10 of 12 episodes | >= 90% | MISSED |" in (tmp_path / "report.md").read_text()


def test_a_policy_inside_the_pushers_interval_does_not_beat_it() -> None:
    vision = {"miou": 0.849}
    evaluation = {"ys": [0.05], "results": {"ppo (detector)": [{"success_rate": 1.0}]}}
    checks = {c.step: c for c in demo_checks(vision, evaluation, level=_level(12, 8))}
    assert not checks["the detector's mIoU (test set)"].met
    assert checks["PPO through the detector"].figure == "not evaluated" and not checks["PPO through the detector"].met
    assert not checks["aim: the shipped policy beats the baselines"].met
    assert demo_checks(vision, evaluation, level=_level(19, 8))[-1].met
