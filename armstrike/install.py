"""Install the project into a virtual environment, as ``make venv`` does: with uv where it can
be had (about 30 s for the 7 GB of torch and its CUDA libraries), else with pip (about 11 min
on two cores).

Run by the Makefile as a file, before anything else is installed, so the standard library only:
``python -I armstrike/install.py VENV SPEC`` (``-I``: this folder is not put on the path, so
its modules do not shadow the standard library's). ``VENV`` was made by ``python -m venv``.

uv is given the package indexes, find-links folders and constraint files that pip is set to
use (``pip config list``, which also reads ``PIP_*`` variables), and resolves as pip does (the
newest release on any index, ``--index-strategy unsafe-best-match``): both install the same
releases. Where uv cannot be installed (no network, an unknown platform), or fails, pip installs.
"""

from __future__ import annotations

import shlex
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["main", "pip_settings", "uv_command"]

_KEYS = ("index-url", "extra-index-url", "find-links", "constraint")


def pip_settings(listing: str) -> dict[str, list[str]]:
    """The settings of ``pip config list``'s output that uv needs: ``index-url``,
    ``extra-index-url``, ``find-links`` and ``constraint``, each a list of values (pip separates
    several by white space), from any scope (``global.``, ``install.``, ``:env:.``)."""
    found: dict[str, list[str]] = {k: [] for k in _KEYS}
    for line in listing.splitlines():
        name, sep, value = line.partition("=")
        if not sep:
            continue
        key = name.strip().rsplit(".", 1)[-1]
        if key not in found:
            continue
        for v in " ".join(shlex.split(value)).split():
            if v not in found[key]:
                found[key].append(v)
    return found


def uv_command(uv: str, python: str, spec: str, settings: dict[str, list[str]]) -> list[str]:
    """uv's ``pip install`` of ``spec`` (editable) into ``python``'s environment, with pip's settings."""
    cmd = [uv, "pip", "install", "--quiet", "--python", python, "--index-strategy", "unsafe-best-match"]
    for url in settings["index-url"][:1]:
        cmd += ["--default-index", url]
    for url in settings["extra-index-url"]:  # before the default index, as pip's extras are looked at
        cmd += ["--index", url]
    for folder in settings["find-links"]:
        cmd += ["--find-links", folder]
    for path in settings["constraint"]:
        cmd += ["--constraint", path]
    return [*cmd, "--editable", spec]


_NOISE = ("neither a file nor a directory", "BuildBackendWarning")
"""pip's warnings that say nothing to fix (a package an extra index does not hold, setuptools' notices)."""


def _run(cmd: list[str]) -> bool:
    """Run ``cmd``; its errors and warnings are shown, but for :data:`_NOISE`'s."""
    r = subprocess.run(cmd, check=False, stderr=subprocess.PIPE, text=True)
    shown = [line for line in r.stderr.splitlines() if not any(n in line for n in _NOISE)]
    if shown:
        print("\n".join(shown), file=sys.stderr)
    return r.returncode == 0


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python -I armstrike/install.py VENV SPEC (e.g. .venv '.[dev]')", file=sys.stderr)
        return 2
    venv, spec = Path(argv[0]), argv[1]
    python = str(venv / "bin" / "python")
    pip = [python, "-m", "pip", "--disable-pip-version-check"]
    t0 = time.monotonic()
    how = "pip"
    if _run([*pip, "install", "-q", "uv"]):
        listing = subprocess.run([*pip, "config", "list"], capture_output=True, text=True, check=False).stdout
        uv = str(venv / "bin" / "uv")
        if _run(uv_command(uv, python, spec, pip_settings(listing))):
            how = "uv"
        else:
            print("uv could not install the project: installing with pip instead", file=sys.stderr)
    else:
        print("uv could not be installed: installing with pip (about 11 min on two cores)", file=sys.stderr)
    if how == "pip":
        if not _run([*pip, "install", "-q", "--upgrade", "pip", "setuptools", "wheel"]):
            return 1
        if not _run([*pip, "install", "-q", "-e", spec]):
            return 1
    print(f"{venv}: installed with {how} in {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
