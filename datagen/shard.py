"""One shard of a dataset, of frames or of sequences alike: the unit of work of every backend.

A shard is rendered into ``shards/NNNNN.partial/`` (an interrupted one's files removed
first) and renamed to ``shards/NNNNN/`` only when its PNGs, its JSON-lines tables and
``SHA256SUMS`` are all written, so no half-written file is ever visible under its final name.
A write that fails (a full disk) raises, naming its file, and its partial folder goes.
:func:`render_shard` is that skeleton, once; a :class:`DatasetKind` says what differs
between frame datasets (:mod:`datagen.frames`) and sequence datasets
(:mod:`datagen.sequence`): what an item (a frame, an episode) renders and what metadata
it writes. A worker process keeps one PyBullet world (:func:`worker_resource`) for all the
shards it renders.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import cv2
import numpy as np

from armstrike import UserError, file_sha256, inside
from sim import class_names_of
from sim.randomization import RandomizationConfig

__all__ = [
    "DEPTH_SCALE_M",
    "PNG_OPTIONS",
    "DatasetKind",
    "ItemLines",
    "ShardFiles",
    "ShardedJob",
    "read_sums",
    "release_worker_resources",
    "render_shard",
    "sha256_file",
    "shard_dir",
    "summarize_shard",
    "verify_shard",
    "worker_resource",
]

DEPTH_SCALE_M = 1.0e-4
"""Depth PNGs are uint16 in units of 0.1 mm."""
PNG_OPTIONS = [cv2.IMWRITE_PNG_COMPRESSION, 1]
"""cv2.imencode flags of every dataset PNG (fast compression; the bytes depend on them)."""
SUMS_NAME = "SHA256SUMS"
"""A finished shard's list of its files' hashes, one ``<sha256>  <name>`` line each."""

ItemLines = dict[str, list[dict[str, Any]]]
"""What one rendered item adds to its shard: table key (:attr:`DatasetKind.tables`) -> its
lines, JSON objects in order."""

T = TypeVar("T")


@dataclass(frozen=True, kw_only=True)
class ShardedJob:
    """What every job has: the fields of a dataset's bytes that frames and sequences share.

    A job (:class:`datagen.frames.RenderJob`, :class:`datagen.sequence.SequenceJob`) decides
    a dataset's bytes and nothing else; it holds :attr:`n_items` items (frames, episodes)
    cut into shards of ``shard_size``.
    """

    UNIT: ClassVar[str]
    """What the items are, ``"frames"`` or ``"episodes"``: the subclass's field that counts
    them, and the key of the manifest's count and of each shard summary's ``[start, stop)``."""

    seed: int
    """Dataset seed; item i (a frame, an episode) draws everything from ``frame_seed(seed, i)``."""
    resolution: int
    """Square image size, pixels."""
    shard_size: int
    """Items per shard (the unit of work and of resuming)."""
    preset: str = "full"
    """Name of the randomisation preset the ranges came from."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """The randomisation ranges (a frame's looks, or an episode's, drawn once) and the ball radii."""

    @property
    def n_items(self) -> int:
        """Number of items (frames or episodes) of the dataset."""
        return getattr(self, self.UNIT)

    @property
    def n_shards(self) -> int:
        """Number of shards."""
        return -(-self.n_items // self.shard_size)

    def shard_range(self, shard: int) -> tuple[int, int]:
        """Item indices ``[start, stop)`` of a shard."""
        start = shard * self.shard_size
        return start, min(start + self.shard_size, self.n_items)


def _write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path``; a failed write (a full disk) raises its ``OSError`` naming ``path``."""
    try:
        path.write_bytes(data)
    except OSError as exc:
        exc.filename = str(path)
        raise


def shard_dir(root: str | Path, shard: int) -> Path:
    """Final folder of a shard."""
    return Path(root) / "shards" / f"{shard:05d}"


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file's bytes (:func:`armstrike.file_sha256`)."""
    return file_sha256(path)


def read_sums(path: Path) -> list[tuple[str, Path]]:
    """The ``(hex digest, file)`` pairs of a ``SHA256SUMS`` file, each file inside its folder.

    Raises:
        UserError: the file is missing or unreadable, a line is not ``<64 hex digits>  <name>``,
            or a name leads outside the folder (:func:`armstrike.inside`); the message names
            the file and the line.
    """
    try:
        text = path.read_text()
    except FileNotFoundError as exc:
        raise UserError(f"{path}: missing") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: unreadable ({exc})") from exc
    pairs = []
    for n, line in enumerate(text.splitlines(), 1):
        digest, sep, name = line.partition("  ")
        if not sep or len(digest) != 64 or digest.strip("0123456789abcdef"):
            raise UserError(f"{path}:{n}: not a '<sha256>  <file name>' line")
        pairs.append((digest, inside(path.parent, name, f"{path}:{n}")))
    return pairs


def verify_shard(folder: Path, tables: Iterable[str]) -> str | None:
    """Why a finished shard folder cannot be trusted, or None if it can.

    It can when its ``SHA256SUMS`` parses (:func:`read_sums`), lists exactly the folder's
    other files, among them every table in ``tables`` (``meta.jsonl``, ...), and every
    file's bytes match their hash: what :meth:`ShardFiles.finish` wrote, untouched.
    """
    try:
        sums = read_sums(folder / SUMS_NAME)
    except UserError as exc:
        return str(exc)
    listed = {p.name for _, p in sums}
    present = {p.name for p in folder.iterdir() if p.name != SUMS_NAME}
    if listed != present:
        odd = sorted(listed ^ present)
        return f"{folder}: {len(odd)} files differ from its {SUMS_NAME} (e.g. {odd[0]})"
    missing = sorted(set(tables) - listed)
    if missing:
        return f"{folder}: no {missing[0]}"
    for digest, path in sums:
        if sha256_file(path) != digest:
            return f"{path}: hash differs from {SUMS_NAME}"
    return None


class ShardFiles:
    """A fresh ``shards/NNNNN.partial/`` that one shard's items write their PNGs into.

    Args:
        root: the dataset folder.
        shard: the shard's index.
    """

    def __init__(self, root: str | Path, shard: int) -> None:
        self.final = shard_dir(root, shard)
        self.partial = self.final.with_name(self.final.name + ".partial")
        self.rel = self.final.relative_to(Path(root)).as_posix()
        """The final folder relative to the dataset folder, as every stored path names it."""
        shutil.rmtree(self.partial, ignore_errors=True)
        self.partial.mkdir(parents=True)

    def write_images(self, stem: str, rgb: np.ndarray, mask: np.ndarray,
                     depth_m: np.ndarray | None = None) -> dict[str, str]:
        """Write ``STEM.rgb.png``, ``STEM.mask.png`` and, given ``depth_m``, ``STEM.depth.png``.

        Args:
            stem: the item's file stem (``000042``, ``000003_0017``).
            rgb: ``(H, W, 3)`` uint8 RGB.
            mask: ``(H, W)`` uint8 class ids.
            depth_m: ``(H, W)`` depth along the optical axis, metres, stored as uint16 in
                units of :data:`DEPTH_SCALE_M`; None writes no depth PNG.

        Returns:
            ``{"rgb": path, "mask": path}`` (and ``"depth"``): the files' paths relative to
            the dataset folder, under the shard's final name.
        """
        images = {"rgb": rgb[..., ::-1], "mask": mask}
        if depth_m is not None:
            images["depth"] = np.clip(np.round(depth_m / DEPTH_SCALE_M), 0, 65535).astype(np.uint16)
        paths = {}
        for key, image in images.items():
            name = f"{stem}.{key}.png"
            ok, png = cv2.imencode(".png", image, PNG_OPTIONS)  # cv2.imwrite's bytes; its failure a False
            if not ok:
                raise ValueError(f"{self.partial / name}: OpenCV cannot encode a {image.dtype} {image.shape} PNG")
            _write(self.partial / name, png.tobytes())
            paths[key] = f"{self.rel}/{name}"
        return paths

    def finish(self, tables: dict[str, list[str]]) -> None:
        """Write the tables (file name -> JSON lines), ``SHA256SUMS`` of every file, and
        rename the partial folder to the final one."""
        for name, lines in tables.items():
            _write(self.partial / name, ("\n".join(lines) + "\n").encode())
        sums = "".join(
            f"{sha256_file(p)}  {p.name}\n" for p in sorted(self.partial.iterdir()) if p.name != SUMS_NAME
        )
        _write(self.partial / SUMS_NAME, sums.encode())
        os.replace(self.partial, self.final)


@dataclass(frozen=True)
class DatasetKind:
    """What a kind of dataset (frames, sequences) does its own way; the skeleton does the rest.

    Its functions are module-level, so that worker processes and Ray pickle them by name.
    """

    format_name: str
    """The manifest's ``format``."""
    format_version: int
    """The manifest's ``format_version``."""
    tables: tuple[tuple[str, str], ...]
    """A shard's JSON-lines tables as ``(summary key, file name)``; the first is
    ``("meta", "meta.jsonl")``, a line per image pair with its ``class_pixels``."""
    render_item: Callable[[Any, int, ShardFiles], ItemLines]
    """``render_item(job, item, files)``: render item ``item`` of ``job`` into ``files``."""
    summary: Callable[[Path, list[dict[str, Any]]], dict[str, Any]]
    """``summary(folder, meta_lines)``: a finished shard's summary fields of this kind."""
    manifest: Callable[[Any, list[dict[str, Any]] | None], dict[str, Any]]
    """``manifest(job, shard summaries or None while incomplete)``: the manifest fields of this
    kind (:func:`datagen.render.manifest` writes the shared ones)."""


def render_shard(kind: DatasetKind, job: ShardedJob, root: str | Path, shard: int, counter: Any = None) -> dict:
    """Render shard ``shard`` of ``job`` under ``root``; returns its summary.

    Args:
        kind: what the items render and write.
        job: the dataset's bytes-deciding config.
        root: the dataset folder.
        shard: shard index.
        counter: optional shared ``multiprocessing.Value`` incremented per item.
    """
    release_worker_resources()  # a shard's bytes are its own, whatever the process rendered before
    files = ShardFiles(root, shard)
    lines: dict[str, list[str]] = {key: [] for key, _ in kind.tables}
    try:
        for item in range(*job.shard_range(shard)):
            for key, rows in kind.render_item(job, item, files).items():
                lines[key] += (json.dumps(row) for row in rows)
            if counter is not None:
                with counter.get_lock():
                    counter.value += 1
        files.finish({name: lines[key] for key, name in kind.tables})
    except OSError:  # a full disk: give back what the shard took (a resume renders it again)
        shutil.rmtree(files.partial, ignore_errors=True)
        raise
    return summarize_shard(kind, job, root, shard)


def summarize_shard(kind: DatasetKind, job: ShardedJob, root: str | Path, shard: int) -> dict:
    """Summary of a finished shard: item range, files, hash of its SHA256SUMS, class pixels,
    and the fields of ``kind``."""
    folder = shard_dir(root, shard)
    rel = folder.relative_to(Path(root)).as_posix()
    meta = [json.loads(line) for line in (folder / kind.tables[0][1]).read_text().splitlines()]
    class_pixels = np.zeros(len(class_names_of(getattr(job, "scene", None))), dtype=np.int64)
    for line in meta:
        class_pixels += np.asarray(line["class_pixels"], dtype=np.int64)
    return {
        "index": shard,
        job.UNIT: list(job.shard_range(shard)),
        "path": rel,
        **{key: f"{rel}/{name}" for key, name in kind.tables},
        "sha256sums": f"{rel}/{SUMS_NAME}",
        "sha256": sha256_file(folder / SUMS_NAME),
        "class_pixels": class_pixels.tolist(),
        **kind.summary(folder, meta),
    }


_WORKER: dict[str, tuple[str, Any, Callable[[Any], None]]] = {}


def release_worker_resources() -> None:
    """Close and forget this process's resources (:func:`worker_resource`).

    :func:`render_shard` starts each shard with fresh worlds: PyBullet's TinyRenderer normalises
    a shape's stored normals in place each time it draws it, so a world's pixels depend (by one
    level, in about one frame in 1,500) on how often it drew before, and a shard rendered in a
    worker that rendered others would differ from the same shard rendered alone. A world costs
    tens of milliseconds, against seconds for a shard.
    """
    for _key, resource, close in _WORKER.values():
        close(resource)
    _WORKER.clear()


def worker_resource(slot: str, key: str, build: Callable[[], T],
                    close: Callable[[T], None] = lambda resource: resource.close()) -> T:
    """This process's resource of ``slot`` (a PyBullet world and what stages it), kept for the
    shard being rendered (:func:`release_worker_resources`), and built again when ``key`` changes.

    Args:
        slot: the resource's name (one per dataset kind).
        key: the config the resource depends on, as a string.
        build: makes the resource.
        close: releases a resource that ``key`` no longer matches.
    """
    held = _WORKER.get(slot)
    if held is None or held[0] != key:
        if held is not None:
            held[2](held[1])
        _WORKER[slot] = (key, build(), close)
    return _WORKER[slot][1]
