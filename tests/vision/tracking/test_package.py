"""vision.tracking's public API: what it re-exports, and that importing it stays light."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import vision.tracking

CORE = ("tracker", "types", "state", "scene", "projection", "motion", "acquisition", "radius", "bucket", "window")
"""The core modules (pyproject.toml's import-linter contract on vision.tracking lists the same)."""


def test_importing_vision_tracking_does_not_import_torch_or_the_detector() -> None:
    code = ("import sys, vision.tracking; bad = {'torch', 'vision.detector'} & set(sys.modules); "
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
