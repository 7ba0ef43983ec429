"""The level report's plan: every condition listed once, seeded from its named stream."""

from __future__ import annotations

from rl.evaluation.level_plan import BEST_PUSHER, SEED_STREAMS, level_plan
from rl.evaluation.level_report import LevelReportArgs


def test_the_plan_lists_each_condition_once_from_its_stream() -> None:
    args = LevelReportArgs(episodes=5, ys=(0.005, 0.05), pusher_speeds=(0.6, 0.8), tolerance_episodes=3,
                           biases_mm=(0.0, 10.0), sigmas_mm=(0.0,))
    modes = ["oracle", "detector (scene)"]
    plan = level_plan(args, modes, {"ppo": ["run 0", "run 1"]}, ["fig9 0"], ["pixels 0"],
                      {"scripted striker": "striker", BEST_PUSHER: BEST_PUSHER}, {"scripted striker": "striker"},
                      leading=True)
    keys = [c.key for c in plan]
    assert len(keys) == len(set(keys))  # each once
    pooled = 1 + 2 + 2 + len(modes) + 2 * len(modes) + 1 + 1  # random, pushers, leading, striker, PPO, Fig. 9, pixels
    grid, tolerance = 2 * 2, 2 + 1
    assert len(plan) == pooled + grid + tolerance
    assert sum(c.episodes for c in plan) == (pooled + grid) * 5 + tolerance * 3  # the progress bar's total
    assert {c.seed_offset for c in plan if c.stream == "level"} == {0}
    assert [c.seed_offset for c in plan if c.key[:2] == ("grid", "scripted striker")] == [1000, 2000]
    assert {c.seed_offset for c in plan if c.stream == "tolerance"} == {SEED_STREAMS["tolerance"]}
    assert [c.mode for c in plan if c.key[0] == "pixels"] == ["pixels"]
    assert [c.options for c in plan if c.key[0] == "grid"][1] == {"ball_x_m": 0.8, "ball_y_range_m": 0.05}
    assert [c.noise.ball_bias_m for c in plan if c.key[0] == "bias"] == [0.0, 0.01]
    assert not [c for c in level_plan(LevelReportArgs(tolerance_episodes=0), ["oracle"], {}, [], [], {}, {"s": "s"},
                                      leading=False) if c.stream == "tolerance"]
