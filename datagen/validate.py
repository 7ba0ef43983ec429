"""Check a dataset against its manifest: files, hashes, sizes, mask values, metadata."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np

from datagen.episode import OUTCOMES, PHASES
from datagen.frames import FORMAT_NAME, FORMAT_VERSION
from datagen.sequence import FORMAT_NAME as SEQUENCE_FORMAT
from datagen.sequence import FORMAT_VERSION as SEQUENCE_VERSION
from sim import CLASS_NAMES

__all__ = ["EPISODE_FIELDS", "REQUIRED_FIELDS", "SEQUENCE_FIELDS", "validate_dataset"]

REQUIRED_FIELDS = (
    "index", "seed", "rgb", "mask", "image_size", "K", "T_cam_world", "ball_xyz_world",
    "ball_uv_px", "ball_visible_fraction", "bucket_xyz_world", "bucket_uv_px", "tip_xyz_world",
    "q_rad", "randomization",
)
"""Metadata fields every frame must carry."""
SEQUENCE_FIELDS = (
    "episode", "t", "time_s", "image_size", "K", "T_cam_world", "ball_xyz_world", "ball_velocity_xyz_world",
    "ball_radius_m", "ball_uv_px", "ball_radius_px", "ball_in_view", "ball_pixels", "ball_visible_fraction",
    "phase", "phase_physical", "bucket_xyz_world", "bucket_rim_xyz_world", "bucket_uv_px", "tip_xyz_world",
    "q_rad", "class_pixels", "rgb", "mask",
)
"""Fields every frame line of a sequence dataset must carry."""
EPISODE_FIELDS = ("episode", "seed", "frames", "outcome", "contact_t", "strike", "table", "bucket",
                  "ball_radius_m", "randomization")
"""Fields every episode line of a sequence dataset must carry."""


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check_sums(root: Path, shard: dict) -> list[str] | None:
    """Problems of a shard's SHA256SUMS and of every file it lists (None: the file is missing)."""
    problems = []
    sums_path = root / shard["sha256sums"]
    if not sums_path.exists():
        return None
    if _sha(sums_path) != shard["sha256"]:
        problems.append(f"{sums_path}: hash differs from the manifest")
    for line in sums_path.read_text().splitlines():
        digest, name = line.split("  ", 1)
        path = sums_path.parent / name
        if not path.exists():
            problems.append(f"{path}: missing")
        elif _sha(path) != digest:
            problems.append(f"{path}: hash differs from SHA256SUMS (changed or corrupt)")
    return problems


def _check_shard(root: Path, shard: dict, size: int) -> list[str]:
    problems = _check_sums(root, shard)
    if problems is None:
        return [f"{root / shard['sha256sums']}: missing"]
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
    """Every problem found in dataset ``root`` (frames or sequences), one line each naming the
    file (empty: valid)."""
    manifest = root / "dataset.json"
    if not manifest.exists():
        return [f"{manifest}: missing (is {root} a dataset folder?)"]
    try:
        doc = json.loads(manifest.read_text())
    except json.JSONDecodeError as exc:
        return [f"{manifest}: not valid JSON ({exc})"]
    known = {(FORMAT_NAME, FORMAT_VERSION), (SEQUENCE_FORMAT, SEQUENCE_VERSION)}
    if (doc.get("format"), doc.get("format_version")) not in known:
        return [f"{manifest}: format {doc.get('format')} v{doc.get('format_version')}, "
                f"expected {FORMAT_NAME} v{FORMAT_VERSION} or {SEQUENCE_FORMAT} v{SEQUENCE_VERSION}"]
    if doc.get("status") != "complete":
        return [f"{manifest}: status {doc.get('status')!r}: rerun the same render command to finish it"]
    if doc["format"] == SEQUENCE_FORMAT:
        return _validate_sequences(root, doc)
    problems = []
    n_frames = sum(s["frames"][1] - s["frames"][0] for s in doc["shards"])
    if n_frames != doc["frames"]:
        problems.append(f"{manifest}: shards hold {n_frames} frames, manifest says {doc['frames']}")
    for shard in doc["shards"]:
        problems += _check_shard(root, shard, doc["resolution"])
    return problems


def _jsonl(path: Path) -> tuple[list[dict], list[str]]:
    """The lines of a JSON-lines file, and a problem per line that is not JSON."""
    rows, problems = [], []
    for n, line in enumerate(path.read_text().splitlines()):
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            problems.append(f"{path}:{n + 1}: not valid JSON")
    return rows, problems


def _check_sequence_shard(root: Path, shard: dict, size: int) -> tuple[list[str], list[dict]]:
    problems = _check_sums(root, shard)
    if problems is None:
        return [f"{root / shard['sha256sums']}: missing"], []
    meta_path, ep_path = root / shard["meta"], root / shard["episodes_meta"]
    for path in (meta_path, ep_path):
        if not path.exists():
            return problems + [f"{path}: missing"], []
    frames, bad = _jsonl(meta_path)
    episodes, bad_ep = _jsonl(ep_path)
    problems += bad + bad_ep
    start, stop = shard["episodes"]
    if [e.get("episode") for e in episodes] != list(range(start, stop)):
        problems.append(f"{ep_path}: episodes {[e.get('episode') for e in episodes]}, expected {start} to {stop - 1}")
    for n, e in enumerate(episodes):
        missing = [f for f in EPISODE_FIELDS if f not in e]
        if missing:
            problems.append(f"{ep_path}:{n + 1}: missing fields {', '.join(missing)}")
        elif e["outcome"] not in OUTCOMES:
            problems.append(f"{ep_path}:{n + 1}: outcome {e['outcome']!r} is not one of {', '.join(OUTCOMES)}")
    if len(frames) != shard["frames"]:
        problems.append(f"{meta_path}: {len(frames)} lines, the manifest says {shard['frames']}")
    expected = [(e.get("episode"), t) for e in episodes for t in range(int(e.get("frames", 0)))]
    got = [(m.get("episode"), m.get("t")) for m in frames]
    if got != expected:
        counts = {e.get("episode"): sum(1 for m in frames if m.get("episode") == e.get("episode")) for e in episodes}
        problems.append(f"{meta_path}: frames per episode {counts} (in order, t = 0, 1, ...) do not match "
                        f"{ep_path.name}'s {[e.get('frames') for e in episodes]}")
    for n, meta in enumerate(frames):
        missing = [f for f in SEQUENCE_FIELDS if f not in meta]
        if missing:
            problems.append(f"{meta_path}:{n + 1}: missing fields {', '.join(missing)}")
            continue
        for key in ("phase", "phase_physical"):
            if meta[key] not in PHASES:
                problems.append(f"{meta_path}:{n + 1}: {key} {meta[key]!r} is not one of {', '.join(PHASES)}")
        problems += _check_images(root, meta, size)
    return problems, episodes


def _validate_sequences(root: Path, doc: dict) -> list[str]:
    manifest = root / "dataset.json"
    problems, outcomes, frames, episodes = [], dict.fromkeys(OUTCOMES, 0), 0, 0
    for shard in doc["shards"]:
        found, eps = _check_sequence_shard(root, shard, doc["resolution"])
        problems += found
        frames += shard["frames"]
        episodes += shard["episodes"][1] - shard["episodes"][0]
        for e in eps:
            if e.get("outcome") in outcomes:
                outcomes[e["outcome"]] += 1
    if episodes != doc["episodes"]:
        problems.append(f"{manifest}: shards hold {episodes} episodes, manifest says {doc['episodes']}")
    if frames != doc["frames"]:
        problems.append(f"{manifest}: shards hold {frames} frames, manifest says {doc['frames']}")
    if outcomes != doc.get("outcomes"):
        problems.append(f"{manifest}: outcomes {doc.get('outcomes')}, the episodes say {outcomes}")
    return problems
