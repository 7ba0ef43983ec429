"""rl.training.run.RunFolder owns config.json; rl.env.config.mend_retired is the one migration
of retired values."""

from __future__ import annotations

import json
from pathlib import Path

from rl.env.config import env_config_from_dict, mend_retired
from rl.training.run import RunFolder


def test_the_run_folder_writes_its_config_at_start_checkpoints_and_end(tmp_path: Path) -> None:
    folder = RunFolder(tmp_path)
    resolved = {"args": {"algo": "ppo"}, "env_config": {}, "seed": 3}
    folder.start(resolved)
    assert json.loads(folder.config_path.read_text()) == resolved  # a fresh run: no steps yet
    folder.start(resolved, 12.5, 256)  # a resume keeps its time and steps so far
    assert json.loads(folder.config_path.read_text()) == resolved | {"wall_time_s": 12.5, "timesteps": 256}
    folder.checkpoint(20.0, 512)
    folder.checkpoint(30.0, 768, perception_steps={"steps": 768})
    d = json.loads(folder.config_path.read_text())
    assert list(d) == ["args", "env_config", "seed", "wall_time_s", "timesteps", "perception_steps"]
    assert (d["wall_time_s"], d["timesteps"]) == (30.0, 768) and folder.read() == d
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.json"]  # no temporary left


def test_one_migration_mends_the_retired_values_wherever_they_sit() -> None:
    assert mend_retired({"shaping": "aim", "appearance": "jitter", "seed": 1}) == {
        "shaping": "line", "appearance": None, "seed": 1}
    cfg = env_config_from_dict({"appearance": "jitter", "reward": {"shaping": "aim"}})
    assert cfg.appearance is None and cfg.reward.shaping == "line"
    assert mend_retired({"shaping": "line"}) == {"shaping": "line"}
