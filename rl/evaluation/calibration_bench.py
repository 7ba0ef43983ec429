"""``python -m rl calibration-benchmark``: how well, and at what cost, the ``aim`` level's camera
is calibrated from its table markers (``PerceptionConfig.calibration="scene"``).

Each episode is a seeded reset of the level under a look preset (``full``: the camera's pose
and field of view jittered, textures, light, shadows, distractors that may cover markers).
Its full frame is calibrated as :class:`~rl.perception.wrappers.Sensor` does at reset
(:class:`~rl.perception.calibration.SceneCalibrator`, told the nominal camera only) and,
with ``--native-px``, read again from regions of interest of the sensor at that resolution
(one window a marker). Against the episode's true camera: the rotation error, the camera
centre's error, the focal length's, and the error left in the world, a grid of points seen by
the true camera and read back through the estimate on the plane they lie in (what a
detector's pixel becomes) at the table top, the ball centre's height and the bucket rim's. The
nominal camera (no calibration, ``"nominal"``) is the baseline beside them; ``"frame"`` would be
zero everywhere. The cost is the calibration's own time on one thread (the frame is rendered
anyway; the native windows' renders count, as the sensor would read them).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Any

import cv2
import numpy as np

from armstrike import UserError, check_at_least, machine_line, progress, renamed, write_json
from kinematics import CameraConfig, project, unproject_to_plane
from rl.env.core import BucketStrikeEnv
from rl.perception.calibration import SceneCalibrator, focal_at
from rl.registry import env_config_for, task_for
from rl.vec.factory import child_seeds
from sim import render_window
from sim.randomization import load_randomization
from vision.calibration import CameraFit

__all__ = ["CalibrationBenchArgs", "calibration_benchmark", "plane_grids", "pose_errors", "world_errors"]

_ENV = "BucketStrikeAim-Oracle-v0"


@dataclass(frozen=True)
class CalibrationBenchArgs:
    """Measure the aim level's calibration from its table markers over seeded episodes."""

    episodes: int = 300
    """Seeded resets of the aim level (episode j gets the j-th seed of --seed)."""
    appearance: Annotated[str, renamed("looks", "--appearance")] = "full"
    """Look randomisation: a preset ("none", "light", "full") or a JSON file."""
    native_px: int = 512
    """Also read the markers from regions of interest of the sensor at this resolution (0: only
    the acquisition frame)."""
    seed: int = 0
    """Root seed of the episodes."""
    out: Path = Path("runs/calib")
    """Folder for calibration.json and calibration.md."""

    def __post_init__(self) -> None:
        check_at_least("--episodes", self.episodes)
        check_at_least("--seed", self.seed, 0)
        if self.native_px and self.native_px <= 128:
            raise UserError(f"--native-px {self.native_px}: give a resolution above the 128 px acquisition "
                            "frame, e.g. 512, or 0 for the frame alone")


def plane_grids(env: BucketStrikeEnv) -> dict[str, tuple[np.ndarray, float]]:
    """The points the errors are measured at, ``(N, 3)`` world metres, and their plane's height:
    the table top the camera sees, the ball's start region at its centre's height, and the
    bucket's range at its rim's height."""
    scene = env.scene
    top, rim = scene.table.top_z, scene.bucket.rim_z
    ball_z = scene.ball_start_xyz[2]

    def grid(xs: tuple[float, float], ys: tuple[float, float], z: float) -> tuple[np.ndarray, float]:
        gx, gy = np.meshgrid(np.linspace(*xs, 9), np.linspace(*ys, 9))
        return np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)]), z

    return {"table": grid((0.56, scene.table.x_max - 0.005), (-0.29, 0.29), top),
            "ball_centre": grid((0.60, 0.82), (-0.12, 0.12), ball_z),
            "bucket_rim": grid((1.00, 1.10), (-0.25, 0.25), rim)}


def world_errors(K: np.ndarray, T: np.ndarray, truth: CameraConfig, points: np.ndarray, z: float) -> np.ndarray:
    """``(N,)`` metres: each point as the true camera sees it, read back through ``(K, T)`` on
    its plane ``z``, against where it is."""
    uv = project(points, truth.K, truth.T_cam_world)
    return np.linalg.norm(unproject_to_plane(uv, z, K, T) - points, axis=1)


def pose_errors(K: np.ndarray, T: np.ndarray, truth: CameraConfig) -> dict[str, float]:
    """Rotation error (deg), camera centre error (mm) and focal-length error (%, signed)."""
    R_err = T[:3, :3] @ truth.T_cam_world[:3, :3].T
    angle = float(np.degrees(np.linalg.norm(cv2.Rodrigues(R_err)[0])))
    centre = -T[:3, :3].T @ T[:3, 3]
    centre_true = -truth.T_cam_world[:3, :3].T @ truth.T_cam_world[:3, 3]
    return {"rotation_deg": angle, "centre_mm": float(np.linalg.norm(centre - centre_true) * 1e3),
            "focal_pct": float((K[0, 0] / truth.K[0, 0] - 1.0) * 100.0)}


def _episode(env: BucketStrikeEnv, calibrator: SceneCalibrator, native_px: int,
             grids: dict[str, tuple[np.ndarray, float]]) -> dict[str, dict[str, Any]]:
    """One reset's rows: the nominal camera, the acquisition frame's calibration and (with
    ``native_px``) the native windows' refinement."""
    truth, nominal = env.camera, env.base_camera
    rgb = env.render_frame()
    t0 = time.perf_counter()
    fit = calibrator(rgb, nominal)
    cost = time.perf_counter() - t0
    rows: dict[str, tuple[np.ndarray, np.ndarray, float, CameraFit | None]] = {
        "nominal": (nominal.K, nominal.T_cam_world, 0.0, None),
        f"scene ({nominal.width} px frame)": (fit.K, fit.T_cam_world, cost, fit)}
    if native_px:
        native = env.camera_at(native_px)
        t0 = time.perf_counter()
        fine = calibrator.refine(fit, nominal, native_px, lambda box: render_window(env.world, native, env.light,
                                                                                     box).rgb)
        cost_fine = cost + time.perf_counter() - t0
        K_fine = focal_at(fine, native_px if fine is not fit else nominal.width, nominal)
        rows[f"scene (+ {native_px} px windows)"] = (K_fine, fine.T_cam_world, cost_fine, fine)
    out = {}
    for name, (K, T, seconds, f) in rows.items():
        row: dict[str, Any] = pose_errors(K, T, truth) | {"cost_ms": seconds * 1e3}
        for plane, (points, z) in grids.items():
            row[plane] = world_errors(K, T, truth, points, z) * 1e3
        if f is not None:
            row |= {"found": int(f.found.sum()), "used": int(f.used.sum()), "calibrated": f.calibrated,
                    "rms_px": f.rms_px}
        out[name] = row
    return out


def _stats(x: np.ndarray) -> dict[str, float]:
    return {"median": float(np.median(x)), "p95": float(np.percentile(x, 95)), "max": float(np.max(x))}


def _summary(rows: list[dict[str, Any]], grids: dict[str, Any]) -> dict[str, Any]:
    s: dict[str, Any] = {
        "rotation_deg": _stats(np.array([r["rotation_deg"] for r in rows])),
        "centre_mm": _stats(np.array([r["centre_mm"] for r in rows])),
        "focal_abs_pct": _stats(np.abs([r["focal_pct"] for r in rows])),
        "focal_mean_signed_pct": float(np.mean([r["focal_pct"] for r in rows])),
    }
    for plane in grids:
        s[f"{plane}_mm"] = _stats(np.concatenate([r[plane] for r in rows]))
        s[f"{plane}_episode_max_mm"] = _stats(np.array([r[plane].max() for r in rows]))
    if "found" in rows[0]:
        for key, name in (("markers_found", "found"), ("markers_used", "used")):
            counts = np.array([r[name] for r in rows])
            s[key] = _stats(counts) | {"p5": float(np.percentile(counts, 5)), "min": int(counts.min())}
        s["fallbacks"] = int(sum(not r["calibrated"] for r in rows))
        s["rms_px"] = _stats(np.array([r["rms_px"] for r in rows if r["calibrated"]] or [np.nan]))
        s["cost_ms"] = _stats(np.array([r["cost_ms"] for r in rows]))
    return s


def _markdown(summary: dict[str, dict[str, Any]], args: CalibrationBenchArgs, n_markers: int, line: str) -> str:
    def mpm(d: dict[str, float], fmt: str = ".2f") -> str:
        return f"{d['median']:{fmt}} / {d['p95']:{fmt}} / {d['max']:{fmt}}"

    names = list(summary)
    lines = [f"# Calibration from the table's {n_markers} markers, aim level",
             "",
             f"`python -m rl calibration-benchmark --episodes {args.episodes} --looks {args.appearance} "
             f"--native-px {args.native_px} --seed {args.seed}`; {line}. Median / p95 / max over "
             f"{args.episodes} episodes (the world errors over every grid point of every episode). "
             "`nominal` is the uncalibrated baseline; `frame` (the exact camera) is zero.",
             "",
             "| figure | " + " | ".join(names) + " |",
             "| --- |" + " --- |" * len(names)]
    rows = [("rotation error, deg", "rotation_deg", ".3f"), ("camera centre error, mm", "centre_mm", ".2f"),
            ("focal length error, abs %", "focal_abs_pct", ".3f"), ("table plane error, mm", "table_mm", ".3f"),
            ("ball-centre height error, mm", "ball_centre_mm", ".3f"),
            ("bucket-rim height error, mm", "bucket_rim_mm", ".3f"),
            ("worst table point of an episode, mm", "table_episode_max_mm", ".3f"),
            ("markers found (median / p5 / min)", "markers_found", ".0f"),
            ("markers used (median / p5 / min)", "markers_used", ".0f"),
            ("reprojection RMS, px", "rms_px", ".3f"), ("cost per episode, ms (one thread)", "cost_ms", ".2f")]
    for label, key, fmt in rows:
        if key.startswith("markers"):
            cells = [f"{summary[n][key]['median']:.0f} / {summary[n][key]['p5']:.0f} / {summary[n][key]['min']}"
                     if key in summary[n] else "-" for n in names]
        else:
            cells = [mpm(summary[n][key], fmt) if key in summary[n] else "-" for n in names]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    cells = [str(summary[n]["fallbacks"]) if "fallbacks" in summary[n] else "-" for n in names]
    lines.append("| fell back to nominal (too few markers) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def calibration_benchmark(args: CalibrationBenchArgs) -> int:
    """Run the episodes, write OUT/calibration.json and OUT/calibration.md, print the table."""
    looks = load_randomization(args.appearance)
    env = BucketStrikeEnv(env_config_for(_ENV), task=task_for(_ENV), looks=looks)
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        calibrator = SceneCalibrator(env.scene)
        grids = plane_grids(env)
        rows: dict[str, list[dict[str, Any]]] = {}
        with progress(total=args.episodes, desc="calibration", unit="episode") as bar:
            for seed in child_seeds(args.seed, args.episodes):
                env.reset(seed=seed)
                for name, row in _episode(env, calibrator, args.native_px, grids).items():
                    rows.setdefault(name, []).append(row)
                bar.update()
    finally:
        cv2.setNumThreads(threads)
        env.close()
    summary = {name: _summary(r, grids) for name, r in rows.items()}
    line = machine_line()
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "calibration.json", {"args": {k: str(v) if isinstance(v, Path) else v
                                                        for k, v in asdict(args).items()},
                                               "machine": line, "markers": len(calibrator.xyz_world),
                                               "summary": summary}, indent=1)
    text = _markdown(summary, args, len(calibrator.xyz_world), line)
    (args.out / "calibration.md").write_text(text)
    print(text)
    print(f"written to {args.out}/calibration.json and calibration.md")
    return 0
