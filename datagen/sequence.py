"""Sequence datasets: strike episodes seen by the top-down camera at the control rate.

The same manifest-and-shards skeleton as frame datasets (:mod:`datagen.shard`,
:func:`datagen.render.run_shards`): ``dataset.json`` first with ``"status": "incomplete"``,
shards rendered into ``shards/NNNNN.partial/`` and renamed when complete with their
``SHA256SUMS``, bytes that depend on the seed only (not on ``workers``), resuming after a
kill, refusing to mix configs; this module says what a sequence dataset does its own way
(:data:`SEQUENCES`). A shard holds whole episodes: ``EEEEEE_TTTT.rgb.png`` and
``EEEEEE_TTTT.mask.png`` per frame (episode, frame index), ``meta.jsonl`` (one line per
frame, episodes and frames in order) and ``episodes.jsonl`` (one line per episode). Episode ``e`` draws everything from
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
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Unpack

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
from datagen.frames import ball_view
from datagen.render import RunOptions, RunResult, run_shards
from datagen.sampler import frame_seed
from datagen.shard import DatasetKind, ItemLines, ShardedJob, ShardFiles, worker_resource
from datagen.strike import StrikeMix
from kinematics import PinholeCamera
from sim import CLASS_IDS, SceneConfig, WindowRenderer, World, class_names_of
from sim.levels import AIM_ROBOT, AIM_SCENE, AimScene, LevelScene
from sim.robot import Robot, RobotConfig

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "SEQUENCES", "SequenceJob", "SequenceResult", "dry_run", "fps",
           "render_sequences"]

FORMAT_NAME = "armstrike-sequences"
FORMAT_VERSION = 1


@dataclass(frozen=True, kw_only=True)
class SequenceJob(ShardedJob):
    """Everything that decides a sequence dataset's bytes (and nothing that does not); the
    fields every job has are :class:`datagen.shard.ShardedJob`'s."""

    UNIT: ClassVar[str] = "episodes"
    episodes: int
    """Number of episodes."""
    shard_size: int = 16
    """Episodes per shard."""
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


@dataclass(frozen=True, kw_only=True)
class SequenceResult(RunResult):
    """What a sequence render did."""

    episodes: int
    """Episodes in the dataset."""
    rendered_episodes: int
    """Episodes rendered by this call (the rest were there already)."""
    outcomes: dict[str, int]
    """Episodes per outcome (:data:`datagen.episode.OUTCOMES`)."""


def fps(job: SequenceJob) -> float:
    """Frames per second: one frame per control step (60 with the default physics)."""
    return round(1.0 / job.scene.physics.control_dt_s, 9)


def _episode_world(job: SequenceJob) -> EpisodeWorld:
    """This worker's worlds for ``job``'s level, looks and robot."""

    def build() -> EpisodeWorld:
        return EpisodeWorld(job.scene, job.randomization, job.robot, job.solid_distractors)

    key = json.dumps(dataclasses.asdict(job.scene), sort_keys=True) + repr((job.randomization, job.robot,
                                                                            job.solid_distractors))
    return worker_resource("sequences", key, build)


_RENDERERS: weakref.WeakKeyDictionary[World, WindowRenderer] = weakref.WeakKeyDictionary()
"""Each worker world's compositor: camera and light are fixed through an episode, so the static
bodies are drawn once an episode and only the ball and the arm each frame, the bytes
TinyRenderer's (``tests/datagen/test_sequences.py``)."""


def _renderer(world: World) -> WindowRenderer:
    """``world``'s compositor, made once."""
    if world not in _RENDERERS:
        _RENDERERS[world] = WindowRenderer(world)
    return _RENDERERS[world]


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


def _episode(job: SequenceJob, episode: int, files: ShardFiles) -> ItemLines:
    """Render episode ``episode`` into ``files``; its frames' ``meta.jsonl`` lines and its
    ``episodes.jsonl`` line."""
    seed, setup, world, robot = _setup(job, episode)
    scene = ball_scene(job.scene, setup.ball_radius_m)
    bucket = np.asarray(setup.draw.bucket_centre_xyz, float)
    geometry = Geometry(scene, bucket, setup.ball_radius_m)
    rim = bucket + [0.0, 0.0, scene.bucket.height / 2.0]
    cam, light = setup.camera, setup.light
    bucket_uv = PinholeCamera(cam.K, cam.T_cam_world, cam.width, cam.height).project(rim).tolist()
    n, blur = scene.physics.substeps, _exposure_steps(job)
    acc: list[np.ndarray] = []
    lines: list[dict[str, Any]] = []
    render = _renderer(world).render

    def on_substep(i: int) -> None:
        if blur > 1 and i >= n - blur and i < n - 1:  # the frame's own render comes in on_frame
            acc.append(render(cam, light).rgb.astype(np.float64))

    def on_frame(t: int) -> None:
        frame = render(cam, light)
        rgb = frame.rgb
        if acc:
            rgb = np.rint((np.sum(acc, axis=0) + rgb) / (len(acc) + 1)).astype(np.uint8)
            acc.clear()
        p, v = world.position("ball"), world.velocity("ball")
        view = ball_view(frame, p, setup.ball_radius_m, len(class_names_of(job.scene)))
        physical = geometry.phase(p, v)
        paths = files.write_images(f"{episode:06d}_{t:04d}", rgb, frame.mask)
        lines.append({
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
            **paths,
        })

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
    return {"meta": lines, "episodes_meta": [record]}


def _summary_fields(folder: Path, meta: list[dict]) -> dict[str, Any]:
    """A sequence shard's frame count and outcomes."""
    outcomes = dict.fromkeys(OUTCOMES, 0)
    for line in (folder / "episodes.jsonl").read_text().splitlines():
        outcomes[json.loads(line)["outcome"]] += 1
    return {"frames": len(meta), "outcomes": outcomes}


def _manifest_fields(job: SequenceJob, shards: list[dict] | None) -> dict[str, Any]:
    """The frame rate, phases and, once complete, the frame count and outcomes."""
    done = shards is not None
    return {
        "frames": sum(s["frames"] for s in shards) if done else None,
        "fps": fps(job),
        "phases": list(PHASES),
        "outcomes": {k: sum(s["outcomes"][k] for s in shards) for k in OUTCOMES} if done else None,
    }


SEQUENCES = DatasetKind(
    format_name=FORMAT_NAME,
    format_version=FORMAT_VERSION,
    tables=(("meta", "meta.jsonl"), ("episodes_meta", "episodes.jsonl")),
    render_item=_episode,
    summary=_summary_fields,
    manifest=_manifest_fields,
)
"""A sequence dataset: whole episodes per shard, a ``meta.jsonl`` line per frame and an
``episodes.jsonl`` line per episode."""


def render_sequences(job: SequenceJob, out: Path, **options: Unpack[RunOptions]) -> SequenceResult:
    """Render (or finish) the sequence dataset ``job`` into ``out`` (:func:`datagen.render.run_shards`,
    ``options`` as :class:`datagen.render.RunOptions`, ``progress`` in episodes); raises
    :class:`armstrike.UserError` for bad input."""
    run = run_shards(SEQUENCES, job, out, **options)
    return SequenceResult(path=out, frames=run.manifest["frames"],
                          rendered_frames=sum(s["frames"] for s in run.fresh), seconds=run.seconds,
                          episodes=job.episodes, rendered_episodes=run.rendered, outcomes=run.manifest["outcomes"])
