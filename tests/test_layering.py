"""The import rule of docs/architecture.md, checked by import-linter (contracts in pyproject.toml)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {"PYTHONPATH": str(cwd), "PATH": str(LINT.parent)}
    return subprocess.run(
        [str(LINT), "--config", str(cwd / "pyproject.toml"), "--no-cache"],
        cwd=cwd, env=env, capture_output=True, text=True, check=False,
    )


def test_the_packages_keep_their_layers() -> None:
    result = _lint(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def _fake_tree(tmp_path: Path, offender: str, line: str) -> Path:
    """Our packages, empty but for the modules the contracts name and ``line`` in ``offender``
    (a package: its ``bad.py``; a dotted module: that module)."""
    for pkg in ("armstrike", "kinematics", "sim", "datagen", "vision", "rl"):
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    for contract in tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]:
        for name in contract.get("source_modules", []) + contract.get("forbidden_modules", []):
            *packages, module = name.split(".")
            if packages:  # a submodule of ours
                folder = tmp_path.joinpath(*packages)
                for i in range(1, len(packages) + 1):
                    tmp_path.joinpath(*packages[:i]).mkdir(exist_ok=True)
                    (tmp_path.joinpath(*packages[:i]) / "__init__.py").touch()
                (folder / f"{module}.py").touch()
        for container in contract.get("containers", []):  # a layers contract inside a package: its layers
            for name in (n.strip(" ()") for layer in contract["layers"] for n in layer.split("|")):
                sub = tmp_path.joinpath(*container.split("."), name)
                sub.mkdir(exist_ok=True)
                (sub / "__init__.py").touch()
    (tmp_path / "pybullet.py").write_text("")
    (tmp_path / "torch.py").write_text("")
    bad = tmp_path.joinpath(*offender.split(".")).with_suffix(".py") if "." in offender else tmp_path / offender / "bad.py"
    bad.write_text(line + "\n")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


@pytest.mark.parametrize(
    "offender, line, contract",
    [
        ("kinematics", "import pybullet", "kinematics is pure numpy"),
        ("vision", "from sim import World", "vision never imports sim"),
        ("armstrike", "import sim", "armstrike is plumbing"),
        ("sim", "import rl", "layers: rl over datagen"),
        ("vision.tracking.motion", "import torch", "vision.tracking's core"),
        ("vision.tracking.tracker", "from vision.detector import Detector", "vision.tracking's core"),
        ("vision.tracking.types", "from vision.tracking.metrics import summarise", "vision.tracking's core"),
        ("rl.env.core", "from rl.perception import wrappers", "rl layers"),  # the env wraps no perception
        ("rl.perception.bad", "import rl.policies", "rl layers"),  # siblings stay independent
        ("rl.training.bad", "from rl.evaluation import evaluate", "rl layers"),  # evaluation is above
    ],
)
def test_the_check_fails_when_a_contract_is_broken(tmp_path: Path, offender: str, line: str,
                                                   contract: str) -> None:
    result = _lint(_fake_tree(tmp_path, offender, line))
    assert result.returncode != 0
    assert contract in result.stdout and "BROKEN" in result.stdout
