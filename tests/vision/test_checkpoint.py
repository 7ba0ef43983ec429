"""A checkpoint's weights are checked, not labelled: saving records their SHA-256 in
``detector.json``, every load refuses other bytes in one line, and a checkpoint saved before
checkpoints recorded it still loads."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from armstrike import UserError

TAMPERED = "model.safetensors: not the weights detector.json was saved with"


def _tampered(tiny_run: Path, tmp_path: Path) -> Path:
    """A copy of ``tiny_run`` whose best/ and last/ weights were replaced (negated) under their
    ``detector.json``: a file restored from elsewhere, or overwritten."""
    from safetensors.torch import load_file, save_file

    run = Path(shutil.copytree(tiny_run, tmp_path / "tampered"))
    for ckpt in ("best", "last"):
        weights = run / ckpt / "model.safetensors"
        save_file({k: -v for k, v in load_file(weights).items()}, weights)
    return run


def test_saving_records_the_weights_hash_in_detector_json(tiny_run: Path) -> None:
    for ckpt in ("best", "last"):  # last/ as saved, best/ as copied
        doc = json.loads((tiny_run / ckpt / "detector.json").read_text())
        assert doc["weights_sha256"] == hashlib.sha256((tiny_run / ckpt / "model.safetensors").read_bytes()).hexdigest()
    assert not [p.name for p in (tiny_run / "best").iterdir() if p.name.startswith(".")]  # no temporary folder


def test_tampered_weights_fail_every_load_in_one_line(tiny_run: Path, tiny_dataset: Path, tmp_path: Path) -> None:
    from vision.checkpoint import load_matching_state
    from vision.detector import Detector
    from vision.model import build_model

    run = _tampered(tiny_run, tmp_path)
    for load in (lambda: Detector.load(run, device="cpu"),
                 lambda: load_matching_state(run / "best", build_model(classes=5, encoder_depth=3))):
        with pytest.raises(UserError, match=TAMPERED) as info:
            load()
        message = str(info.value)
        assert "\n" not in message and str(run / "best") in message
        assert "restore the file" in message and "python -m vision train" in message


@pytest.mark.parametrize("command", ["benchmark", "train --init-from", "train --resume", "quantize"])
def test_a_command_on_tampered_weights_is_one_line_status_2_and_no_folder(command: str, tiny_run: Path,
                                                                         tiny_dataset: Path, tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture) -> None:
    from vision.cli import main

    run, out, data = _tampered(tiny_run, tmp_path), tmp_path / "out", str(tiny_dataset)
    argv = {"benchmark": ["benchmark", "--detector", str(run), "--data", data, "--out", str(out)],
            "train --init-from": ["train", "--data", data, "--out", str(out), "--init-from", str(run)],
            "train --resume": ["train", "--resume", str(run)],
            "quantize": ["quantize", "--detector", str(run), "--calibration-data", data, "--data", data]}[command]
    before = sorted(p.relative_to(run) for p in run.rglob("*"))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and TAMPERED in err[0], err
    assert not out.exists() and sorted(p.relative_to(run) for p in run.rglob("*")) == before


def test_auto_refuses_tampered_weights_before_it_measures(tiny_run: Path, tmp_path: Path) -> None:
    from vision.autotune import pick_runtime

    with pytest.raises(UserError, match=TAMPERED):
        pick_runtime(_tampered(tiny_run, tmp_path), (32, 32), batch=2, budget_s=0.05, use_cache=False)


@pytest.mark.slow
def test_a_checkpoint_saved_before_the_hash_loads_as_it_did(tiny_run: Path, tiny_dataset: Path,
                                                           tmp_path: Path) -> None:
    from vision.data import load_arrays, read_dataset
    from vision.detector import Detector

    old = Path(shutil.copytree(tiny_run / "best", tmp_path / "old"))
    doc = json.loads((old / "detector.json").read_text())
    del doc["weights_sha256"]
    (old / "detector.json").write_text(json.dumps(doc))
    rgbs, _ = load_arrays(read_dataset(tiny_dataset))
    det, new = Detector.load(old, device="cpu"), Detector.load(tiny_run, device="cpu")
    assert det.weights_sha256 == new.weights_sha256  # the hash of the bytes it loaded, unchecked
    for a, b in zip(det.segment(rgbs), new.segment(rgbs), strict=True):
        assert np.array_equal(a, b)


def test_a_checkpoint_is_opened_once_and_hashes_its_weights_once_on_first_use(
        tiny_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import os
    import pickle

    import vision.checkpoint
    from vision.checkpoint import Checkpoint

    hashed = []
    real = vision.checkpoint.checkpoint_weights_sha256
    monkeypatch.setattr(vision.checkpoint, "checkpoint_weights_sha256", lambda f: hashed.append(f) or real(f))
    opened = Checkpoint.open(tiny_run)  # a run folder: its best/
    assert opened.folder == tiny_run / "best" and os.fspath(opened) == str(tiny_run / "best")
    assert str(opened) == str(tiny_run) and Checkpoint.open(opened) is opened  # opened already: itself
    assert opened.config["weights_sha256"] and hashed == []  # the config is read; the weights are not, yet
    digest = hashlib.sha256((tiny_run / "best" / "model.safetensors").read_bytes()).hexdigest()
    assert opened.weights_sha256 == digest and opened.weights_sha256 == digest and len(hashed) == 1
    again = pickle.loads(pickle.dumps(opened))  # what a worker receives: nothing to read again
    assert again == opened and again.config == opened.config and again.weights_sha256 == digest and len(hashed) == 1
    with pytest.raises(UserError, match=TAMPERED):  # checked as every load checks them
        _ = Checkpoint.open(_tampered(tiny_run, tmp_path)).weights_sha256
