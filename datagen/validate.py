"""Check a dataset against its manifest: files, hashes, sizes, mask values, metadata."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np

from datagen.shard import FORMAT_NAME, FORMAT_VERSION
from sim import CLASS_NAMES

__all__ = ["REQUIRED_FIELDS", "validate_dataset"]

REQUIRED_FIELDS = (
    "index", "seed", "rgb", "mask", "image_size", "K", "T_cam_world", "ball_xyz_world",
    "ball_uv_px", "ball_visible_fraction", "bucket_xyz_world", "bucket_uv_px", "tip_xyz_world",
    "q_rad", "randomization",
)
"""Metadata fields every frame must carry."""


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check_shard(root: Path, shard: dict, size: int) -> list[str]:
    problems = []
    sums_path = root / shard["sha256sums"]
    if not sums_path.exists():
        return [f"{sums_path}: missing"]
    if _sha(sums_path) != shard["sha256"]:
        problems.append(f"{sums_path}: hash differs from the manifest")
    for line in sums_path.read_text().splitlines():
        digest, name = line.split("  ", 1)
        path = sums_path.parent / name
        if not path.exists():
            problems.append(f"{path}: missing")
        elif _sha(path) != digest:
            problems.append(f"{path}: hash differs from SHA256SUMS (changed or corrupt)")
    meta_path = root / shard["meta"]
    if not meta_path.exists():
        return problems + [f"{meta_path}: missing"]
    lines = meta_path.read_text().splitlines()
    start, stop = shard["frames"]
    if len(lines) != stop - start:
        problems.append(f"{meta_path}: {len(lines)} lines, expected {stop - start}")
    for n, line in enumerate(lines):
        try:
            meta = json.loads(line)
        except json.JSONDecodeError:
            problems.append(f"{meta_path}:{n + 1}: not valid JSON")
            continue
        missing = [f for f in REQUIRED_FIELDS if f not in meta]
        if missing:
            problems.append(f"{meta_path}:{n + 1}: missing fields {', '.join(missing)}")
            continue
        if meta["index"] != start + n:
            problems.append(f"{meta_path}:{n + 1}: index {meta['index']}, expected {start + n}")
        problems += _check_images(root, meta, size)
    return problems


def _check_images(root: Path, meta: dict, size: int) -> list[str]:
    problems = []
    rgb = cv2.imread(str(root / meta["rgb"]), cv2.IMREAD_UNCHANGED)
    mask = cv2.imread(str(root / meta["mask"]), cv2.IMREAD_UNCHANGED)
    if rgb is None:
        return [f"{root / meta['rgb']}: missing or not a readable PNG"]
    if mask is None:
        return [f"{root / meta['mask']}: missing or not a readable PNG"]
    if rgb.shape != (size, size, 3):
        problems.append(f"{root / meta['rgb']}: shape {rgb.shape}, expected {(size, size, 3)}")
    if mask.shape != (size, size) or mask.dtype != np.uint8:
        problems.append(f"{root / meta['mask']}: shape {mask.shape} {mask.dtype}, expected {(size, size)} uint8")
    elif mask.max() >= len(CLASS_NAMES):
        problems.append(f"{root / meta['mask']}: class id {mask.max()} >= {len(CLASS_NAMES)}")
    return problems


def validate_dataset(root: Path) -> list[str]:
    """Every problem found in dataset ``root``, one line each naming the file (empty: valid)."""
    manifest = root / "dataset.json"
    if not manifest.exists():
        return [f"{manifest}: missing (is {root} a dataset folder?)"]
    try:
        doc = json.loads(manifest.read_text())
    except json.JSONDecodeError as exc:
        return [f"{manifest}: not valid JSON ({exc})"]
    if doc.get("format") != FORMAT_NAME or doc.get("format_version") != FORMAT_VERSION:
        return [f"{manifest}: format {doc.get('format')} v{doc.get('format_version')}, "
                f"expected {FORMAT_NAME} v{FORMAT_VERSION}"]
    if doc.get("status") != "complete":
        return [f"{manifest}: status {doc.get('status')!r}: rerun the same render command to finish it"]
    problems = []
    n_frames = sum(s["frames"][1] - s["frames"][0] for s in doc["shards"])
    if n_frames != doc["frames"]:
        problems.append(f"{manifest}: shards hold {n_frames} frames, manifest says {doc['frames']}")
    for shard in doc["shards"]:
        problems += _check_shard(root, shard, doc["resolution"])
    return problems
