"""What a sequence dataset's manifest tells the tracker and the geometry: the level's nominal
scene numbers, the tracker's contacts and geometry, and a blurred frame's exposure lag.

Shared by ``python -m vision track-benchmark`` and the notebooks; rl's tracker mode takes the
same facts from its level's world; both map them with
:func:`vision.tracking.types.tracker_config_for_scene`.
"""

from __future__ import annotations

import math
from typing import Any

from vision.tracking.types import TrackerConfig, tracker_config_for_scene

__all__ = ["exposure_lag_s", "scene_from_manifest", "tracker_config_from_manifest"]


def scene_from_manifest(manifest: dict[str, Any]) -> dict[str, float]:
    """The nominal scene numbers :func:`vision.detector.analyse_frame` needs (as a detector
    checkpoint records them), from a sequence dataset's ``config.scene``."""
    scene = manifest["config"]["scene"]
    ball, table, bucket = scene["ball"], scene["table"], scene["bucket"]
    return {
        "ball_radius_m": float(ball["radius"]),
        "ball_centre_z_world": float(table["top_z"]) + float(ball["radius"]),
        "bucket_rim_z_world": float(bucket["centre_xyz"][2]) + float(bucket["height"]) / 2,
        "bucket_outer_half_extent_m": float(bucket["inner_half_extent"]) + float(bucket["wall_thickness"]),
        "bucket_height_m": float(bucket["height"]),
    }


def tracker_config_from_manifest(manifest: dict[str, Any], base: TrackerConfig | None = None) -> TrackerConfig:
    """``base`` (default :class:`TrackerConfig`) with the dataset's scene geometry: frame rate,
    gravity, table top and extents, bucket rim, floor, walls and inner size, the contacts'
    friction and restitution, the ball radii drawn.

    These are the level's nominal facts a caller knows; the ball's radius and the bucket's
    centre per episode are left to the tracker and the detection.
    """
    cfg = manifest["config"]
    scene, radii = cfg["scene"], cfg["randomization"]["ball_radii"]
    table, bucket, ball = scene["table"], scene["bucket"], scene["ball"]
    bottom = float(bucket["centre_xyz"][2]) - float(bucket["height"]) / 2
    return tracker_config_for_scene(
        fps=float(manifest["fps"]), gravity_mps2=-float(scene["physics"]["gravity"]),
        table_top_z=float(table["top_z"]), table_x_range_m=(float(table["x_min"]), float(table["x_max"])),
        table_half_width_m=float(table["half_width"]), table_friction=float(table["lateral_friction"]),
        bucket_inner_half_extent_m=float(bucket["inner_half_extent"]),
        bucket_rim_z=bottom + float(bucket["height"]), bucket_floor_z=bottom + float(bucket["wall_thickness"]),
        bucket_wall_thickness_m=float(bucket["wall_thickness"]), bucket_friction=float(bucket["lateral_friction"]),
        bucket_restitution=float(bucket["restitution"]), ball_friction=float(ball["lateral_friction"]),
        ball_restitution=float(ball["restitution"]), radius_range_m=(float(min(radii)), float(max(radii))),
        radius_prior_m=float(ball["radius"]),
        exposure_lag_s=exposure_lag_s(float(cfg.get("exposure_s", 0.0)), scene["physics"]), base=base)


def exposure_lag_s(exposure_s: float, physics: dict[str, Any]) -> float:
    """How far a blurred frame's silhouette lags the frame's time, seconds.

    ``render-seq --exposure-s`` averages renders at the physics steps in the exposure up to
    the frame's time (``ceil(exposure / time_step)`` of them, at most a control step's
    substeps, at least one): their mean time is half their span before the frame's.
    """
    dt, substeps = float(physics["time_step"]), int(physics["substeps"])
    renders = max(1, min(substeps, math.ceil(exposure_s / dt - 1e-9))) if exposure_s > 0 else 1
    return 0.5 * (renders - 1) * dt
