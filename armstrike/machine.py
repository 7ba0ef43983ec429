"""What machine a figure was measured on: the CPU model and the commit, for every report; and
how much memory it has free, for the bounds that counts must fit."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

__all__ = ["available_memory_mib", "commit", "cpu_model", "machine_line"]


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``'s ``model name``; else :func:`platform.processor`)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def available_memory_mib() -> int | None:
    """Memory available to new work, MiB (``/proc/meminfo``'s ``MemAvailable``); None where the
    OS does not say."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) // 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def commit(cwd: str | Path | None = None) -> str:
    """The short hash of the checked-out commit (``+dirty`` with uncommitted changes); ``unknown``
    outside a git checkout."""
    here = Path(cwd) if cwd is not None else Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True,
                             text=True, check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


def machine_line() -> str:
    """``"<CPU model>, <n> cores, commit <hash>"``: the line every measured figure carries."""
    return f"{cpu_model()}, {os.cpu_count()} cores, commit {commit()}"
