"""What machine a figure was measured on: the CPU model and the commit, for every report; and
how much memory it has free, for the bounds that counts must fit."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

__all__ = ["available_memory_mib", "commit", "cpu_isa", "cpu_model", "machine_line"]


_ISA_NAMES = (("amx_tile", "AMX"), ("avx512_bf16", "AVX-512 BF16"), ("avx512f", "AVX-512"), ("avx2", "AVX2 only"))
"""The widest vector extension a ``/proc/cpuinfo`` flag shows, by name: what decides the speed of
the network's kernels (and whether bf16 is native), so it names a CPU beside its model."""


def cpu_isa(flags: set[str]) -> str | None:
    """The widest vector extension among ``flags`` (``/proc/cpuinfo``'s), by name; None for none of them."""
    return next((name for flag, name in _ISA_NAMES if flag in flags), None)


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``'s ``model name``; else :func:`platform.processor`),
    with its widest vector extension in brackets (:func:`cpu_isa`): ``"AMD EPYC (AVX2 only)"`` and
    ``"AMD EPYC (AVX-512 BF16)"`` are two machines that one model name hides."""
    name, flags = None, set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and name is None:
                name = line.split(":", 1)[1].strip()
            elif line.startswith("flags") and not flags:
                flags = set(line.split(":", 1)[1].split())
            if name is not None and flags:
                break
    except OSError:
        pass
    if name is None:
        return platform.processor() or platform.machine() or "unknown CPU"
    isa = cpu_isa(flags)
    return f"{name} ({isa})" if isa else name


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
