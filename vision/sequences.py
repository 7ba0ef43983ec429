"""Read an armstrike sequence dataset through its files: manifest, episodes, frames.

vision never imports datagen: this module knows the on-disk format that
``python -m datagen render-seq`` writes (``dataset.json`` with ``"format":
"armstrike-sequences"``; ``shards/NNNNN/meta.jsonl``, one line per frame, episodes and
frames in order; ``shards/NNNNN/episodes.jsonl``, one line per episode; an RGB and a
class-id mask PNG per frame) and nothing else. The manifest checks and the PNG reading
are :mod:`vision.data`'s; every problem names the file and raises :class:`UserError`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import UserError
from vision.data import (
    IMAGE_KEYS,
    DatasetIndex,
    read_frame_files,
    read_jsonl,
    read_manifest,
    shard_entries,
    shard_file,
    verify_shard_hash,
)

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "PHASES",
    "OUTCOMES",
    "Episode",
    "SequenceIndex",
    "read_episode_frames",
    "read_sequences",
    "sequence_frames",
]

FORMAT_NAME = "armstrike-sequences"
FORMAT_VERSION = 1
PHASES = ("resting", "rolling", "airborne", "in_bucket", "off_table", "hidden")
"""A frame's ``phase`` labels (``phase_physical`` never says ``hidden``)."""
OUTCOMES = ("bucket", "off_table", "table")
"""An episode's ``outcome`` labels."""
RENDER = "python -m datagen render-seq"


@dataclass(frozen=True)
class Episode:
    """One episode: its ``episodes.jsonl`` line and its frames' ``meta.jsonl`` lines.

    Attributes:
        record: the episode line (``episode``, ``frames``, ``outcome``, ``contact_t``,
            ``strike``, ``table``, ``bucket``, ``ball_radius_m``, ...).
        frames: one dict per frame, in time order (``t`` = 0, 1, ...): ``K``,
            ``T_cam_world``, ``ball_xyz_world`` (metres), ``ball_velocity_xyz_world`` (m/s),
            ``phase``, ``phase_physical``, ``rgb``, ``mask`` (paths relative to the dataset), ...
    """

    record: dict[str, Any]
    frames: list[dict[str, Any]]

    @property
    def index(self) -> int:
        """The episode's number in the dataset."""
        return int(self.record["episode"])

    @property
    def outcome(self) -> str:
        """``"bucket"``, ``"off_table"`` or ``"table"`` (:data:`OUTCOMES`)."""
        return str(self.record["outcome"])

    def __len__(self) -> int:
        return len(self.frames)

    def array(self, key: str) -> np.ndarray:
        """Every frame's ``key`` stacked, float64 (``"ball_xyz_world"`` gives ``(N, 3)``)."""
        return np.array([f[key] for f in self.frames], dtype=float)


@dataclass(frozen=True)
class SequenceIndex:
    """A sequence dataset's manifest and every episode's metadata (images are read lazily).

    Attributes:
        root: the dataset folder.
        manifest: ``dataset.json`` as a dict (``config`` holds the scene that made it).
        episodes: the episodes in order.
        manifest_sha256: hash of ``dataset.json``.
    """

    root: Path
    manifest: dict[str, Any]
    episodes: list[Episode]
    manifest_sha256: str

    @property
    def resolution(self) -> int:
        """Square image size, pixels."""
        return int(self.manifest["resolution"])

    @property
    def fps(self) -> float:
        """Frames per second (the control rate)."""
        return float(self.manifest["fps"])

    @property
    def frames(self) -> int:
        """Frames over all episodes."""
        return sum(len(e) for e in self.episodes)

    def __len__(self) -> int:
        return len(self.episodes)

    def __iter__(self) -> Iterator[Episode]:
        return iter(self.episodes)


def read_sequences(root: str | Path, verify_hashes: bool = False) -> SequenceIndex:
    """Read ``root/dataset.json``, every shard's ``episodes.jsonl`` and ``meta.jsonl``.

    Args:
        root: the dataset folder (made by ``python -m datagen render-seq``).
        verify_hashes: also check each shard's ``SHA256SUMS`` against the manifest.

    Raises:
        UserError: naming the missing, truncated or corrupt file, the wrong format, an
            unfinished render, or frames that do not match their episodes.
    """
    root = Path(root)
    doc, path = read_manifest(root, FORMAT_NAME, FORMAT_VERSION, RENDER)
    episodes: list[Episode] = []
    for i, shard in shard_entries(root, doc):
        if verify_hashes:
            verify_shard_hash(root, shard)
        try:
            start, stop = (int(x) for x in shard["episodes"])
            n_frames = int(shard["frames"])
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"{path}: shards[{i}] has no [start, stop) episodes and frame count: "
                            f"render the dataset again") from exc
        ep_path = shard_file(root, shard, "episodes_meta")
        records = read_jsonl(ep_path, stop - start)
        meta_path = shard_file(root, shard, "meta")
        frames = read_jsonl(meta_path, n_frames, root, IMAGE_KEYS)
        at = 0
        for line, record in enumerate(records, 1):
            try:
                n = int(record["frames"])
            except (KeyError, TypeError, ValueError):
                n = -1
            if n < 0 or "episode" not in record or "outcome" not in record:
                raise UserError(f"{ep_path}:{line}: no episode, outcome and frame count: render the dataset again")
            mine = frames[at:at + n]
            at += n
            if len(mine) != n or any(f.get("episode") != record["episode"] or f.get("t") != t
                                     for t, f in enumerate(mine)):
                raise UserError(f"{meta_path}: frames of episode {record['episode']} missing or out of "
                                f"order: render the dataset again")
            episodes.append(Episode(record, mine))
        if at != len(frames):
            raise UserError(f"{meta_path}: {len(frames) - at} frames belong to no episode: render it again")
    if len(episodes) != doc.get("episodes"):
        raise UserError(f"{path}: shards hold {len(episodes)} episodes, manifest says {doc.get('episodes')}")
    if sum(len(e) for e in episodes) != doc.get("frames"):
        raise UserError(f"{path}: shards hold {sum(len(e) for e in episodes)} frames, "
                        f"manifest says {doc.get('frames')}")
    return SequenceIndex(root, doc, episodes, hashlib.sha256(path.read_bytes()).hexdigest())


def read_episode_frames(index: SequenceIndex, episode: Episode) -> tuple[np.ndarray, np.ndarray]:
    """An episode's RGB frames ``(N, H, W, 3)`` uint8 and class masks ``(N, H, W)`` uint8."""
    n, s = len(episode), index.resolution
    rgbs = np.empty((n, s, s, 3), np.uint8)
    masks = np.empty((n, s, s), np.uint8)
    for i, meta in enumerate(episode.frames):
        rgbs[i], masks[i] = read_frame_files(index.root, meta, s)
    return rgbs, masks


def sequence_frames(index: SequenceIndex, stride: int = 1) -> DatasetIndex:
    """A sequence dataset's frames as a frame dataset's index, for training a detector on them.

    Frames of one episode at 60 frames/s are nearly alike, so only every ``stride``-th frame
    of each episode is kept (``t`` = 0, stride, 2 * stride, ...). Each kept frame's metadata
    line is the sequence's (``rgb``, ``mask``, ``K``, ``T_cam_world``, ``phase``, ...), so
    :func:`vision.data.read_frame` reads it as it reads a rendered frame.

    Args:
        index: the sequence dataset (:func:`read_sequences`).
        stride: keep every ``stride``-th frame of each episode, >= 1.
    """
    if stride < 1:
        raise UserError(f"stride {stride}: use 1 or more (1 keeps every frame)")
    frames = [f for e in index.episodes for f in e.frames[::stride]]
    return DatasetIndex(index.root, index.manifest, frames, index.manifest_sha256)
