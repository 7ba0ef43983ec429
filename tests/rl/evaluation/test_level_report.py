"""``python -m rl level-report`` in-process: every baseline, both protocols, the curves."""

from __future__ import annotations

import json

import pytest

from rl.cli import main
from rl.evaluation.level_text import _noise_words
from tests.pictures import assert_picture
from tests.rl.training.test_train import _train

AIM = "BucketStrikeAim-Oracle-v0"


@pytest.mark.slow
def test_the_level_report_holds_every_baseline_both_protocols_and_the_curves(tmp_path) -> None:  # noqa: ANN001
    run = tmp_path / "run"
    assert _train(run, "--env", AIM) == 0
    out = tmp_path / "report"
    checkpoint = sorted((run / "checkpoints").glob("ppo_*_steps.zip"))[0]  # a run still training
    assert main(["level-report", "--policies", str(run), "--fig9-policies", str(checkpoint), "--detector", "colour",
                 "--episodes", "3", "--tolerance-episodes", "2", "--error-episodes", "3", "--ys", "0.005",
                 "--biases-mm", "0", "30", "--sigmas-mm", "0", "--n-envs", "1", "--out", str(out),
                 "--no-progress"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert {"random", "scripted striker", "ppo", "ppo (Fig. 9 training)"} <= set(m["pooled"])
    assert any(k.startswith("no-aim pusher") for k in m["pooled"]) and len(m["pusher_speeds"]) == 3
    assert m["pooled"]["scripted striker"]["oracle"]["episodes"] == 3
    assert m["provenance"]["cpu_model"] and m["provenance"]["wall_s"] > 0 and m["provenance"]["commit"]
    rnd = m["pooled"]["random"]["oracle"]
    assert sum(rnd["failures"].values()) == rnd["episodes"] - rnd["successes"]
    modes = ["oracle", "oracle (perceiving looks)", "detector (scene)", "detector (nominal)", "detector (frame)"]
    assert m["modes"] == modes and set(m["pooled"]["ppo"]) == set(modes)
    assert set(m["gap_points"]) == set(modes[2:])  # the scene's control is no perception
    assert set(m["pooled"]["ppo (Fig. 9 training)"]) == {"oracle"}
    assert all(m["detector_error"][k]["ball"]["n"] >= 1 for k in modes[2:])
    assert [r["mm"] for r in m["tolerance"]["bias"]["scripted striker"]] == [0.0, 30.0]
    assert [t["timesteps"] for t in m["training"]] == [256, int(checkpoint.stem.split("_")[1])]
    text = (out / "report.md").read_text()
    assert "Our protocol" in text and "y grid" in text and "How the learners were trained" in text
    assert ("| policy | oracle | oracle (perceiving looks) | detector (scene) | detector (nominal) | detector (frame) |"
            in text)
    assert "| detector (scene) | 3 |" in text
    assert (out / "tolerance.png").is_file() and (out / "success_vs_y.png").is_file()
    assert set(m["learning"]) == {"ppo seed 0", "ppo (Fig. 9 training) seed 0"}  # both from the one run
    assert m["learning_groups"] == {"ppo": ["ppo seed 0"], "ppo (Fig. 9 training)": ["ppo (Fig. 9 training) seed 0"]}
    assert m["learning"]["ppo seed 0"]["eval_steps"] == [128.0, 256.0]
    assert m["learners"] == ["ppo", "ppo (Fig. 9 training)"]
    assert "The learners through training" in text and (out / "learning.png").is_file()
    assert (out / "learning_mean.png").is_file()
    assert_picture(out / "learning_reward.png")  # the evaluations' mean reward, beside their success
    assert len(m["learning"]["ppo seed 0"]["eval_reward"]) == 2 and "`learning_reward.png`" in text
    assert "How the episodes failed" in text
    # --replot draws it all again from metrics.json, running no episodes
    for name in ("report.md", "learning_mean.png", "tolerance.png"):
        (out / name).unlink()
    assert main(["level-report", "--replot", "--out", str(out), "--no-progress"]) == 0
    assert (out / "report.md").read_text() == text and (out / "learning_mean.png").is_file()
    assert (out / "tolerance.png").is_file()


def test_replot_needs_a_reports_metrics(tmp_path, capsys) -> None:  # noqa: ANN001
    assert main(["level-report", "--replot", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run the level report into --out first" in err[0], err
    (tmp_path / "metrics.json").write_text("{}")
    assert main(["level-report", "--replot", "--out", str(tmp_path)]) == 2
    assert "not a level report's metrics" in capsys.readouterr().err


def test_a_training_lines_noise_is_one_short_phrase() -> None:
    tails = {"ball_bias_m": 0.001, "ball_bias_quantiles_m": [0.0] * 100 + [0.009]}  # 101 quantiles: no list printed
    assert _noise_words(tails) == ("; estimate noise: ball offset median 0.000 mm, largest 9.000, sigma 0.000 mm; "
                                   "bucket offset 0.000 mm, sigma 0.000 mm")
    assert _noise_words({"ball_bias_m": 0.0}) == "" and _noise_words(None) == ""
    assert _noise_words({"radius": 1}) == "; estimate noise {'radius': 1}"  # a model this code does not know


@pytest.mark.slow
def test_the_obstacles_report_gives_the_posts_read_at_reset(tmp_path) -> None:  # noqa: ANN001
    out = tmp_path / "report"
    assert main(["level-report", "--level", "BucketStrikeObstacles", "--detector", "colour", "--calibrations",
                 "scene", "--episodes", "2", "--tolerance-episodes", "0", "--error-episodes", "4", "--ys", "0.005",
                 "--pusher-speeds", "0.8", "--n-envs", "1", "--out", str(out), "--no-progress"]) == 0
    posts = json.loads((out / "metrics.json").read_text())["detector_error"]["detector (scene)"]["posts"]
    assert posts["n"] >= 4 and posts["found"] == posts["n"] and posts["false"] == 0 and posts["median_mm"] < 3
    assert "The obstacle posts read at reset" in (out / "report.md").read_text()


@pytest.mark.slow
def test_a_fine_tuned_run_is_a_row_of_its_own(tmp_path) -> None:  # noqa: ANN001
    run, tuned = tmp_path / "run", tmp_path / "tuned"
    assert _train(run, "--env", AIM) == 0
    assert _train(tuned, "--env", "BucketStrikeAim-Tracker-v0", "--detector", "colour", "--init-from", str(run)) == 0
    out = tmp_path / "report"
    assert main(["level-report", "--policies", str(run), str(tuned), "--detector", "colour", "--sources", "tracker",
                 "--calibrations", "scene", "--episodes", "2", "--tolerance-episodes", "0", "--error-episodes", "2",
                 "--ys", "0.005", "--n-envs", "1", "--out", str(out), "--no-progress"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    tuned_row = "ppo fine-tuned through the tracker"
    assert m["learners"] == ["ppo", tuned_row] and m["gap_of"] == "ppo"
    assert [len(m["pooled"][n]["tracker (scene)"]) for n in m["learners"]] == [1, 1]  # never pooled together
    assert set(m["y_grid"]) >= {"ppo seed 0", f"{tuned_row} seed 0"}  # the same seed, two rows
    assert m["learning_groups"] == {"ppo": ["ppo seed 0"], tuned_row: [f"{tuned_row} seed 0"]}
    assert f"| {tuned_row} | oracle |" in (out / "report.md").read_text()
