"""vision.tracking's public API: what it re-exports, and that importing it stays light."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import vision.tracking

CORE = ("tracker", "types", "state", "scene", "projection", "motion", "acquisition", "radius", "bucket", "window")
"""The core modules (pyproject.toml's import-linter contract on vision.tracking lists the same)."""


def test_importing_vision_tracking_imports_neither_torch_nor_the_detector_nor_sim() -> None:
    code = ("import sys, vision.tracking; "
            "bad = {'torch', 'vision.detector', 'sim', 'pybullet', 'datagen', 'rl'} & set(sys.modules); "
            "assert not bad, bad")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr


def test_the_package_exports_its_core_api() -> None:
    for name in ("BallTracker", "TrackerConfig", "TrackState", "BallObservation", "FilterState", "next_window",
                 "tracker_config_for_scene"):
        assert name in vision.tracking.__all__
    assert all(hasattr(vision.tracking, name) for name in vision.tracking.__all__)


def test_the_import_contract_lists_every_core_module() -> None:
    """A core module added to the package is added to the contract too (or it goes unchecked)."""
    root = Path(__file__).resolve().parents[3]
    contracts = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    core = next(c for c in contracts if c["name"].startswith("vision.tracking's core"))
    assert sorted(core["source_modules"]) == sorted(f"vision.tracking.{m}" for m in CORE)
    package = {p.stem for p in (root / "vision" / "tracking").glob("*.py")} - {"__init__"}
    tools = {m.rpartition(".")[2] for m in core["forbidden_modules"] if m.startswith("vision.tracking.")}
    assert package == set(CORE) | tools, "every module of vision.tracking is either core or a tool"


def test_tracker_config_for_scene_maps_the_scene_and_keeps_the_rest() -> None:
    base = vision.tracking.TrackerConfig(sigma_uv_px=0.3, bucket_centre_xy=(1.0, 0.1), exposure_lag_s=0.002)
    scene = dict(fps=60.0, gravity_mps2=9.81, table_top_z=-0.02, table_x_range_m=(-0.1, 0.9), table_half_width_m=0.5,
                 table_friction=0.5, bucket_inner_half_extent_m=0.06, bucket_rim_z=-0.07, bucket_floor_z=-0.16,
                 bucket_wall_thickness_m=0.005, bucket_friction=0.8, bucket_restitution=0.1, ball_friction=0.6,
                 ball_restitution=0.9, radius_range_m=(0.022, 0.028), radius_prior_m=0.025)
    cfg = vision.tracking.tracker_config_for_scene(**scene, base=base)
    assert cfg.table_y_range_m == (-0.5, 0.5) and cfg.bucket_rim_z == -0.07 and cfg.radius_range_m == (0.022, 0.028)
    # Bullet multiplies the two bodies' coefficients at a contact
    assert cfg.slide_decel_mps2 == 0.6 * 0.5 * 9.81
    assert (cfg.rim_friction, cfg.rim_restitution) == (0.6 * 0.8, 0.9 * 0.1)
    assert (cfg.sigma_uv_px, cfg.bucket_centre_xy, cfg.exposure_lag_s) == (0.3, (1.0, 0.1), 0.002)  # base's
    moved = vision.tracking.tracker_config_for_scene(**scene, bucket_centre_xy=(1.05, -0.2), exposure_lag_s=0.0)
    assert moved.bucket_centre_xy == (1.05, -0.2) and moved.exposure_lag_s == 0.0
