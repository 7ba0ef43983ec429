"""``rl train --resume`` after a run died: each checkpoint is written whole or not at all (a full
disk is one line), a resume skips an incomplete checkpoint, and the run's logs are cut back to
the checkpoint it goes on from."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import pytest

from rl.cli import main
from rl.policies.saved import save_policy
from rl.training import callbacks
from tests.rl.training.test_train import _train

RESUME = ["train", "--vec", "dummy", "--no-progress", "--resume"]


def test_a_full_disk_at_a_checkpoint_is_one_line_and_the_run_resumes_from_the_one_before(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    def full_at_256(model, zip_path: Path) -> Path:  # noqa: ANN001
        if "256" in zip_path.name:  # SB3's zip is written by now: its policy's files are not
            raise OSError(errno.ENOSPC, "No space left on device")
        return save_policy(model, zip_path)

    monkeypatch.setattr(callbacks, "save_policy", full_at_256)
    run = tmp_path / "run"
    assert _train(run) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{run / 'checkpoints'} (" in err[0] and " MB free)" in err[0], err
    assert f"--resume {run}" in err[0]
    # the checkpoint at 256 is absent, not a zip without its policy; the one at 128 is whole
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
        "ppo_128_steps.json", "ppo_128_steps.safetensors", "ppo_128_steps.zip"]
    assert json.loads((run / "config.json").read_text())["timesteps"] == 128
    monkeypatch.undo()
    assert main([*RESUME, str(run)]) == 0
    assert json.loads((run / "config.json").read_text())["timesteps"] == 256
    assert (run / "checkpoints" / "ppo_256_steps.safetensors").is_file()
