"""A tiny dataset (16 frames, 64x64) rendered once per session, a tiny trained run, and two
tiny strike sequences.

The dataset is made by running ``python -m datagen render`` in a subprocess:
vision reads it through its files only, as it must.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

TINY_FRAMES = 16
TINY_RES = 64


def render(out: Path, frames: int = TINY_FRAMES, seed: int = 7, resolution: int = TINY_RES,
           level: str = "paper") -> Path:
    """Render a dataset with the datagen CLI (in a subprocess)."""
    env = os.environ | {"NO_ALBUMENTATIONS_UPDATE": "1", "HF_HUB_OFFLINE": "1"}
    cmd = [sys.executable, "-m", "datagen", "render", "--out", str(out), "--frames", str(frames),
           "--seed", str(seed), "--resolution", str(resolution), "--workers", "1", "--level", level]
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    return out


def rehash(folder: Path) -> Path:
    """Record the hash of checkpoint ``folder``'s ``model.safetensors``, as rewritten by a test,
    in its ``detector.json``: a checkpoint saved with those weights (other weights, not
    tampered ones); returns ``folder``."""
    doc = json.loads((folder / "detector.json").read_text())
    doc["weights_sha256"] = hashlib.sha256((folder / "model.safetensors").read_bytes()).hexdigest()
    (folder / "detector.json").write_text(json.dumps(doc))
    return folder


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 16-frame 64x64 dataset (treat as read-only; copy it to change it)."""
    return render(tmp_path_factory.mktemp("vision-data") / "tiny")


@pytest.fixture(scope="session")
def tiny_obstacles(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 12-frame 128x128 dataset of the obstacles level: posts labelled ``obstacle`` (read-only)."""
    return render(tmp_path_factory.mktemp("vision-obstacles") / "tiny", frames=12, seed=2, resolution=128,
                  level="obstacles")


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory: pytest.TempPathFactory, tiny_dataset: Path) -> Path:
    """A run folder trained for 2 epochs on the tiny dataset."""
    from vision.config import DetectorTrainArgs
    from vision.train import train

    out = tmp_path_factory.mktemp("vision-run") / "run"
    train(DetectorTrainArgs(data=tiny_dataset, out=out, epochs=2, batch_size=4, val_fraction=0.25,
                    augment=0.5, tensorboard=False, keep_epochs=False, seed=0))
    return out


@pytest.fixture(scope="session")
def tiny_sequences(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two short strike episodes at 64 px (treat as read-only), rendered with datagen's Python
    API (tests may import datagen; vision reads them through their files only)."""
    from datagen.sequence import SequenceJob, render_sequences

    out = tmp_path_factory.mktemp("seq") / "tiny"
    job = SequenceJob(episodes=2, seed=5, resolution=TINY_RES, max_after_contact_s=1.0, max_without_contact_s=1.0)
    render_sequences(job, out, workers=1)
    return out
