"""Check a dataset against its manifest: files, hashes, sizes, mask values, metadata.

Every path the dataset names (the manifest's shard tables and ``SHA256SUMS``, the names in a
``SHA256SUMS``, a metadata line's ``rgb`` and ``mask``) is followed only inside the dataset
(:func:`armstrike.inside`); one that leads out, and a malformed line, is a problem naming the
file and line, never a file opened elsewhere or a traceback.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from armstrike import UserError, file_sha256, inside
from datagen.episode import OUTCOMES, PHASES
from datagen.frames import FORMAT_NAME, FORMAT_VERSION
from datagen.sequence import FORMAT_NAME as SEQUENCE_FORMAT
from datagen.sequence import FORMAT_VERSION as SEQUENCE_VERSION
from datagen.shard import read_sums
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
    return file_sha256(path)


def _table(root: Path, shard: dict, key: str) -> Path:
    """The shard's file ``key`` (``"meta"``, ``"sha256sums"``, ...) named by the manifest, inside ``root``."""
    return inside(root, shard.get(key), f"{root / 'dataset.json'}: shards[{shard.get('index', '?')}].{key}")


def _check_sums(root: Path, shard: dict) -> list[str] | None:
    """Problems of a shard's SHA256SUMS and of every file it lists (None: the file is missing)."""
    problems = []
    sums_path = _table(root, shard, "sha256sums")
    if not sums_path.exists():
        return None
    if _sha(sums_path) != shard.get("sha256"):
        problems.append(f"{sums_path}: hash differs from the manifest")
    for digest, path in read_sums(sums_path):
        if not path.exists():
            problems.append(f"{path}: missing")
        elif _sha(path) != digest:
            problems.append(f"{path}: hash differs from SHA256SUMS (changed or corrupt)")
    return problems


def _check_shard(root: Path, shard: dict, size: int) -> list[str]:
    problems = _check_sums(root, shard)
    if problems is None:
        return [f"{_table(root, shard, 'sha256sums')}: missing"]
    meta_path = _table(root, shard, "meta")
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
        if not isinstance(meta, dict):
            problems.append(f"{meta_path}:{n + 1}: not a JSON object")
            continue
        missing = [f for f in REQUIRED_FIELDS if f not in meta]
        if missing:
            problems.append(f"{meta_path}:{n + 1}: missing fields {', '.join(missing)}")
            continue
        if meta["index"] != start + n:
            problems.append(f"{meta_path}:{n + 1}: index {meta['index']}, expected {start + n}")
        problems += _check_images(root, meta, size, f"{meta_path}:{n + 1}")
    return problems


def _check_images(root: Path, meta: dict, size: int, where: str) -> list[str]:
    """Problems of the RGB and mask PNGs a metadata line (``where``: its file and line) names."""
    try:
        rgb_path, mask_path = inside(root, meta["rgb"], where), inside(root, meta["mask"], where)
    except UserError as exc:
        return [str(exc)]
    problems = []
    rgb = cv2.imread(str(rgb_path), cv2.IMREAD_UNCHANGED) if rgb_path.is_file() else None
    mask = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED) if mask_path.is_file() else None
    if rgb is None:
        return [f"{rgb_path}: missing or not a readable PNG"]
    if mask is None:
        return [f"{mask_path}: missing or not a readable PNG"]
    if rgb.shape != (size, size, 3):
        problems.append(f"{rgb_path}: shape {rgb.shape}, expected {(size, size, 3)}")
    if mask.shape != (size, size) or mask.dtype != np.uint8:
        problems.append(f"{mask_path}: shape {mask.shape} {mask.dtype}, expected {(size, size)} uint8")
    elif mask.max() >= len(CLASS_NAMES):
        problems.append(f"{mask_path}: class id {mask.max()} >= {len(CLASS_NAMES)}")
    return problems


def _each_shard(root: Path, doc: dict, check) -> list[str]:
    """``check(shard)``'s problems for every shard of the manifest; a shard whose entry or
    files are malformed (a path out of the dataset, a broken SHA256SUMS line) is one problem."""
    manifest = root / "dataset.json"
    shards = doc.get("shards")
    if not isinstance(shards, list):
        return [f"{manifest}: no list of shards"]
    problems = []
    for i, shard in enumerate(shards):
        if not isinstance(shard, dict):
            problems.append(f"{manifest}: shards[{i}] is not an object")
            continue
        try:
            problems += check(shard)
        except UserError as exc:
            problems.append(str(exc))
        except (KeyError, TypeError, ValueError) as exc:
            problems.append(f"{manifest}: shards[{i}] is malformed ({type(exc).__name__}: {exc})")
        except OSError as exc:
            problems.append(f"{exc.filename}: unreadable ({exc.strerror})")
    return problems


def validate_dataset(root: Path) -> list[str]:
    """Every problem found in dataset ``root`` (frames or sequences), one line each naming the
    file (empty: valid)."""
    manifest = root / "dataset.json"
    if not manifest.exists():
        return [f"{manifest}: missing (is {root} a dataset folder?)"]
    try:
        doc = json.loads(manifest.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
        return [f"{manifest}: not valid JSON ({exc})"]
    if not isinstance(doc, dict):
        return [f"{manifest}: not a JSON object: render the dataset again"]
    known = {(FORMAT_NAME, FORMAT_VERSION), (SEQUENCE_FORMAT, SEQUENCE_VERSION)}
    if (doc.get("format"), doc.get("format_version")) not in known:
        return [f"{manifest}: format {doc.get('format')} v{doc.get('format_version')}, "
                f"expected {FORMAT_NAME} v{FORMAT_VERSION} or {SEQUENCE_FORMAT} v{SEQUENCE_VERSION}"]
    if doc.get("status") != "complete":
        return [f"{manifest}: status {doc.get('status')!r}: rerun the same render command to finish it"]
    if not isinstance(doc.get("resolution"), int):
        return [f"{manifest}: resolution {doc.get('resolution')!r} is not a whole number: render the dataset again"]
    if doc["format"] == SEQUENCE_FORMAT:
        return _validate_sequences(root, doc)
    problems = _each_shard(root, doc, lambda shard: _check_shard(root, shard, doc["resolution"]))
    n_frames = _total(doc, lambda s: s["frames"][1] - s["frames"][0])
    if n_frames is None:
        problems.append(f"{manifest}: the shards' frame ranges are malformed: render the dataset again")
    elif n_frames != doc.get("frames"):
        problems.append(f"{manifest}: shards hold {n_frames} frames, manifest says {doc.get('frames')}")
    return problems


def _total(doc: dict, count) -> int | None:
    """The sum of ``count(shard)`` over the manifest's shards, or None if an entry is malformed."""
    try:
        return sum(int(count(s)) for s in doc["shards"])
    except (KeyError, TypeError, ValueError, IndexError):
        return None


def _jsonl(path: Path) -> tuple[list[dict], list[str]]:
    """The lines of a JSON-lines file, and a problem per line that is not JSON."""
    rows, problems = [], []
    for n, line in enumerate(path.read_text().splitlines()):
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            problems.append(f"{path}:{n + 1}: not valid JSON")
            continue
        if isinstance(row, dict):
            rows.append(row)
        else:
            problems.append(f"{path}:{n + 1}: not a JSON object")
    return rows, problems


def _check_sequence_shard(root: Path, shard: dict, size: int) -> tuple[list[str], list[dict]]:
    problems = _check_sums(root, shard)
    if problems is None:
        return [f"{_table(root, shard, 'sha256sums')}: missing"], []
    meta_path, ep_path = _table(root, shard, "meta"), _table(root, shard, "episodes_meta")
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
        problems += _check_images(root, meta, size, f"{meta_path}:{n + 1}")
    return problems, episodes


def _validate_sequences(root: Path, doc: dict) -> list[str]:
    manifest = root / "dataset.json"
    outcomes = dict.fromkeys(OUTCOMES, 0)

    def check(shard: dict) -> list[str]:
        found, eps = _check_sequence_shard(root, shard, doc["resolution"])
        for e in eps:
            if e.get("outcome") in outcomes:
                outcomes[e["outcome"]] += 1
        return found

    problems = _each_shard(root, doc, check)
    episodes, frames = _total(doc, lambda s: s["episodes"][1] - s["episodes"][0]), _total(doc, lambda s: s["frames"])
    if episodes is None or frames is None:
        return problems + [f"{manifest}: the shards' episode ranges or frame counts are malformed: render it again"]
    if episodes != doc.get("episodes"):
        problems.append(f"{manifest}: shards hold {episodes} episodes, manifest says {doc.get('episodes')}")
    if frames != doc.get("frames"):
        problems.append(f"{manifest}: shards hold {frames} frames, manifest says {doc.get('frames')}")
    if outcomes != doc.get("outcomes"):
        problems.append(f"{manifest}: outcomes {doc.get('outcomes')}, the episodes say {outcomes}")
    return problems
