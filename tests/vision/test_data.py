"""Reading datasets through their files; every broken file is named."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from armstrike import UserError
from vision.data import BASE_CLASS_NAMES, CLASS_NAMES, read_dataset, read_frame


@pytest.fixture()
def copy(tiny_dataset: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(tiny_dataset, tmp_path / "data"))


def test_reads_frames_masks_and_metadata(tiny_dataset: Path) -> None:
    index = read_dataset(tiny_dataset, verify_hashes=True)
    assert len(index) == 16 and index.resolution == 64 and index.class_names == BASE_CLASS_NAMES
    rgb, mask = read_frame(index, 3)
    assert rgb.shape == (64, 64, 3) and rgb.dtype == np.uint8
    assert mask.shape == (64, 64) and mask.max() < len(CLASS_NAMES)
    assert np.array(index.frames[3]["K"]).shape == (3, 3)


def test_a_missing_manifest_is_named(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="dataset.json"):
        read_dataset(tmp_path / "empty")


def test_a_wrong_format_version_is_refused(copy: Path) -> None:
    doc = json.loads((copy / "dataset.json").read_text())
    (copy / "dataset.json").write_text(json.dumps(doc | {"format_version": 99}))
    with pytest.raises(UserError, match="format_version 99"):
        read_dataset(copy)


def test_a_truncated_metadata_file_is_named(copy: Path) -> None:
    meta = next(copy.glob("shards/*/meta.jsonl"))
    text = meta.read_text()
    meta.write_text(text[: len(text) // 2])
    with pytest.raises(UserError, match="meta.jsonl"):
        read_dataset(copy)


def test_a_corrupt_or_missing_png_is_named(copy: Path) -> None:
    index = read_dataset(copy)
    rgb = copy / index.frames[2]["rgb"]
    rgb.write_bytes(rgb.read_bytes()[:40])
    with pytest.raises(UserError, match=rgb.name):
        read_frame(index, 2)
    mask = copy / index.frames[4]["mask"]
    mask.unlink()
    with pytest.raises(UserError, match=f"{mask.name}: missing"):
        read_frame(index, 4)


def test_changed_shard_files_fail_the_hash_check(copy: Path) -> None:
    sums = next(copy.glob("shards/*/SHA256SUMS"))
    sums.write_text(sums.read_text() + "\n")
    with pytest.raises(UserError, match="SHA256SUMS"):
        read_dataset(copy, verify_hashes=True)
