"""Frame datasets: independent randomised top-down frames, each with its ground truth.

The manifest-and-shards skeleton is :mod:`datagen.shard` and :mod:`datagen.render`; this
module says what a frame dataset does its own way (:data:`FRAMES`): frame ``i`` draws its
scene and looks from ``default_rng(frame_seed(seed, i))`` (:func:`datagen.sampler.sample_scene`)
and writes ``NNNNNN.rgb.png``, ``NNNNNN.mask.png`` (and ``NNNNNN.depth.png``) and one
``meta.jsonl`` line of ground truth.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Unpack

import numpy as np

from datagen.render import RunOptions, RunResult, run_shards
from datagen.sampler import frame_seed, sample_scene
from datagen.shard import (
    DEPTH_SCALE_M,
    DatasetKind,
    ItemLines,
    ShardedJob,
    ShardFiles,
    worker_resource,
)
from kinematics import PinholeCamera, forward
from sim import CLASS_IDS, SceneConfig, World, class_names_of
from sim.stager import SceneStager

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "FRAMES", "RenderJob", "RenderResult", "ball_view", "render_dataset"]

FORMAT_NAME = "armstrike-dataset"
FORMAT_VERSION = 1


@dataclass(frozen=True, kw_only=True)
class RenderJob(ShardedJob):
    """Everything that decides a frame dataset's bytes (and nothing that does not); the
    fields every job has are :class:`datagen.shard.ShardedJob`'s."""

    UNIT: ClassVar[str] = "frames"
    frames: int
    """Number of frames."""
    shard_size: int = 256
    """Frames per shard."""
    depth: bool = False
    """Also write depth PNGs."""
    scene: SceneConfig = field(default_factory=SceneConfig)
    """The nominal scene."""
    bucket_xy_range_m: tuple[tuple[float, float], tuple[float, float]] | None = None
    """``((x0, x1), (y0, y1))``, metres: each frame draws its bucket centre uniformly from
    this box (the ``aim`` level's, :func:`sim.levels.bucket_range`) instead of jittering it
    by ``randomization.bucket_jitter_xy``. None (the paper level): the jitter. Left out of
    the manifest when None (:func:`datagen.render.job_config`), so that a paper dataset's
    bytes are those of the datasets rendered before this field."""


@dataclass(frozen=True, kw_only=True)
class RenderResult(RunResult):
    """What a frame render did."""

    class_fraction: dict[str, float]
    """Each class's share of the dataset's pixels."""


def _stager(job: RenderJob) -> SceneStager:
    """This worker's world and stager for ``job``'s scene and looks."""

    def build() -> SceneStager:
        return SceneStager(World(job.scene), job.randomization.ball_radii,
                           distractor_slots=max(job.randomization.max_distractors, 1))

    last = _KEY[0]
    if last is None or last[0] is not job:  # worked out once a job (about 1 ms a frame otherwise)
        _KEY[0] = (job, json.dumps(dataclasses.asdict(job.scene), sort_keys=True) + repr(job.randomization))
    return worker_resource("frames", _KEY[0][1], build, close=lambda stager: stager.world.close())


_KEY: list[tuple[RenderJob, str] | None] = [None]
"""This worker's last job and its resource key (the job is kept, so its identity stays valid)."""


def ball_view(frame, ball_xyz_world: np.ndarray, ball_radius_m: float, n_classes: int) -> dict[str, Any]:
    """The ball as the frame sees it, the same way in frame and sequence datasets.

    Args:
        frame: a :class:`sim.Frame` (its ``K``, ``T_cam_world`` and class-id mask).
        ball_xyz_world: ``(3,)`` the ball's true centre, metres.
        ball_radius_m: its radius, metres.
        n_classes: the dataset's class count (:func:`sim.class_names_of` its world).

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
    counts = np.bincount(frame.mask.ravel(), minlength=n_classes)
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
    view = ball_view(frame, np.asarray(sample.ball_xyz_world), sample.ball_radius, len(class_names_of(job.scene)))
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


def _render_frame(job: RenderJob, index: int, files: ShardFiles) -> ItemLines:
    """Draw and render frame ``index`` into ``files``; its ``meta.jsonl`` line."""
    stager = _stager(job)
    base_cam = dataclasses.replace(job.scene.camera, width=job.resolution, height=job.resolution)
    seed = frame_seed(job.seed, index)
    sample, record = sample_scene(
        np.random.default_rng(seed), job.randomization, job.scene, base_cam, stager.sizes,
        bucket_xy_range=job.bucket_xy_range_m,
    )
    frame = stager.render(sample)
    meta = _frame_meta(job, index, seed, sample, frame, record)
    paths = files.write_images(f"{index:06d}", frame.rgb, frame.mask, frame.depth_m if job.depth else None)
    return {"meta": [{**meta, **paths}]}


def _summary_fields(folder: Path, meta: list[dict]) -> dict[str, Any]:
    """A frame shard's summary has only the fields every shard's has."""
    return {}


def _manifest_fields(job: RenderJob, shards: list[dict] | None) -> dict[str, Any]:
    """The depth PNGs' unit and, once complete, the pixel fraction of each class."""
    doc: dict[str, Any] = {"depth_scale_m": DEPTH_SCALE_M if job.depth else None}
    if shards is not None:
        pixels = np.sum([s["class_pixels"] for s in shards], axis=0)
        doc["class_fraction"] = {n: float(p / pixels.sum()) for n, p in zip(class_names_of(job.scene), pixels, strict=True)}
    return doc


FRAMES = DatasetKind(
    format_name=FORMAT_NAME,
    format_version=FORMAT_VERSION,
    tables=(("meta", "meta.jsonl"),),
    render_item=_render_frame,
    summary=_summary_fields,
    manifest=_manifest_fields,
)
"""A frame dataset: one RGB, mask (and depth) PNG and one ``meta.jsonl`` line per frame."""


def render_dataset(job: RenderJob, out: Path, **options: Unpack[RunOptions]) -> RenderResult:
    """Render (or finish) the frame dataset ``job`` into ``out`` (:func:`datagen.render.run_shards`,
    ``options`` as :class:`datagen.render.RunOptions`, ``progress`` in frames); raises
    :class:`armstrike.UserError` for bad input."""
    run = run_shards(FRAMES, job, out, **options)
    return RenderResult(path=out, frames=job.frames, rendered_frames=run.rendered, seconds=run.seconds,
                        class_fraction=run.manifest["class_fraction"])
