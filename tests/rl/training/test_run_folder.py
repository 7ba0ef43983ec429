"""rl.training.run.RunFolder owns config.json; rl.env.config.mend_retired is the one migration
of retired values."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from armstrike import UserError
from rl.env.config import env_config_from_dict, mend_retired
from rl.perception.detectors import DetectorSpec
from rl.training.run import RunFolder, detector_weights, learner
from vision.checkpoint import Checkpoint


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


def test_a_run_records_the_weights_of_each_network_it_perceives_through(tmp_path: Path) -> None:
    def checkpoint(name: str, weights: bytes, recorded: str | None = None) -> Path:
        best = tmp_path / name / "best"
        best.mkdir(parents=True)
        (best / "model.safetensors").write_bytes(weights)
        (best / "detector.json").write_text(json.dumps({"weights_sha256": recorded or hashlib.sha256(weights).hexdigest()}))
        return tmp_path / name

    def opened(folder: Path) -> Checkpoint:  # as resolve_spec opens it (the config is not read here)
        return Checkpoint(folder, folder / "best", {})

    frame, native = checkpoint("frame", b"frame net"), checkpoint("native", b"native net")
    spec = SimpleNamespace(detector=DetectorSpec(opened(frame), "torch", native=opened(native)))
    assert detector_weights(spec) == {  # type: ignore[arg-type]
        "detector": {"checkpoint": str(frame / "best"), "weights_sha256": hashlib.sha256(b"frame net").hexdigest()},
        "native": {"checkpoint": str(native / "best"), "weights_sha256": hashlib.sha256(b"native net").hexdigest()}}
    assert detector_weights(SimpleNamespace(detector=DetectorSpec("colour", "torch"))) == {}  # type: ignore[arg-type]
    forged = checkpoint("forged", b"other net", recorded="0" * 64)
    with pytest.raises(UserError, match="not the weights"):
        detector_weights(SimpleNamespace(detector=DetectorSpec(opened(forged), "torch")))  # type: ignore[arg-type]


@pytest.mark.parametrize("run, row", [
    ({"args": {"algo": "ppo", "warm_start": "none", "init_from": None}}, "ppo"),
    ({"args": {"algo": "sac"}}, "sac"),  # a run written before --warm-start
    ({"args": {"algo": "ppo", "warm_start": "striker"}, "perception": {"source": "oracle"}},
     "ppo warm-started from the striker"),
    ({"args": {"algo": "ppo", "warm_start": "none", "init_from": "rl/models/aim_ppo_s0.json"},
      "init_from": "rl/models/aim_ppo_s0.json", "perception": {"source": "tracker"}}, "ppo fine-tuned through the tracker"),
    ({"args": {"algo": "ppo", "init_from": "runs/a"}, "env_config": {"source": "detector"}},  # an older record
     "ppo fine-tuned through the detector"),
    ({"args": {"algo": "ppo", "init_from": "runs/a"}, "perception": {"source": "oracle"}}, "ppo fine-tuned"),
])
def test_a_run_is_the_learner_of_how_it_started(run: dict, row: str) -> None:  # type: ignore[type-arg]
    assert learner(run) == row
