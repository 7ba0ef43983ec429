"""The figure writers: they run on edge cases and leave no temporary files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import rl.evaluation.plots as plots
from rl.evaluation.plots import (
    draw_detection,
    plot_recipe_curves,
    plot_success_vs_y,
    plot_training,
    plot_trajectories,
    write_gif,
)
from sim import SceneConfig, World, render
from tests.pictures import assert_picture
from tests.rl.conftest import colour_detector


def test_success_plot_handles_zero_and_full_success(tmp_path: Path) -> None:
    rows = [{"y_m": 0.005, "success_rate": 0.0, "ci_low": 0.0, "ci_high": 0.3},
            {"y_m": 0.1, "success_rate": 1.0, "ci_low": 0.7, "ci_high": 1.0}]
    plot_success_vs_y({"a": rows}, tmp_path / "f.png")
    assert_picture(tmp_path / "f.png")
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_training_plot_reads_episodes_csv(tmp_path: Path) -> None:
    csv = tmp_path / "episodes.csv"
    csv.write_text("timestep,reward,success,length\n" + "".join(
        f"{i * 20},{-5 + i / 30:.3f},{int(i > 150)},20\n" for i in range(250)))
    plot_training(csv, tmp_path / "fig8.png")
    assert_picture(tmp_path / "fig8.png")


def test_trajectories_gif_and_detection_overlay(tmp_path: Path) -> None:
    trace = {"tip_xyz": np.linspace([0.42, -0.08, 0.22], [0.8, 0, 0], 10),
             "ball_xyz": np.linspace([0.8, 0, 0], [0.97, 0, -0.1], 10)}
    plot_trajectories([trace], SceneConfig(), tmp_path / "t.png")
    with World() as w:
        rgb = render(w).rgb
    det = colour_detector().detect(rgb)
    drawn = draw_detection(rgb, det)
    assert drawn.shape == rgb.shape and not np.array_equal(drawn, rgb)
    assert np.array_equal(draw_detection(rgb, None), rgb)
    write_gif([rgb, drawn], tmp_path / "r.gif")
    assert_picture(tmp_path / "r.gif")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.gif", "t.png"]


def test_the_recipe_curves_mark_where_a_fine_tuning_began(tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    figures = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figures.append(fig))
    tuned = {"eval_steps": [1e5, 2e5, 3e5, 4e5], "eval_success": [0.1, 0.5, 0.8, 0.9], "init_steps": 2e5}
    plain = {"eval_steps": [1e5, 2e5, 3e5], "eval_success": [0.0, 0.2, 0.4]}
    plot_recipe_curves({"ppo": [tuned, dict(tuned)], "sac": [plain]}, tmp_path / "m.png", target=0.95,
                       budget_steps=3e5)
    labels = [line.get_label() for line in figures[0].axes[0].get_lines()]
    assert "ppo: fine-tuning from here" in labels and not any(lab.startswith("sac: fine") for lab in labels)
