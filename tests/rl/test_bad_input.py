"""Issue 19's probes of ``python -m rl``: each bad value is one error line and exit status 2,
refused as it is parsed, so that no output folder is left behind; an SB3 zip from
elsewhere, whose pickle would run code, is refused unless --allow-pickle is given; and a disk
that fills during a run is one line, the run resumable."""

from __future__ import annotations

import base64
import errno
import json
import os
import pickle
import shlex
import zipfile
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from armstrike import UserError, atomic_path, write_json
from rl.cli import main
from rl.training import callbacks
from rl.training import run as run_module
from rl.training.config import TrainArgs
from rl.vec import factory
from rl.vec.factory import check_n_envs

MODELS = Path(__file__).resolve().parents[2] / "rl" / "models"
OBSTACLES_POLICY = MODELS / "obstacles_ppo_s0.json"
"""A shipped policy of another level than aim's: 29 observations, not 21."""

PROBES = [
    # rl train: tracebacks, endless evaluations, 512 checkpoints or NaN in config.json before
    (["train", "--ppo.learning-rate", "nan"], "--ppo.learning-rate nan: must be a finite number"),
    (["train", "--ppo.learning-rate", "0"], "--ppo.learning-rate 0.0: must be greater than 0"),
    (["train", "--ppo.n-steps", "0"], "--ppo.n-steps 0: must be at least 1"),
    (["train", "--ppo.batch-size", "1"], "--ppo.batch-size 1: must be at least 2"),
    (["train", "--ppo.n-steps", "1", "--n-envs", "1"], "--ppo.n-steps x --n-envs must be at least 2"),
    (["train", "--ppo.gamma", "2"], "--ppo.gamma 2.0: must lie in [0, 1]"),
    (["train", "--ppo.gae-lambda", "-0.1"], "--ppo.gae-lambda -0.1: must lie in [0, 1]"),
    (["train", "--ppo.clip-range", "inf"], "--ppo.clip-range inf: must be a finite number"),
    (["train", "--ppo.net-arch", "16", "0"], "--ppo.net-arch 0: must be at least 1"),
    (["train", "--latency-frames", "5"], "--latency-frames 5: use one of 0, 1"),
    (["train", "--eval-freq", "0"], "--eval-freq 0: must be at least 2"),
    (["train", "--eval-episodes", "0"], "--eval-episodes 0: must be at least 1"),
    (["train", "--checkpoint-freq", "-1"], "--checkpoint-freq -1: must be at least 2"),
    (["train", "--ball-x-m", "nan"], "--ball-x-m nan: must be a finite number"),
    (["train", "--ball-y-range-m", "-0.1"], "--ball-y-range-m -0.1: must be at least 0"),
    (["train", "--n-envs", "0"], "--n-envs 0: must be at least 1"),
    # counts beyond the machine (PyBullet segfaulted, leaving a folder and a lock); each row holds a value that a
    # check after --n-envs' refuses (train: its default --eval-freq), so that without the bound it builds no env
    (["train", "--n-envs", "100000", "--vec", "dummy"], "--n-envs 100000: must be at most"),
    (["train", "--total-timesteps", "0"], "--total-timesteps 0: must be at least 1"),
    (["train", "--seed", "-1"], "--seed -1: must be at least 0"),
    (["train", "--env", "BucketStrike-Detector-v0", "--detect-every", "0", "--detector", "colour"],
     "--detect-every 0: must be at least 1"),
    # options that do nothing in oracle mode
    (["train", "--looks", "full"], "--looks does nothing in oracle mode"),
    (["train", "--detector", "colour"], "--detector does nothing in oracle mode"),
    (["train", "--detect-every", "4"], "--detect-every does nothing in oracle mode"),
    (["train", "--resume", "R", "--overwrite"], "pass --resume RUN (continue the run there) or --overwrite"),
    # rl evaluate
    (["evaluate", "--n-envs", "0"], "--n-envs 0: must be at least 1"),
    (["evaluate", "--n-envs", "5000", "--best"], "--n-envs 5000: must be at most"),
    (["evaluate", "--ys", "nan"], "--ys nan: must be a finite number"),
    (["evaluate", "--ys", "0.1", "-0.1"], "--ys -0.1: must be at least 0"),
    (["evaluate", "--episodes", "0"], "--episodes 0: must be at least 1"),
    (["evaluate", "--modes", "oracle", "radar"], "unknown --modes 'radar'"),
    (["evaluate", "--pusher-speeds", "0"], "--pusher-speeds 0.0: must be greater than 0"),
    (["evaluate", "--best"], "--best picks a run folder's best_model.zip"),
    (["evaluate", "--modes", "oracle", "--no-gif", "--looks", "full"],
     "--looks does nothing with --modes oracle and --no-gif"),
    # rl bench
    (["bench", "--n-envs", "0"], "--n-envs 0: must be at least 1"),
    (["bench", "--n-envs", "2000", "--window-px", "16"], "--n-envs 2000: must be at most"),
    (["bench", "--window-px", "-3"], "--window-px -3: must be at least 0"),
    (["bench", "--steps", "0"], "--steps 0: must be at least 1"),
    (["bench", "--backends", "tensorrt"], "unknown --backends 'tensorrt'"),
    (["bench", "--profile"], "--profile works on the tracking step: add --tracker"),
    (["bench", "--window-px", "16"], "--window-px works on the tracking step: add --tracker"),
    # rl level-report
    (["level-report", "--episodes", "0"], "--episodes 0: must be at least 1"),
    (["level-report", "--ys", "nan"], "--ys nan: must be a finite number"),
    (["level-report", "--latency-frames", "2"], "--latency-frames 2: use one of 0, 1"),
    (["level-report", "--target-success", "1.5"], "--target-success 1.5: must lie in [0, 1]"),
    (["level-report", "--n-envs", "0"], "--n-envs 0: must be at least 1"),
    (["level-report", "--n-envs", "1001", "--target-success", "1.5"], "--n-envs 1001: must be at most"),
    (["level-report", "--biases-mm", "nan"], "--biases-mm nan: must be a finite number"),
    (["level-report", "--level", "Nope"], "--level Nope: no such level (known: paper, aim, rolling, obstacles, or an id prefix: BucketStrike,"),
    # checked before the first episode (and the folder): a policy of another level
    (["level-report", "--level", "BucketStrikeAim", "--policies", str(OBSTACLES_POLICY), "--episodes", "1",
      "--tolerance-episodes", "0", "--no-progress"],
     f"--policies {OBSTACLES_POLICY}: the policy's observation space Box(-2.0, 2.0, (29,), float32) is not the env's "
     "Box(-2.0, 2.0, (21,), float32): pass policies trained on --level BucketStrikeAim"),
    (["train", "--env", "BucketStrikeAim-Oracle-v0", "--init-from", str(OBSTACLES_POLICY.with_suffix(".zip")),
      "--total-timesteps", "64", "--n-envs", "2", "--vec", "dummy", "--ppo.n-steps", "32", "--ppo.batch-size", "32",
      "--no-progress"],
     "the policy's observation space Box(-2.0, 2.0, (29,), float32) is not the env's Box(-2.0, 2.0, (21,), float32): "
     "start from a run of the same level"),
    # rl scan
    (["scan", "--strikes", "5"], "--strikes 5: must be at least 20"),
    (["scan", "--speeds", "1.0", "0.5"], "--speeds 1 0.5: give the lower speed first"),
    (["scan", "--n-envs", "0"], "--n-envs 0: must be at least 1"),
    (["scan", "--n-envs", "100000", "--strikes", "5"], "--n-envs 100000: must be at most"),
    # rl tune: a storage URL that cannot be opened (a traceback from sqlalchemy before)
    (["tune", "--storage", "foo://bar"], "--storage foo://bar: cannot open it (Can't load plugin: sqlalchemy.dialects:foo)"),
    (["tune", "--storage", "sqlite:////no/such/folder/study.db"],
     "--storage sqlite:////no/such/folder/study.db: cannot open it ((sqlite3.OperationalError) unable to open"),
]


def _one_error_line(capsys: pytest.CaptureFixture[str], fragment: str) -> None:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and fragment in err[0], err


@pytest.mark.parametrize("argv, fragment", PROBES, ids=[" ".join(a) for a, _ in PROBES])
def test_a_bad_value_is_one_line_exit_2_and_no_folder(argv: list[str], fragment: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    _one_error_line(capsys, fragment)
    assert not out.exists()


OUT_PROBES = [
    (["evaluate", "--modes", "oracle", "--no-gif", "--no-baselines", "--episodes", "1", "--ys", "0.01",
      "--no-progress", "--out", "{file}"], "--out {file} is a file, not a folder: choose another --out"),
    (["level-report", "--episodes", "1", "--tolerance-episodes", "0", "--no-progress", "--out", "{file}"],
     "--out {file} is a file, not a folder: choose another --out"),
    (["bench", "--steps", "10", "--detector-steps", "10", "--vec", "dummy", "--out", "{file}"],
     "--out {file} is a file, not a folder: choose another --out"),
    (["fit-noise", "--detector", "colour", "--episodes", "2", "--no-progress", "--out", "{file}/noise.json"],
     "--out {file}/noise.json: {file} is a file, not a folder: choose another --out"),
    (["fit-noise", "--detector", "colour", "--episodes", "2", "--no-progress", "--out", "{folder}"],
     "--out {folder} is a folder: give the path of a file to write"),
]


@pytest.mark.parametrize("argv, fragment", OUT_PROBES, ids=[" ".join(a) for a, _ in OUT_PROBES])
def test_an_out_that_cannot_be_written_is_refused_before_the_work(argv: list[str], fragment: str, tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    file, folder = tmp_path / "taken", tmp_path / "noise.json"
    file.write_text("not a folder")
    folder.mkdir()
    assert main([a.format(file=file, folder=folder) for a in argv]) == 2
    _one_error_line(capsys, fragment.format(file=file, folder=folder))
    assert file.read_text() == "not a folder" and not any(folder.iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["noise.json", "taken"]


def test_a_resumed_config_with_a_bad_value_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    run.mkdir()
    args = json.loads(json.dumps(asdict(TrainArgs(out=run)), default=str)) | {"n_envs": "two"}
    (run / "config.json").write_text(json.dumps({"args": args, "env_config": {}}))
    assert main(["train", "--resume", str(run), "--no-progress"]) == 2
    _one_error_line(capsys, "config.json: --n-envs 'two': must be a whole number")
    assert [p.name for p in run.iterdir()] == ["config.json"]


@pytest.mark.parametrize(("free_mib", "n_envs", "fragment"), [
    (3200, 81, "--n-envs 81: must be at most 80; a command makes at most 1000 envs, and 40 MiB of memory each "
               "(3200 MiB available here)"),
    (None, 1001, "--n-envs 1001: must be at most 1000; a command makes at most 1000 envs"),
    (10**7, 1001, "--n-envs 1001: must be at most 1000;"),
], ids=["the memory's bound", "no memory figure: the cap", "memory to spare: the cap"])
def test_n_envs_is_bounded_by_the_cap_and_the_memory(free_mib: int | None, n_envs: int, fragment: str,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(factory, "available_memory_mib", lambda: free_mib)  # this case, whatever the machine
    assert check_n_envs(n_envs - 1) == n_envs - 1
    with pytest.raises(UserError) as info:
        check_n_envs(n_envs)
    assert str(info.value).startswith(fragment), info.value


@pytest.mark.parametrize(("text", "fragment"), [
    ('{"max_distractors": -1}', "looks.json: max_distractors -1: must lie in [0, 16]"),
    ('{"ball_radii": []}', "looks.json: ball_radii []: give 1 to 16 radii, metres"),
    ('{"light_elevation_deg": [90, 35]}', "looks.json: light_elevation_deg [90, 35]: give the low end first"),
])
def test_an_appearance_file_out_of_range_is_one_line_and_no_folder(text: str, fragment: str, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    looks, out = tmp_path / "looks.json", tmp_path / "out"
    looks.write_text(text)
    argv = [*TINY_TRAIN, "--env", "BucketStrike-Detector-v0", "--detector", "colour", "--looks", str(looks)]
    assert main([*argv, "--out", str(out)]) == 2
    _one_error_line(capsys, f"{tmp_path}/{fragment}")
    assert not out.exists()


def test_a_resumed_config_whose_algo_was_edited_is_refused(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    run.mkdir()
    args = json.loads(json.dumps(asdict(TrainArgs(out=run)), default=str)) | {"algo": "sac"}  # a PPO run's, edited
    (run / "config.json").write_text(json.dumps({"args": args, "env_config": {}}))
    (run / "model.zip").write_bytes(b"PK a PPO model")
    (run / "model.json").write_text(json.dumps({"format": "armstrike.sb3-policy/1", "algorithm": "PPO"}))
    (run / "model.safetensors").write_bytes(b"weights")  # a complete checkpoint, as far as the check reads it
    before = _tree(run)
    assert main(["train", "--resume", str(run), "--no-progress"]) == 2
    _one_error_line(capsys, f"{run / 'config.json'}: algo 'sac', but model.zip is a ppo model: set algo back to "
                            "'ppo' (a run keeps its algorithm)")
    assert _tree(run) == before


TINY_TRAIN = ["train", "--total-timesteps", "64", "--n-envs", "2", "--vec", "dummy", "--ppo.n-steps", "32",
              "--ppo.batch-size", "32", "--eval-freq", "64", "--eval-episodes", "1", "--no-progress"]


def old_run(folder: Path, env_id: str = "BucketStrike-Oracle-v0") -> Path:
    """A finished run's files (as far as the check reads them) in ``folder``."""
    (folder / "checkpoints").mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"args": {"env": env_id}, "env_config": {}, "env_id": env_id}))
    for name in ("model.zip", "checkpoints/ppo_128_steps.zip"):
        (folder / name).write_bytes(b"PK old run")
    (folder / "episodes.csv").write_text("timestep,reward,success,length\n128,-1.0,0,64\n")
    return folder


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(("case", "extra", "fragment"), [
    ("run", [], "{out} holds a run of rl train already (checkpoints, config.json, episodes.csv, model.zip): "
                "pass --resume {out} to go on with it, or --overwrite to delete it and start this one"),
    ("other", [], "{out} is not empty (notes.txt) and holds no run of rl train: choose a new or empty --out"),
    ("other", ["--overwrite"], "{out} is not empty (notes.txt) and holds no run of rl train"),
    ("run", ["--overwrite", "--init-from", "{out}"], "--init-from {out} lies inside --out {out}, which --overwrite "
                                                     "would delete first"),
], ids=["another env's finished run", "other files", "other files --overwrite", "--overwrite its own --init-from"])
def test_train_refuses_an_out_it_did_not_make_and_leaves_it_as_it_was(case: str, extra: list[str], fragment: str,
                                                                      tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    if case == "run":
        old_run(out)
    else:
        out.mkdir()
        (out / "notes.txt").write_text("not a run")
    before = _tree(out)
    argv = [*TINY_TRAIN, "--env", "BucketStrikeAim-Oracle-v0", "--out", str(out), *extra]
    assert main([a.format(out=out) for a in argv]) == 2
    _one_error_line(capsys, fragment.format(out=out))
    assert _tree(out) == before


class _Trap:
    """Unpickled, runs a shell command (what a booby-trapped SB3 zip's ``lr_schedule`` can do)."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return os.system, (self.command,)


def _trapped_run(folder: Path, marker: Path) -> Path:
    """A run folder whose model.zip is an SB3 zip with a pickled ``lr_schedule`` that touches ``marker``."""
    folder.mkdir(parents=True)
    payload = base64.b64encode(pickle.dumps(_Trap(f"touch {shlex.quote(str(marker))}"))).decode()
    data = {"lr_schedule": {":type:": "<class 'function'>", ":serialized:": payload}}
    with zipfile.ZipFile(folder / "model.zip", "w") as z:
        z.writestr("data", json.dumps(data))
    (folder / "config.json").write_text(json.dumps({"args": {}, "env_config": {}, "seed": 0}))
    return folder / "model.zip"


@pytest.mark.parametrize("command", ["evaluate zip", "evaluate run", "train", "level-report"])
def test_a_booby_trapped_zip_is_refused_without_allow_pickle(command: str, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    marker, out = tmp_path / "MARKER", tmp_path / "out"
    zip_path = _trapped_run(tmp_path / "run", marker)
    argv = {"evaluate zip": ["evaluate", "--policy", str(zip_path), "--no-striker"],
            "evaluate run": ["evaluate", "--policy", str(zip_path.parent), "--no-striker"],
            "train": ["train", "--init-from", str(zip_path.parent), "--no-progress"],
            "level-report": ["level-report", "--policies", str(zip_path.parent), "--no-progress"]}[command]
    assert main([*argv, "--out", str(out)]) == 2
    _one_error_line(capsys, "pass --allow-pickle if you trust")
    assert not marker.exists() and not out.exists()


def test_the_trap_is_real_allow_pickle_runs_it(tmp_path: Path) -> None:
    marker = tmp_path / "MARKER"
    zip_path = _trapped_run(tmp_path / "run", marker)
    main(["evaluate", "--policy", str(zip_path), "--no-striker", "--allow-pickle", "--out", str(tmp_path / "out")])
    assert marker.exists()  # what the refusal above keeps from happening



FULL_DISK = [
    # rl train: a disk that fills while it logs an episode, records its config or its evaluations (a traceback
    # before; SB3 wrote evaluations.npz in place, and a resume could not read it); the checkpoint at 128 is whole,
    # and the run goes on from it
    ("episodes.csv", "MB free) to write episodes.csv: its checkpoints are whole; free some space, then go on with "
                     "`python -m rl train --resume {run}`"),
    ("config.json", "MB free) to write config.json: its checkpoints are whole; free some space, then go on with "
                    "`python -m rl train --resume {run}`"),
    ("evaluations.npz", "MB free) to write evaluations.npz: its checkpoints are whole; free some space, then go on "
                        "with `python -m rl train --resume {run}`"),
]


def _fill_the_disk(what: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Make the writes of ``what`` fail as on a full disk once the run is past its checkpoint at 128."""
    def full() -> OSError:
        return OSError(errno.ENOSPC, "No space left on device")

    if what == "episodes.csv":
        class Filling:  # episodes.csv on a disk that fills past step 128
            def __init__(self, log: callbacks.EpisodeLog) -> None:
                self.log, self.file = log, log._file

            def write(self, data: memoryview) -> int:
                if self.log.num_timesteps <= 128:
                    return self.file.write(data)
                self.file.write(data[:3])  # the start of a row
                raise full()

            def close(self) -> None:
                self.file.close()

        start = callbacks.EpisodeLog._on_training_start

        def opened(self: callbacks.EpisodeLog) -> None:
            start(self)
            self._file = Filling(self)

        monkeypatch.setattr(callbacks.EpisodeLog, "_on_training_start", opened)
    elif what == "evaluations.npz":
        savez = np.savez

        def evaluations(file: str, **arrays: object) -> None:
            if len(arrays["timesteps"]) == 1:  # type: ignore[arg-type]
                return savez(file, **arrays)
            Path(f"{file}.npz").write_bytes(b"PK\x03\x04")  # the start of the zip
            raise full()

        monkeypatch.setattr(np, "savez", evaluations)
    else:
        calls: list[Path] = []

        def config(path: Path, *args: object, **kwargs: object) -> None:
            calls.append(path)
            if len(calls) == 2:  # the record of the first checkpoint, its temporary written in part
                with atomic_path(path) as tmp:
                    tmp.write_text("{")
                    raise full()
            write_json(path, *args, **kwargs)

        monkeypatch.setattr(run_module, "write_json", config)  # RunFolder writes config.json


@pytest.mark.parametrize("what, fragment", FULL_DISK, ids=[w for w, _ in FULL_DISK])
def test_a_full_disk_is_one_line_and_the_run_resumes(what: str, fragment: str, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    _fill_the_disk(what, monkeypatch)
    argv = [*TINY_TRAIN, "--total-timesteps", "256", "--eval-freq", "128", "--checkpoint-freq", "128"]
    assert main([*argv, "--out", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: no space left on the device of {run} ("), err
    assert fragment.format(run=run) in err[0], err
    monkeypatch.undo()
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    assert json.loads((run / "config.json").read_text())["timesteps"] == 256
    header, *rows = (run / "episodes.csv").read_text().splitlines()
    assert header == "timestep,reward,success,length" and all(row.count(",") == 3 for row in rows), rows
    steps = [int(row.split(",")[0]) for row in rows]
    assert steps == sorted(steps)  # the unfinished row cut, none twice
    evaluated = np.load(run / "evaluations.npz")["timesteps"].tolist()  # whole, none twice
    assert evaluated == ([128] if what == "evaluations.npz" else sorted(set(evaluated))) and evaluated[-1] >= 128
    assert not [p for p in run.rglob(".*")]  # no temporary left (nor the lock)
