"""Read an armstrike dataset through its files: manifest, per-frame metadata, images.

vision never imports datagen: this module knows the on-disk format
(``dataset.json`` + ``shards/NNNNN/meta.jsonl`` + RGB and class-id mask PNGs)
and nothing else. Every problem names the file and raises :class:`UserError`. Every path
the dataset names (a shard's tables and ``SHA256SUMS`` in the manifest, a frame's ``rgb`` and
``mask``) is followed only inside the dataset folder (:func:`armstrike.inside`): one that
leads out is refused naming the file and line.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from armstrike import UserError, inside, read_json, read_png
from armstrike import progress as bar
from armstrike import read_jsonl as read_jsonl_rows

__all__ = [
    "BASE_CLASS_NAMES",
    "CLASS_NAMES",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "DatasetIndex",
    "read_dataset",
    "read_frame",
    "read_frame_files",
    "read_jsonl",
    "read_manifest",
    "read_png",
    "check_class_names",
    "shard_entries",
    "shard_file",
    "verify_shard_hash",
]

FORMAT_NAME = "armstrike-dataset"
FORMAT_VERSION = 1
CLASS_NAMES = ("background", "table", "arm", "ball", "bucket", "obstacle")
"""Class ids 0..5, as the dataset format defines them."""
BASE_CLASS_NAMES = CLASS_NAMES[:5]
"""The classes of a world without obstacle posts: what its datasets and their checkpoints list."""
MANIFEST = "dataset.json"
IMAGE_KEYS = ("rgb", "mask")
"""A frame line's fields that name files (relative to the dataset folder)."""


@dataclass(frozen=True)
class DatasetIndex:
    """A dataset's manifest and every frame's metadata line (images are read lazily).

    Attributes:
        root: the dataset folder.
        manifest: ``dataset.json`` as a dict.
        frames: one metadata dict per frame, in index order.
        manifest_sha256: hash of ``dataset.json`` (recorded in checkpoints).
    """

    root: Path
    manifest: dict[str, Any]
    frames: list[dict[str, Any]]
    manifest_sha256: str

    @property
    def resolution(self) -> int:
        """Square image size, pixels."""
        return int(self.manifest["resolution"])

    @property
    def class_names(self) -> tuple[str, ...]:
        """Class names by id."""
        return tuple(c["name"] for c in sorted(self.manifest["classes"], key=lambda c: c["id"]))

    def __len__(self) -> int:
        return len(self.frames)


def read_dataset(root: str | Path, verify_hashes: bool = False) -> DatasetIndex:
    """Read ``root/dataset.json`` and every shard's ``meta.jsonl``.

    Args:
        root: the dataset folder.
        verify_hashes: also check each shard's ``SHA256SUMS`` against the manifest.

    Raises:
        UserError: naming the missing, truncated or corrupt file, or the wrong format.
    """
    root = Path(root)
    doc, path = read_manifest(root, FORMAT_NAME, FORMAT_VERSION, "python -m datagen render")
    frames: list[dict[str, Any]] = []
    for i, shard in shard_entries(root, doc):
        if verify_hashes:
            verify_shard_hash(root, shard)
        try:
            start, stop = (int(x) for x in shard["frames"])
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"{path}: shards[{i}].frames is not a [start, stop) pair: render the dataset again") from exc
        frames += read_jsonl(shard_file(root, shard, "meta"), stop - start, root, IMAGE_KEYS)
    if len(frames) != doc.get("frames"):
        raise UserError(f"{path}: shards hold {len(frames)} frames, manifest says {doc.get('frames')}")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return DatasetIndex(root, doc, frames, digest)


def read_manifest(root: Path, format_name: str, format_version: int, render: str) -> tuple[dict[str, Any], Path]:
    """``root/dataset.json`` checked for its format, version, status and classes.

    Args:
        root: the dataset folder.
        format_name: the manifest's expected ``format``.
        format_version: the ``format_version`` this vision reads.
        render: the command that makes such a dataset (named in the messages).

    Returns:
        The manifest and its path. Raises :class:`UserError` naming what is wrong.
    """
    if not root.is_dir():
        raise UserError(f"{root}: no such dataset folder: render one with {render}")
    path = root / MANIFEST
    doc = read_json(path, missing_hint=f"is {path.parent} a dataset folder? (render one with {render})",
                    invalid_hint="render it again")
    if not isinstance(doc, dict) or doc.get("format") != format_name:
        found = doc.get("format") if isinstance(doc, dict) else None
        raise UserError(f"{path}: not an {format_name} manifest (format {found!r}): render one with {render}")
    if doc.get("format_version") != format_version:
        raise UserError(
            f"{path}: format_version {doc.get('format_version')}, this vision reads "
            f"{format_version}: render the dataset again with this datagen"
        )
    if doc.get("status") != "complete":
        raise UserError(f"{path}: status {doc.get('status')!r}: rerun its render command to finish it")
    check_class_names(tuple(c["name"] for c in sorted(doc.get("classes", []), key=lambda c: c["id"])), path,
                      f"render it again with {render}")
    return doc, path


def check_class_names(names: tuple[str, ...], where: Any, fix: str) -> tuple[str, ...]:
    """``names`` if they are :data:`CLASS_NAMES` or its first five (a world without posts), else
    :class:`UserError` naming ``where`` and ``fix``."""
    if names not in (CLASS_NAMES, BASE_CLASS_NAMES):
        raise UserError(f"{where}: classes {names}, expected {CLASS_NAMES} or its first five: {fix}")
    return names


def shard_entries(root: Path, doc: dict[str, Any]) -> list[tuple[int, dict[str, Any]]]:
    """``(i, shard)`` for each entry of the manifest's ``shards``, each checked to be an object."""
    shards = doc.get("shards", [])
    if not isinstance(shards, list) or not all(isinstance(s, dict) for s in shards):
        raise UserError(f"{root / MANIFEST}: shards is not a list of objects: render the dataset again")
    return list(enumerate(shards))


def shard_file(root: Path, shard: dict[str, Any], key: str) -> Path:
    """The shard's file ``key`` (``"meta"``, ``"sha256sums"``, ...) that the manifest names,
    inside ``root`` (:func:`armstrike.inside`; :class:`UserError` naming the manifest if not)."""
    return inside(root, shard.get(key), f"{root / MANIFEST}: shards[{shard.get('index', '?')}].{key}")


def verify_shard_hash(root: Path, shard: dict[str, Any]) -> None:
    """Check a shard's ``SHA256SUMS`` against the manifest's hash of it (:class:`UserError` if not)."""
    sums = shard_file(root, shard, "sha256sums")
    if not sums.exists():
        raise UserError(f"{sums}: missing")
    if hashlib.sha256(sums.read_bytes()).hexdigest() != shard.get("sha256"):
        raise UserError(f"{sums}: hash differs from the manifest (changed or corrupt)")


def read_jsonl(path: Path, expected_lines: int, root: Path | None = None,
               path_keys: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """The JSON objects of ``path``, one a line; exactly ``expected_lines`` of them or :class:`UserError`.

    Args:
        path: the JSON-lines file.
        expected_lines: how many lines it must have.
        root: the dataset folder, with ``path_keys``.
        path_keys: fields of each line that name a file under ``root`` (``rgb``, ``mask``):
            each must be there and stay inside ``root`` (:func:`armstrike.inside`).
    """
    rows = read_jsonl_rows(path)
    if len(rows) != expected_lines:
        raise UserError(f"{path}: {len(rows)} lines, expected {expected_lines} (truncated?)")
    for n, row in enumerate(rows, 1):
        for key in path_keys:
            inside(root if root is not None else path.parent, row.get(key), f"{path}:{n}: {key}")
    return rows


def read_frame(index: DatasetIndex, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame ``i``'s RGB ``(H, W, 3)`` uint8 and class mask ``(H, W)`` uint8."""
    return read_frame_files(index.root, index.frames[i], index.resolution)


def read_frame_files(root: Path, meta: dict[str, Any], size: int) -> tuple[np.ndarray, np.ndarray]:
    """The RGB ``(size, size, 3)`` uint8 and class mask ``(size, size)`` uint8 that a frame's
    metadata line names (``meta["rgb"]``, ``meta["mask"]``, relative to ``root`` and inside it)."""
    where = f"{root}: the line of frame {meta.get('index', (meta.get('episode'), meta.get('t')))}"
    rgb_path, mask_path = (inside(root, meta.get(key), f"{where}: {key}") for key in IMAGE_KEYS)
    rgb = read_png(rgb_path, cv2.IMREAD_COLOR)[..., ::-1]
    mask = read_png(mask_path, cv2.IMREAD_UNCHANGED)
    if rgb.shape != (size, size, 3):
        raise UserError(f"{rgb_path}: shape {rgb.shape}, expected {(size, size, 3)}")
    if mask.shape != (size, size) or mask.dtype != np.uint8 or mask.max() >= len(CLASS_NAMES):
        raise UserError(f"{mask_path}: not a {size}x{size} uint8 mask of class ids 0-{len(CLASS_NAMES) - 1}")
    return np.ascontiguousarray(rgb), mask


def load_arrays(index: DatasetIndex, progress: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Every frame: RGB ``(N, H, W, 3)`` uint8 and masks ``(N, H, W)`` uint8 (in memory)."""
    n, s = len(index), index.resolution
    rgbs = np.empty((n, s, s, 3), np.uint8)
    masks = np.empty((n, s, s), np.uint8)
    for i in bar(range(n), desc=f"read {index.root.name}", disable=not progress, leave=False):
        rgbs[i], masks[i] = read_frame(index, i)
    return rgbs, masks


def camera_arrays(index: DatasetIndex) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame ``K`` ``(N, 3, 3)`` and ``T_cam_world`` ``(N, 4, 4)``, float64."""
    K = np.array([f["K"] for f in index.frames], dtype=float)
    T = np.array([f["T_cam_world"] for f in index.frames], dtype=float)
    return K, T
