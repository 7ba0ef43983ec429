"""Sequence datasets: strike episodes seen by the top-down camera at the control rate.

The same manifest-and-shards scheme as frame datasets (:func:`datagen.render.run_shards`):
``dataset.json`` first with ``"status": "incomplete"``, shards rendered into
``shards/NNNNN.partial/`` and renamed when complete with their ``SHA256SUMS``, bytes that
depend on the seed only (not on ``workers``), resuming after a kill, refusing to mix configs.
A shard holds whole episodes: ``EEEEEE_TTTT.rgb.png`` and ``EEEEEE_TTTT.mask.png`` per frame
(episode, frame index), ``meta.jsonl`` (one line per frame, episodes and frames in order) and
``episodes.jsonl`` (one line per episode). Episode ``e`` draws everything from
``default_rng(frame_seed(seed, e))`` (:func:`datagen.episode.draw_episode`).

Each frame line holds the frame's ground truth (ball, bucket, tip, joints, the episode's
camera ``K`` and ``T_cam_world``) and its phase (:class:`datagen.episode.Geometry` states the
rules). With ``exposure_s > 0`` the RGB is the mean of renders at the physics steps in the
``exposure_s`` seconds up to the frame's time (motion blur); the mask and the ground truth
are the frame's own.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from datagen.episode import (
    HIDDEN_FRACTION,
    OUTCOMES,
    PHASES,
    EpisodeEnd,
    EpisodeSetup,
    EpisodeWorld,
    Geometry,
    ball_scene,
    draw_episode,
    run_episode,
)
from datagen.render import job_config, run_shards
from datagen.sampler import frame_seed
from datagen.shard import PNG_OPTIONS, ball_view, finish_shard, sha256_file, shard_dir, start_shard
from datagen.strike import StrikeMix
from kinematics import PinholeCamera
from sim import CLASS_IDS, CLASS_NAMES, SceneConfig, World, render
from sim.levels import AIM_ROBOT, AIM_SCENE, AimScene, LevelScene
from sim.randomization import RandomizationConfig
from sim.robot import Robot, RobotConfig

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "SequenceJob", "SequenceResult", "dry_run", "fps",
           "render_sequence_shard", "render_sequences", "summarize_sequence_shard"]

FORMAT_NAME = "armstrike-sequences"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class SequenceJob:
    """Everything that decides a sequence dataset's bytes (and nothing that does not)."""

    episodes: int
    """Number of episodes."""
    seed: int
    """Dataset seed; episode e uses ``frame_seed(seed, e)``."""
    resolution: int
    """Square image size, pixels."""
    shard_size: int = 16
    """Episodes per shard."""
    preset: str = "full"
    """Name of the randomisation preset the ranges came from."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """The look ranges (drawn once per episode) and the ball radii."""
    level: str = "aim"
    """The level's name (:data:`sim.levels.LEVELS`)."""
    scene: SceneConfig = AIM_SCENE
    """The level's world (its ball radius is replaced by each episode's)."""
    level_scene: LevelScene = field(default_factory=AimScene)
    """What a reset draws: ball and bucket ranges."""
    robot: RobotConfig = AIM_ROBOT
    """The robot's action scale, workspace and servo interpolation."""
    solid_distractors: bool = True
    """Distractors collide (the ``aim`` level's do; they keep clear of the strike)."""
    strike: StrikeMix = field(default_factory=StrikeMix)
    """How the strikes are drawn."""
    exposure_s: float = 0.0
    """Motion blur: RGB averaged over this many seconds before each frame (0: none; at
    most one control step)."""
    max_after_contact_s: float = 4.0
    """An episode ends at the latest this long after the contact, seconds."""
    max_without_contact_s: float = 4.0
    """Or this long after the reset without a contact, seconds."""

    @property
    def n_shards(self) -> int:
        """Number of shards."""
        return -(-self.episodes // self.shard_size)

    def shard_range(self, shard: int) -> tuple[int, int]:
        """Episode indices ``[start, stop)`` of a shard."""
        start = shard * self.shard_size
        return start, min(start + self.shard_size, self.episodes)


@dataclass(frozen=True)
class SequenceResult:
    """What a sequence render did."""

    path: Path
    """The dataset folder."""
    episodes: int
    """Episodes in the dataset."""
    frames: int
    """Frames in the dataset."""
    rendered_episodes: int
    """Episodes rendered by this call (the rest were there already)."""
    rendered_frames: int
    """Frames rendered by this call."""
    seconds: float
    """Wall-clock seconds of this call's rendering."""
    outcomes: dict[str, int]
    """Episodes per outcome (:data:`datagen.episode.OUTCOMES`)."""

    @property
    def frames_per_second(self) -> float:
        """Frames rendered by this call per wall-clock second."""
        return self.rendered_frames / self.seconds if self.seconds > 0 else float("nan")


def fps(job: SequenceJob) -> float:
    """Frames per second: one frame per control step (60 with the default physics)."""
    return round(1.0 / job.scene.physics.control_dt_s, 9)


_WORKER: dict[str, Any] = {}


def _episode_world(job: SequenceJob) -> EpisodeWorld:
    key = json.dumps(dataclasses.asdict(job.scene), sort_keys=True) + repr((job.randomization, job.robot,
                                                                            job.solid_distractors))
    if _WORKER.get("key") != key:
        if "worlds" in _WORKER:
            _WORKER["worlds"].close()
        _WORKER.update(key=key, worlds=EpisodeWorld(job.scene, job.randomization, job.robot,
                                                    job.solid_distractors))
    return _WORKER["worlds"]


def _exposure_steps(job: SequenceJob) -> int:
    """Physics steps whose states are averaged into a frame's RGB (1: no blur)."""
    dt = job.scene.physics.time_step
    return max(1, min(job.scene.physics.substeps, int(np.ceil(job.exposure_s / dt - 1e-9))))


def _hidden(view: dict[str, Any], mask: np.ndarray) -> bool:
    """The ball is in view, less than half visible, and the arm covers most of the rest of its disc."""
    if not view["ball_in_view"] or view["ball_visible_fraction"] >= HIDDEN_FRACTION:
        return False
    (u, v), r = view["ball_uv_px"], view["ball_radius_px"]
    h, w = mask.shape
    v0, v1 = max(int(np.floor(v - r)), 0), min(int(np.ceil(v + r)) + 1, h)
    u0, u1 = max(int(np.floor(u - r)), 0), min(int(np.ceil(u + r)) + 1, w)
    yy, xx = np.mgrid[v0:v1, u0:u1]
    disc = (xx - u) ** 2 + (yy - v) ** 2 <= r * r
    patch = mask[v0:v1, u0:u1][disc]
    covered = int(np.count_nonzero(patch != CLASS_IDS["ball"]))
    return covered > 0 and int(np.count_nonzero(patch == CLASS_IDS["arm"])) * 2 >= covered


def _setup(job: SequenceJob, episode: int) -> tuple[int, EpisodeSetup, World, Robot]:
    """Episode ``episode``'s seed and draws, staged in this worker's world for its ball radius."""
    worlds = _episode_world(job)
    seed = frame_seed(job.seed, episode)
    base_cam = dataclasses.replace(job.scene.camera, width=job.resolution, height=job.resolution)
    setup = draw_episode(np.random.default_rng(seed), job.randomization, job.scene, job.level_scene,
                         job.strike, base_cam, worlds.sizes)
    world, robot = worlds.stage(setup, job.level_scene)
    return seed, setup, world, robot


def dry_run(job: SequenceJob, episode: int) -> tuple[dict[str, Any], EpisodeEnd]:
    """Episode ``episode``'s strike and its end, simulated without rendering (the same physics
    and draws as the render: rendering does not touch the state)."""
    _, setup, world, robot = _setup(job, episode)
    scene = ball_scene(job.scene, setup.ball_radius_m)
    geometry = Geometry(scene, np.asarray(setup.draw.bucket_centre_xyz, float), setup.ball_radius_m)
    end = run_episode(world, robot, setup, geometry, max_after_contact_s=job.max_after_contact_s,
                      max_without_contact_s=job.max_without_contact_s)
    return setup.strike.to_json(), end


def _episode(job: SequenceJob, episode: int, partial: Path, rel: str) -> tuple[list[str], dict[str, Any]]:
    """Render one episode into ``partial``; its frame lines and its episode line."""
    seed, setup, world, robot = _setup(job, episode)
    scene = ball_scene(job.scene, setup.ball_radius_m)
    bucket = np.asarray(setup.draw.bucket_centre_xyz, float)
    geometry = Geometry(scene, bucket, setup.ball_radius_m)
    rim = bucket + [0.0, 0.0, scene.bucket.height / 2.0]
    cam, light = setup.camera, setup.light
    bucket_uv = PinholeCamera(cam.K, cam.T_cam_world, cam.width, cam.height).project(rim).tolist()
    n, blur = scene.physics.substeps, _exposure_steps(job)
    acc: list[np.ndarray] = []
    lines: list[str] = []

    def on_substep(i: int) -> None:
        if blur > 1 and i >= n - blur and i < n - 1:  # the frame's own render comes in on_frame
            acc.append(render(world, cam, light).rgb.astype(np.float64))

    def on_frame(t: int) -> None:
        frame = render(world, cam, light)
        rgb = frame.rgb
        if acc:
            rgb = np.rint((np.sum(acc, axis=0) + rgb) / (len(acc) + 1)).astype(np.uint8)
            acc.clear()
        p, v = world.position("ball"), world.velocity("ball")
        view = ball_view(frame, p, setup.ball_radius_m)
        physical = geometry.phase(p, v)
        names = {"rgb": f"{episode:06d}_{t:04d}.rgb.png", "mask": f"{episode:06d}_{t:04d}.mask.png"}
        cv2.imwrite(str(partial / names["rgb"]), rgb[..., ::-1], PNG_OPTIONS)
        cv2.imwrite(str(partial / names["mask"]), frame.mask, PNG_OPTIONS)
        meta = {
            "episode": episode,
            "t": t,
            "time_s": t * scene.physics.control_dt_s,
            "image_size": [cam.width, cam.height],
            "K": frame.K.tolist(),
            "T_cam_world": frame.T_cam_world.tolist(),
            "ball_xyz_world": p.tolist(),
            "ball_velocity_xyz_world": v.tolist(),
            "ball_radius_m": setup.ball_radius_m,
            "ball_uv_px": view["ball_uv_px"],
            "ball_radius_px": view["ball_radius_px"],
            "ball_in_view": view["ball_in_view"],
            "ball_pixels": view["ball_pixels"],
            "ball_visible_fraction": view["ball_visible_fraction"],
            "phase": "hidden" if _hidden(view, frame.mask) else physical,
            "phase_physical": physical,
            "bucket_xyz_world": bucket.tolist(),
            "bucket_rim_xyz_world": rim.tolist(),
            "bucket_uv_px": bucket_uv,
            "tip_xyz_world": robot.tip_xyz().tolist(),
            "q_rad": world.joint_angles().tolist(),
            "class_pixels": view["class_pixels"].tolist(),
            **{k: f"{rel}/{name}" for k, name in names.items()},
        }
        lines.append(json.dumps(meta))

    end = run_episode(world, robot, setup, geometry, on_frame, on_substep,
                      max_after_contact_s=job.max_after_contact_s, max_without_contact_s=job.max_without_contact_s)
    t = scene.table
    record = {
        "episode": episode,
        "seed": seed,
        "frames": end.frames,
        "outcome": end.outcome,
        "end": end.reason,
        "contact_t": end.contact_t,
        "strike": setup.strike.to_json(),
        "ball_start_xyz_world": np.asarray(setup.draw.ball_xyz, float).tolist(),
        "ball_final_xyz_world": end.ball_final_xyz.tolist(),
        "table": {"top_z": t.top_z, "x_min": t.x_min, "x_max": t.x_max, "y_min": -t.half_width,
                  "y_max": t.half_width},
        "bucket": {"centre_xyz": bucket.tolist(), "rim_z": geometry.rim_z,
                   "inner_half_extent": scene.bucket.inner_half_extent},
        "ball_radius_m": setup.ball_radius_m,
        "randomization": setup.record(),
    }
    return lines, record


def render_sequence_shard(job: SequenceJob, root: str | Path, shard: int, counter=None) -> dict:
    """Render shard ``shard`` of ``job`` under ``root``; returns its summary.

    Args:
        job: the dataset's bytes-deciding config.
        root: the dataset folder.
        shard: shard index.
        counter: optional shared ``multiprocessing.Value`` incremented per episode.
    """
    final, partial = start_shard(root, shard)
    rel = final.relative_to(Path(root)).as_posix()
    lines, episodes = [], []
    for episode in range(*job.shard_range(shard)):
        frame_lines, record = _episode(job, episode, partial, rel)
        lines += frame_lines
        episodes.append(json.dumps(record))
        if counter is not None:
            with counter.get_lock():
                counter.value += 1
    (partial / "meta.jsonl").write_text("\n".join(lines) + "\n")
    (partial / "episodes.jsonl").write_text("\n".join(episodes) + "\n")
    finish_shard(partial, final)
    return summarize_sequence_shard(Path(root), shard, job)


def summarize_sequence_shard(root: Path, shard: int, job: SequenceJob) -> dict:
    """Summary of a finished shard: episode range, files, hash of its SHA256SUMS, frames,
    class pixels and outcomes."""
    folder = shard_dir(Path(root), shard)
    rel = folder.relative_to(Path(root)).as_posix()
    class_pixels = np.zeros(len(CLASS_NAMES), dtype=np.int64)
    frames = 0
    for line in (folder / "meta.jsonl").read_text().splitlines():
        class_pixels += np.asarray(json.loads(line)["class_pixels"], dtype=np.int64)
        frames += 1
    outcomes = dict.fromkeys(OUTCOMES, 0)
    for line in (folder / "episodes.jsonl").read_text().splitlines():
        outcomes[json.loads(line)["outcome"]] += 1
    start, stop = job.shard_range(shard)
    return {
        "index": shard,
        "episodes": [start, stop],
        "path": rel,
        "meta": f"{rel}/meta.jsonl",
        "episodes_meta": f"{rel}/episodes.jsonl",
        "sha256sums": f"{rel}/SHA256SUMS",
        "sha256": sha256_file(folder / "SHA256SUMS"),
        "frames": frames,
        "class_pixels": class_pixels.tolist(),
        "outcomes": outcomes,
    }


def _manifest(job: SequenceJob, shards: list[dict] | None) -> dict[str, Any]:
    done = shards is not None
    doc: dict[str, Any] = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "status": "complete" if done else "incomplete",
        "seed": job.seed,
        "episodes": job.episodes,
        "frames": sum(s["frames"] for s in shards) if done else None,
        "fps": fps(job),
        "resolution": job.resolution,
        "config": job_config(job),
        "classes": [{"id": i, "name": n} for i, n in enumerate(CLASS_NAMES)],
        "phases": list(PHASES),
        "outcomes": {k: sum(s["outcomes"][k] for s in shards) for k in OUTCOMES} if done else None,
        "shards": shards or [],
    }
    if done:
        pixels = np.sum([s["class_pixels"] for s in shards], axis=0)
        doc["class_pixels"] = pixels.tolist()
    return doc


def render_sequences(job: SequenceJob, out: Path, workers: int = 2, backend: str = "local",
                     ray_address: str | None = None, overwrite: bool = False,
                     progress: Any = None) -> SequenceResult:
    """Render (or finish) the sequence dataset ``job`` into ``out``.

    Args:
        job: what to render.
        out: the dataset folder.
        workers: local worker processes (``backend="local"``).
        backend: ``"local"`` or ``"ray"``.
        ray_address: Ray cluster address; None starts a local Ray.
        overwrite: replace a dataset made with another config.
        progress: called as ``progress(done_episodes, total_episodes)`` as episodes finish.

    Returns:
        A :class:`SequenceResult`. Raises :class:`armstrike.UserError` for bad input.
    """
    doc, rendered, seconds, fresh = run_shards(job, out, render_sequence_shard, _manifest,
                                               summarize_sequence_shard, job.episodes, workers, backend,
                                               ray_address, overwrite, progress)
    return SequenceResult(out, job.episodes, doc["frames"], rendered, sum(s["frames"] for s in fresh), seconds,
                          doc["outcomes"])
