"""``rl train --resume`` after a run died: each checkpoint and best model is written whole or not
at all (a full disk is one line), a resume skips an incomplete checkpoint, the run's logs and its
TensorBoard events are cut back to the checkpoint it goes on from, and the temporaries of a
killed write are removed by the next run."""

from __future__ import annotations

import errno
import json
import logging
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
import stable_baselines3.common.callbacks as sb3_callbacks

from rl.cli import main
from rl.policies.format import read_policy, save_policy
from rl.training import callbacks
from tests.rl.training.test_train import _train

RESUME = ["train", "--vec", "dummy", "--no-progress", "--resume"]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished run of 640 steps under VecNormalize: checkpoints every 128, model.zip at 640, episodes
    (of 125 steps in each of 2 envs) ending at 250 and 500."""
    out = tmp_path_factory.mktemp("resume") / "run"
    assert _train(out, "--normalize", "obs", "--total-timesteps", "640") == 0
    return out


def _died(run: Path, tmp_path: Path, *gone: str) -> Path:
    """A copy of ``run`` as a run that died before its end (no model.*), less the files ``gone``."""
    copy = tmp_path / "run"
    shutil.copytree(run, copy)  # the files' times too: the newest checkpoint stays the newest
    for name in ("model", *gone):
        for suffix in (".zip", ".json", ".safetensors"):
            (copy / name).with_suffix(suffix).unlink(missing_ok=True)
    return copy


def _steps(csv: bytes) -> list[int]:
    return [int(line.split(b",")[0]) for line in csv.splitlines() if line[:1].isdigit()]  # not the header


@pytest.mark.slow
def test_a_full_disk_at_a_checkpoint_is_one_line_and_the_run_resumes_from_the_one_before(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    def full_at_256(model, zip_path: Path, action_power: float) -> Path:  # noqa: ANN001
        if "256" in zip_path.name:  # SB3's zip is written by now: its policy's files are not
            raise OSError(errno.ENOSPC, "No space left on device")
        return save_policy(model, zip_path, action_power)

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


@pytest.mark.slow
def test_a_resume_skips_an_incomplete_checkpoint_with_a_warning(run: Path, tmp_path: Path,
                                                                caplog: pytest.LogCaptureFixture) -> None:
    # what a full disk left before checkpoints were written whole: a zip without its policy
    copy = _died(run, tmp_path)
    for suffix in (".json", ".safetensors"):
        (copy / "checkpoints" / "ppo_640_steps").with_suffix(suffix).unlink()
    with caplog.at_level(logging.INFO, logger="rl.training"):
        assert main([*RESUME, str(copy)]) == 0
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 1 and "incomplete checkpoint" in warned[0] and "ppo_640_steps.zip" in warned[0], warned
    assert "\n" not in warned[0]
    assert any("ppo_512_steps.zip at 512 steps" in r.getMessage() for r in caplog.records)
    assert json.loads((copy / "config.json").read_text())["timesteps"] == 640
    assert (copy / "checkpoints" / "ppo_640_steps.json").is_file()  # written again, whole


@pytest.mark.slow
def test_a_resume_cuts_the_logs_back_to_its_checkpoint(run: Path, tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    # killed after logging episodes past its checkpoint at 256 (and in the middle of a row)
    copy = _died(run, tmp_path, *(f"checkpoints/ppo_{n}_steps" for n in (384, 512, 640)))
    logged = (copy / "episodes.csv").read_bytes()
    with (copy / "episodes.csv").open("ab") as f:
        f.write(b"600,-0.5")
    lines = logged.splitlines(keepends=True)
    prefix = lines[0] + b"".join(line for line in lines[1:] if int(line.split(b",")[0]) <= 256)
    assert 0 < len(_steps(prefix)) < len(_steps(logged))

    def killed(self, *args) -> bool:  # noqa: ANN001, ANN002
        raise KeyboardInterrupt

    monkeypatch.setattr(callbacks.EpisodeLog, "_on_step", killed)  # a resume killed at its first step
    assert main([*RESUME, str(copy)]) == 130
    assert (copy / "episodes.csv").read_bytes() == prefix  # cut at once, not when it logs again
    assert np.load(copy / "evaluations.npz")["timesteps"].tolist() == [128, 256]
    monkeypatch.undo()
    assert main([*RESUME, str(copy)]) == 0
    resumed = (copy / "episodes.csv").read_bytes()
    assert resumed.startswith(prefix)
    steps, new = _steps(resumed), _steps(resumed[len(prefix):])
    assert new and min(new) > 256 and steps == sorted(steps)  # no row twice, the step never goes back
    assert np.load(copy / "evaluations.npz")["timesteps"].tolist() == [128, 256, 384, 512, 640]


def _zip_steps(path: Path) -> int:
    """The steps an SB3 zip's model had (its ``data`` JSON)."""
    with zipfile.ZipFile(path) as z:
        return int(json.loads(z.read("data"))["num_timesteps"])


def test_a_best_model_is_written_as_a_unit_and_a_full_disk_keeps_the_one_before(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    def rising(model, env, n_eval_episodes: int, **kwargs):  # noqa: ANN001, ANN003
        return [float(model.num_timesteps)] * n_eval_episodes, [125] * n_eval_episodes  # each evaluation a new best

    def full_at_256(model, zip_path: Path, action_power: float) -> Path:  # noqa: ANN001
        if zip_path.name == "best_model.zip" and model.num_timesteps == 256:  # its zip is written by now
            raise OSError(errno.ENOSPC, "No space left on device")
        return save_policy(model, zip_path, action_power)

    monkeypatch.setattr(sb3_callbacks, "evaluate_policy", rising)
    monkeypatch.setattr(callbacks, "save_policy", full_at_256)
    run = tmp_path / "run"
    assert _train(run, "--normalize", "obs") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"no space left on the device of {run} (" in err[0], err
    assert "MB free) to write best_model: none of its files were kept" in err[0] and f"--resume {run}" in err[0]
    # the best model of step 128, whole: its zip is not step 256's beside step 128's policy
    meta, _ = read_policy(run / "best_model.zip")  # its safetensors are the ones its JSON hashed
    assert meta["num_timesteps"] == _zip_steps(run / "best_model.zip") == 128
    assert meta["obs_normalization"] is not None  # the VecNormalize statistics are in the unit
    assert not [p.name for p in run.iterdir() if p.name.startswith(".best_model")]  # no temporary left
    # nor the evaluation at 256 recorded without its best model: a resume would take it for the best
    assert np.load(run / "evaluations.npz")["timesteps"].tolist() == [128]
    monkeypatch.undo()
    assert main([*RESUME, str(run)]) == 0


def _scalars(tb: Path) -> dict[str, list[tuple[int, float]]]:
    """Each TensorBoard scalar's (step, wall time) under ``tb``, as TensorBoard reads them."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tb))
    acc.Reload()
    return {tag: [(e.step, e.wall_time) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_a_resume_cuts_the_tensorboard_events_back_to_its_checkpoint(run: Path, tmp_path: Path) -> None:
    copy = _died(run, tmp_path, *(f"checkpoints/ppo_{n}_steps" for n in (384, 512, 640)))
    (tb,) = (copy / "tb").iterdir()
    before = _scalars(tb)
    assert max(step for series in before.values() for step, _ in series) == 640  # the branch to die
    original = sorted(p.name for p in (run / "tb").rglob("*"))
    assert main([*RESUME, str(copy), "--total-timesteps", "384"]) == 0
    after = _scalars(tb)
    assert set(after) >= {"charts/success_rate", "eval/mean_reward", "time/fps", "train/loss"}, sorted(after)
    resumed = min(t for series in after.values() for step, t in series if step > 256)
    for tag, series in after.items():
        steps = [step for step, _ in series]
        assert steps == sorted(set(steps)) and max(steps) <= 384, (tag, steps)  # none of 512 and 640, none twice
        assert all(t >= resumed for step, t in series if step > 256), tag  # after 256: the resumed run's only
        assert [x for x in series if x[0] <= 256] == [x for x in before[tag] if x[0] <= 256], tag  # kept as it was
    assert len(list(tb.glob("events.out.tfevents.*"))) == 2  # the resumed run's own file beside the cut one
    assert sorted(p.name for p in (run / "tb").rglob("*")) == original  # not the folder the zip was trained in


def _stale(folder: Path, name: str, unit: bool) -> Path:
    """What a write killed mid-way leaves (armstrike.atomic_files' folder, atomic_path's file)."""
    stem, suffix = name.rsplit(".", 1)
    if unit:
        tmp = Path(tempfile.mkdtemp(dir=folder, prefix=f".{stem}.", suffix=".tmp"))
        (tmp / name).write_bytes(b"half a checkpoint")
        return tmp
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{stem}.", suffix=f".tmp.{suffix}")
    os.close(fd)
    return Path(tmp)


@pytest.mark.parametrize("resume", [True, False], ids=["a resume", "a new run over it (--overwrite)"])
def test_the_next_run_removes_the_temporaries_a_killed_write_left(resume: bool, run: Path, tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch,
                                                                  caplog: pytest.LogCaptureFixture) -> None:
    copy = _died(run, tmp_path, "checkpoints/ppo_640_steps")
    stale = [_stale(copy / "checkpoints", "ppo_768_steps.zip", unit=True), _stale(copy, "best_model.zip", unit=True),
             _stale(copy, "config.json", unit=False)]

    def killed(self, *args) -> bool:  # noqa: ANN001, ANN002
        raise KeyboardInterrupt

    monkeypatch.setattr(callbacks.EpisodeLog, "_on_step", killed)  # killed at its first step: it has begun
    with caplog.at_level(logging.WARNING, logger="armstrike.io"):
        assert (main([*RESUME, str(copy)]) if resume else _train(copy, "--overwrite")) == 130
    assert not any(p.exists() for p in stale)
    lines = [r.getMessage() for r in caplog.records if r.name == "armstrike.io"]
    gone = 3 if resume else 2  # --overwrite deleted checkpoints/, its temporary with it
    assert len(lines) == 1 and f"{copy}: removed {gone} temporaries that a killed writer left" in lines[0], lines
