"""Render one shard of a dataset: the unit of work of every backend.

A shard is rendered into ``shards/NNNNN.partial/`` and renamed to
``shards/NNNNN/`` only when all of its files, ``meta.jsonl`` and
``SHA256SUMS`` are written, so no half-written file is ever visible under its
final name. A worker process keeps one PyBullet world and stager for all the
shards it renders.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from datagen.config import RandomizationConfig
from datagen.sampler import frame_seed, sample_scene
from kinematics import PinholeCamera, forward
from sim import CLASS_IDS, CLASS_NAMES, SceneConfig, World
from sim.stager import SceneStager

__all__ = [
    "DEPTH_SCALE_M",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "PNG_OPTIONS",
    "RenderJob",
    "ball_view",
    "finish_shard",
    "render_shard",
    "sha256_file",
    "shard_dir",
    "start_shard",
    "summarize_shard",
]

FORMAT_NAME = "armstrike-dataset"
FORMAT_VERSION = 1
DEPTH_SCALE_M = 1.0e-4
"""Depth PNGs are uint16 in units of 0.1 mm."""
PNG_OPTIONS = [cv2.IMWRITE_PNG_COMPRESSION, 1]
"""cv2.imwrite flags of every dataset PNG (fast compression; the bytes depend on them)."""


@dataclass(frozen=True)
class RenderJob:
    """Everything that decides a dataset's bytes (and nothing that does not)."""

    frames: int
    """Number of frames."""
    seed: int
    """Dataset seed; frame i uses ``frame_seed(seed, i)``."""
    resolution: int
    """Square image size, pixels."""
    shard_size: int = 256
    """Frames per shard."""
    depth: bool = False
    """Also write depth PNGs."""
    preset: str = "full"
    """Name of the randomisation preset the ranges came from."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """The randomisation ranges."""
    scene: SceneConfig = field(default_factory=SceneConfig)
    """The nominal scene."""
    bucket_xy_range_m: tuple[tuple[float, float], tuple[float, float]] | None = None
    """``((x0, x1), (y0, y1))``, metres: each frame draws its bucket centre uniformly from
    this box (the ``aim`` level's, :func:`sim.levels.bucket_range`) instead of jittering it
    by ``randomization.bucket_jitter_xy``. None (the paper level): the jitter. Left out of
    the manifest when None (:func:`datagen.render.job_config`), so that a paper dataset's
    bytes are those of the datasets rendered before this field."""

    @property
    def n_shards(self) -> int:
        """Number of shards."""
        return -(-self.frames // self.shard_size)

    def shard_range(self, shard: int) -> tuple[int, int]:
        """Frame indices ``[start, stop)`` of a shard."""
        start = shard * self.shard_size
        return start, min(start + self.shard_size, self.frames)


def shard_dir(root: Path, shard: int) -> Path:
    """Final folder of a shard."""
    return Path(root) / "shards" / f"{shard:05d}"


_WORKER: dict[str, Any] = {}


def _stager(job: RenderJob) -> SceneStager:
    key = json.dumps(dataclasses.asdict(job.scene), sort_keys=True) + repr(job.randomization)
    if _WORKER.get("key") != key:
        if "world" in _WORKER:
            _WORKER["world"].close()
        world = World(job.scene)
        _WORKER.update(
            key=key,
            world=world,
            stager=SceneStager(
                world, job.randomization.ball_radii,
                distractor_slots=max(job.randomization.max_distractors, 1),
            ),
        )
    return _WORKER["stager"]


def ball_view(frame, ball_xyz_world: np.ndarray, ball_radius_m: float) -> dict[str, Any]:
    """The ball as the frame sees it, the same way in frame and sequence datasets.

    Args:
        frame: a :class:`sim.Frame` (its ``K``, ``T_cam_world`` and class-id mask).
        ball_xyz_world: ``(3,)`` the ball's true centre, metres.
        ball_radius_m: its radius, metres.

    Returns:
        ``ball_uv_px`` (its centre projected, pixels), ``ball_radius_px`` (its radius at
        the centre's depth, pixels), ``ball_in_view`` (the centre projects inside the
        image), ``ball_pixels`` (ball-class pixels in the mask), ``ball_visible_fraction``
        (approximate: those pixels over the area of the projected disc, at most 1), and the
        mask's per-class pixel counts under ``class_pixels`` (a numpy array).
    """
    height, width = frame.mask.shape
    pinhole = PinholeCamera(frame.K, frame.T_cam_world, width, height)
    ball_xyz = np.asarray(ball_xyz_world, dtype=float)
    ball_uv = pinhole.project(ball_xyz)
    depth_c = float((frame.T_cam_world[:3, :3] @ ball_xyz + frame.T_cam_world[:3, 3])[2])
    radius_px = float(frame.K[0, 0] * ball_radius_m / max(depth_c, 1e-6))
    counts = np.bincount(frame.mask.ravel(), minlength=len(CLASS_NAMES))
    ball_px = int(counts[CLASS_IDS["ball"]])
    return {
        "ball_uv_px": ball_uv.tolist(),
        "ball_radius_px": radius_px,
        "ball_in_view": bool(0 <= ball_uv[0] <= width - 1 and 0 <= ball_uv[1] <= height - 1),
        "ball_pixels": ball_px,
        "ball_visible_fraction": float(min(1.0, ball_px / (np.pi * radius_px**2))),
        "class_pixels": counts,
    }


def _frame_meta(job: RenderJob, index: int, seed: int, sample, frame, record: dict) -> dict:
    cam = sample.camera
    pinhole = PinholeCamera(frame.K, frame.T_cam_world, cam.width, cam.height)
    view = ball_view(frame, np.asarray(sample.ball_xyz_world), sample.ball_radius)
    bucket_rim = np.asarray(sample.bucket_xyz_world) + [0.0, 0.0, job.scene.bucket.height / 2.0]
    return {
        "index": index,
        "seed": seed,
        "image_size": [cam.width, cam.height],
        "K": frame.K.tolist(),
        "T_cam_world": frame.T_cam_world.tolist(),
        "ball_xyz_world": np.asarray(sample.ball_xyz_world).tolist(),
        "ball_radius_m": sample.ball_radius,
        "ball_uv_px": view["ball_uv_px"],
        "ball_radius_px": view["ball_radius_px"],
        "ball_in_view": view["ball_in_view"],
        "ball_pixels": view["ball_pixels"],
        "ball_visible_fraction": view["ball_visible_fraction"],
        "bucket_xyz_world": list(sample.bucket_xyz_world),
        "bucket_rim_xyz_world": bucket_rim.tolist(),
        "bucket_uv_px": pinhole.project(bucket_rim).tolist(),
        "q_rad": list(sample.q_rad),
        "tip_xyz_world": forward(np.asarray(sample.q_rad), job.scene.arm).tip_xyz.tolist(),
        "class_pixels": view["class_pixels"].tolist(),
        "randomization": record,
    }


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def start_shard(root: str | Path, shard: int) -> tuple[Path, Path]:
    """A fresh ``shards/NNNNN.partial/`` to render shard ``shard`` into (an interrupted one's
    files removed); returns ``(final folder, partial folder)``."""
    final = shard_dir(Path(root), shard)
    partial = final.with_name(final.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    return final, partial


def render_shard(job: RenderJob, root: str | Path, shard: int, counter=None) -> dict:
    """Render shard ``shard`` of ``job`` under ``root``; returns its summary.

    Args:
        job: the dataset's bytes-deciding config.
        root: the dataset folder.
        shard: shard index.
        counter: optional shared ``multiprocessing.Value`` incremented per frame.
    """
    final, partial = start_shard(root, shard)
    stager = _stager(job)
    base_cam = dataclasses.replace(job.scene.camera, width=job.resolution, height=job.resolution)
    lines = []
    start, stop = job.shard_range(shard)
    for index in range(start, stop):
        seed = frame_seed(job.seed, index)
        sample, record = sample_scene(
            np.random.default_rng(seed), job.randomization, job.scene, base_cam, stager.sizes,
            bucket_xy_range=job.bucket_xy_range_m,
        )
        frame = stager.render(sample)
        meta = _frame_meta(job, index, seed, sample, frame, record)
        names = {"rgb": f"{index:06d}.rgb.png", "mask": f"{index:06d}.mask.png"}
        cv2.imwrite(str(partial / names["rgb"]), frame.rgb[..., ::-1], PNG_OPTIONS)
        cv2.imwrite(str(partial / names["mask"]), frame.mask, PNG_OPTIONS)
        if job.depth:
            names["depth"] = f"{index:06d}.depth.png"
            depth = np.clip(np.round(frame.depth_m / DEPTH_SCALE_M), 0, 65535).astype(np.uint16)
            cv2.imwrite(str(partial / names["depth"]), depth, PNG_OPTIONS)
        rel = final.relative_to(Path(root)).as_posix()
        lines.append(json.dumps({**meta, **{k: f"{rel}/{v}" for k, v in names.items()}}))
        if counter is not None:
            with counter.get_lock():
                counter.value += 1
    (partial / "meta.jsonl").write_text("\n".join(lines) + "\n")
    finish_shard(partial, final)
    return summarize_shard(root, shard, job)


def finish_shard(partial: Path, final: Path) -> None:
    """Write ``SHA256SUMS`` of every file in ``partial`` and rename it to ``final``."""
    sums = "".join(
        f"{sha256_file(p)}  {p.name}\n" for p in sorted(partial.iterdir()) if p.name != "SHA256SUMS"
    )
    (partial / "SHA256SUMS").write_text(sums)
    os.replace(partial, final)


def summarize_shard(root: str | Path, shard: int, job: RenderJob) -> dict:
    """Summary of a finished shard: frame range, hash of its SHA256SUMS, class pixels."""
    folder = shard_dir(Path(root), shard)
    class_pixels = np.zeros(len(CLASS_NAMES), dtype=np.int64)
    for line in (folder / "meta.jsonl").read_text().splitlines():
        class_pixels += np.asarray(json.loads(line)["class_pixels"], dtype=np.int64)
    start, stop = job.shard_range(shard)
    return {
        "index": shard,
        "frames": [start, stop],
        "path": folder.relative_to(Path(root)).as_posix(),
        "meta": f"{folder.relative_to(Path(root)).as_posix()}/meta.jsonl",
        "sha256sums": f"{folder.relative_to(Path(root)).as_posix()}/SHA256SUMS",
        "sha256": sha256_file(folder / "SHA256SUMS"),
        "class_pixels": class_pixels.tolist(),
    }
