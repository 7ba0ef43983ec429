"""armstrike/install.py: uv is told what pip is set to use, and the file runs on the standard library alone."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from armstrike.install import pip_settings, uv_command

LISTING = """\
:env:.default-timeout='180'
:env:.find-links='/opt/wheels'
global.constraint='/etc/xdg/pip/constraints.txt'
global.extra-index-url='file:///opt/pypi/simple file:///opt/pypi-more/simple'
global.find-links='/opt/wheels'
install.index-url='https://mirror.example/simple'
"""


def test_pip_settings_read_every_scope_split_several_values_and_keep_each_once() -> None:
    s = pip_settings(LISTING)
    assert s == {"index-url": ["https://mirror.example/simple"],
                 "extra-index-url": ["file:///opt/pypi/simple", "file:///opt/pypi-more/simple"],
                 "find-links": ["/opt/wheels"], "constraint": ["/etc/xdg/pip/constraints.txt"]}


def test_no_pip_settings_give_uv_its_defaults() -> None:
    s = pip_settings("")
    cmd = uv_command("uv", "py", ".[dev]", s)
    assert cmd == ["uv", "pip", "install", "--quiet", "--python", "py", "--index-strategy", "unsafe-best-match",
                   "--editable", ".[dev]"]


def test_uv_is_given_pips_indexes_in_order_its_links_and_constraints() -> None:
    cmd = uv_command("uv", "py", ".[dev]", pip_settings(LISTING))
    pairs = list(zip(cmd, cmd[1:], strict=False))
    assert ("--default-index", "https://mirror.example/simple") in pairs
    assert [b for a, b in pairs if a == "--index"] == ["file:///opt/pypi/simple", "file:///opt/pypi-more/simple"]
    assert ("--find-links", "/opt/wheels") in pairs and ("--constraint", "/etc/xdg/pip/constraints.txt") in pairs
    assert cmd[-2:] == ["--editable", ".[dev]"]


def test_the_file_runs_isolated_and_refuses_wrong_arguments() -> None:
    # -I: the package folder is not on the path, so the file can import nothing but the standard library
    path = Path(__file__).parents[2] / "armstrike" / "install.py"
    r = subprocess.run([sys.executable, "-I", str(path)], capture_output=True, text=True, check=False)
    assert r.returncode == 2 and "usage: python -I armstrike/install.py VENV SPEC" in r.stderr
