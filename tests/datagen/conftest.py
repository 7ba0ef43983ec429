from __future__ import annotations

import filecmp
from pathlib import Path

import pytest

from datagen.frames import RenderJob, render_dataset

TINY = RenderJob(frames=10, seed=7, resolution=64, shard_size=4)


def tree_bytes(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (relative path -> bytes)."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def assert_same_tree(a: Path, b: Path) -> None:
    ta, tb = tree_bytes(a), tree_bytes(b)
    assert sorted(ta) == sorted(tb)
    different = [k for k in ta if ta[k] != tb[k]]
    assert not different, different
    assert filecmp.cmp(a / "dataset.json", b / "dataset.json", shallow=False)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "data"
    render_dataset(TINY, out, workers=1)
    return out
