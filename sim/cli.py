"""``python -m sim``: render one scene and picture the arm (the foundation's demo); benchmark the renderers."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from armstrike import (
    UserError,
    atomic_path,
    atomic_write,
    check_at_least,
    check_choice,
    check_finite,
    check_range,
    machine_line,
    progress,
    pyplot,
    run_cli,
    write_json,
)
from kinematics import forward, inverse
from sim.bench_render import bench_windows, markdown_table
from sim.camera import render
from sim.config import SceneConfig
from sim.levels import LEVELS
from sim.randomization import PRESETS
from sim.viz import colorize_mask, draw_arm, side_view
from sim.world import World

__all__ = ["BenchRenderArgs", "SnapshotArgs", "bench_render", "main", "snapshot"]


@dataclass(frozen=True)
class SnapshotArgs:
    """Render the default scene with the bat poised behind the ball."""

    out: Path = Path("runs/demo")
    """Folder to write frame.png, mask.png, arm.png and snapshot.json into."""
    resolution: int = 128
    """Top-down image size, pixels (square), 32 to 1024."""
    tip_xyz: tuple[float, float, float] = (0.72, 0.0, 0.0)
    """Where to put the bat tip, world, metres (phi = 0)."""

    def __post_init__(self) -> None:
        check_range("--resolution", self.resolution, 32, 1024)
        for axis, value in zip("xyz", self.tip_xyz, strict=True):
            check_finite(f"--tip-xyz {axis}", value)


def _write_png(path: Path, image: np.ndarray) -> None:
    import imageio.v3 as iio

    with atomic_path(path) as tmp:
        iio.imwrite(tmp, image, extension=".png")


def snapshot(args: SnapshotArgs) -> int:
    """Write the top-down frame, its class mask and pictures of the arm to ``args.out``."""
    plt = pyplot()

    scene = SceneConfig()
    cam = replace(scene.camera, width=args.resolution, height=args.resolution)
    ik = inverse(np.asarray(args.tip_xyz, dtype=float), arm=scene.arm)
    if not bool(ik.reachable):
        raise UserError(f"--tip-xyz {args.tip_xyz} is not reachable with phi = 0: pick a point nearer the ball")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create output folder {args.out}: {exc.strerror}") from exc
    with World(scene) as world:
        world.reset_arm(ik.q_rad)
        frame = render(world, cam)
        side = side_view(world)
    _write_png(args.out / "frame.png", frame.rgb)
    _write_png(args.out / "mask.png", colorize_mask(frame.mask))

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    ax = axes[0]
    draw_arm(ax, ik.q_rad, scene.arm, "xz")
    ax.add_patch(plt.Circle(scene.ball_start_xyz[::2], scene.ball.radius, color="tab:orange"))
    k = scene.bucket
    ax.add_patch(plt.Rectangle((k.centre_xyz[0] - k.outer_half_extent, k.centre_xyz[2] - k.height / 2),
                               2 * k.outer_half_extent, k.height, fill=False, color="tab:blue", lw=2))
    ax.plot([scene.table.x_min, scene.table.x_max], [scene.table.top_z] * 2, color="sienna", lw=3)
    ax.set(aspect="equal", xlabel="x (m)", ylabel="z (m)", title="arm from FK (xOz plane)")
    axes[1].imshow(side)
    axes[1].set(title="PyBullet side view", xticks=[], yticks=[])
    axes[2].imshow(np.concatenate([frame.rgb, colorize_mask(frame.mask)], axis=1))
    axes[2].set(title="top-down camera: RGB | class mask", xticks=[], yticks=[])
    fig.tight_layout()
    with atomic_path(args.out / "arm.png") as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)
    meta = {
        "q_rad": ik.q_rad.tolist(),
        "tip_xyz_world": forward(ik.q_rad, scene.arm).tip_xyz.tolist(),
        "ball_xyz_world": list(scene.ball_start_xyz),
        "ball_uv_px": cam.camera.project(np.asarray(scene.ball_start_xyz)).tolist(),
        "K": cam.K.tolist(),
        "T_cam_world": cam.T_cam_world.tolist(),
        "class_pixels": np.bincount(frame.mask.ravel(), minlength=5).tolist(),
    }
    (args.out / "snapshot.json").write_text(json.dumps(meta, indent=2) + "\n")
    print(f"wrote {args.out}/frame.png, mask.png, arm.png and snapshot.json")
    return 0


@dataclass(frozen=True)
class BenchRenderArgs:
    """Time window renders beside TinyRenderer on a level's scenes and compare their pixels."""

    level: str = "aim"
    """Level whose world and scenes to render (paper, aim)."""
    renders: int = 300
    """States rendered in all, each through every case and method."""
    scenes: int = 10
    """Scenes (looks, camera, light, bucket) the states are spread over."""
    looks: str = "full"
    """Look preset (none, light, full); shadows are off."""
    sensor_px: int = 512
    """Side of the higher-resolution sensor, pixels (the same camera), 128 to 2048."""
    egl: bool = True
    """Also time pybullet's eglRenderer plugin (left out, with the reason, where it is missing)."""
    seed: int = 0
    """Seed of the scenes and states."""
    out: Path | None = None
    """Folder to write bench_render.json and bench_render.md into (None: print only)."""

    def __post_init__(self) -> None:
        check_choice("--level", self.level, list(LEVELS))
        check_choice("--looks", self.looks, list(PRESETS))
        check_at_least("--renders", self.renders)
        check_at_least("--scenes", self.scenes)
        check_range("--sensor-px", self.sensor_px, 128, 2048)


def bench_render(args: BenchRenderArgs) -> int:
    """Run :func:`sim.bench_render.bench_windows` and print (and write) its table."""
    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot create output folder {args.out}: {exc.strerror}") from exc
    with progress(total=args.renders, unit="state", desc="render-benchmark") as bar:
        result = bench_windows(args.level, args.renders, args.scenes, args.looks, sensor_px=args.sensor_px,
                               seed=args.seed, egl=args.egl, progress=bar.update)
    machine = machine_line()
    command = (f"python -m sim render-benchmark --level {args.level} --renders {args.renders} --scenes {args.scenes} "
               f"--looks {args.looks} --sensor-px {args.sensor_px}" + ("" if args.egl else " --no-egl"))
    table = markdown_table(result)
    skipped = "".join(f"\n{m} left out: {why}" for m, why in result["skipped"].items())
    text = f"{command}\n{machine}\n\n{table}{skipped}\n"
    print(text, end="")
    if args.out is not None:
        write_json(args.out / "bench_render.json", result | {"command": command, "machine": machine}, indent=2)
        atomic_write(args.out / "bench_render.md", text)
        print(f"wrote {args.out}/bench_render.json and bench_render.md")
    return 0


COMMANDS = {"snapshot": (SnapshotArgs, snapshot), "render-benchmark": (BenchRenderArgs, bench_render)}
ALIASES = {"bench-render": "render-benchmark"}
"""Earlier subcommand names, still accepted."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m sim``; returns the exit status."""
    return run_cli("python -m sim", "Render and picture the simulated world.", COMMANDS, argv, aliases=ALIASES)
