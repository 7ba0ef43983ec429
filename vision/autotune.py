"""``backend="auto"``: the fastest runtime of a checkpoint's network, measured on the CPU at hand.

:func:`pick_runtime` times each runtime that can run the network here
(:func:`vision.runtime.candidates`: int8 only behind its gate) on the input the loop runs (a
worker's batch of windows, or of full frames) on the threads it will have, and takes the
fastest. The decision is cached by CPU model, ISA caps, weights hash, int8 record, input
shape, threads and library versions (``$XDG_CACHE_HOME/armstrike/runtime/``), so a run's next
start reuses it; the reason is returned, to be said aloud, with the machine's load average
when it was measured (a pick made beside other work is noisy: delete its file to measure
again).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass
from functools import partial
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np
import torch

from armstrike import atomic_write, cpu_model
from vision.checkpoint import Checkpoint
from vision.detector import Detector
from vision.int8_record import read_int8_record
from vision.model import pick_device
from vision.runtime import candidates

__all__ = ["Pick", "pick_runtime", "time_in_turns"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Pick:
    """A runtime :func:`pick_runtime` chose.

    Attributes:
        runtime: one of :data:`RUNTIMES`.
        ms: each timed candidate's median milliseconds per call on the input.
        reason: one line saying what was picked and why (for the user).
        cached: whether the decision came from the cache.
    """

    runtime: str
    ms: dict[str, float]
    reason: str
    cached: bool = False


def _versions() -> dict[str, str]:
    out = {}
    for pkg in ("torch", "onnxruntime", "openvino"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "-"
    return out


def _cache_path(key: dict[str, Any]) -> Path:
    root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "armstrike" / "runtime"
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:24]
    return root / f"{digest}.json"


WARMUP_CALLS = 3
"""Untimed calls per candidate first: a trace and freeze, a compilation, a shape's first plan."""
MIN_ROUNDS = 7
"""Timed rounds at least; a round times one call of every candidate in turn."""


def time_in_turns(runs: dict[str, Any], budget_s: float) -> dict[str, float]:
    """Median milliseconds per call of each ``runs[name]()``, timed in turns (one call each a
    round), so that a load that comes and goes on the machine weighs on all of them alike."""
    for run in runs.values():
        for _ in range(WARMUP_CALLS):
            run()
    times: dict[str, list[float]] = {name: [] for name in runs}
    t_end = time.perf_counter() + budget_s * len(runs)
    rounds = 0
    while rounds < MIN_ROUNDS or (time.perf_counter() < t_end and rounds < 60):
        for name, run in runs.items():
            t0 = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t0)
        rounds += 1
    return {name: 1e3 * float(np.median(t)) for name, t in times.items()}


def pick_runtime(checkpoint: str | Path | Checkpoint, input_hw: tuple[int, int] | None = None, batch: int = 8,
                 threads: int = 1, device: str = "auto", budget_s: float = 0.5,
                 use_cache: bool = True) -> Pick:
    """The fastest runtime of ``checkpoint``'s network on this machine, for the loop's input.

    Args:
        checkpoint: a checkpoint or run folder, or a :class:`~vision.checkpoint.Checkpoint`.
        input_hw: the frames' or windows' ``(height, width)``, pixels; None: the full frame.
            Smaller than the frame: windows (``Detector.segment_windows``).
        batch: frames or windows per call (a worker's envs).
        threads: the threads each call will have (one a worker in the vector envs).
        device: torch's device; on CUDA torch is taken without a measurement.
        budget_s: seconds of timed calls per candidate (at least :data:`MIN_ROUNDS` calls each,
            in turns with the others).
        use_cache: reuse (and write) the cached decision.

    Raises:
        UserError: the checkpoint cannot be read.
    """
    dev = pick_device(device)
    if dev.type != "cpu":
        return Pick("torch", {}, f"runtime auto: torch ({dev}: no measurement on a GPU)")
    opened = Checkpoint.open(checkpoint)
    folder = opened.folder
    digest = opened.weights_sha256  # a cached decision loads no network: its weights are checked here
    names, unusable = candidates(folder, digest)
    saved_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        camera = opened.config["camera"]  # a cached decision loads no network
        fw, fh = int(camera["width"]), int(camera["height"])
        hw = (fh, fw) if input_hw is None else tuple(int(s) for s in input_hw)
        windows = hw != (fh, fw)
        key = {"cpu": cpu_model(), "aten": os.environ.get("ATEN_CPU_CAPABILITY", ""),
               "onednn": os.environ.get("ONEDNN_MAX_CPU_ISA", ""), "weights": digest,
               "int8": json.dumps(read_int8_record(folder), sort_keys=True), "input": [batch, *hw],
               "threads": threads, "candidates": names, "versions": _versions()}
        path = _cache_path(key)
        if use_cache and path.is_file():
            try:
                doc = json.loads(path.read_text())
                if doc.get("key") == key and doc.get("runtime") in names:
                    return Pick(doc["runtime"], doc["ms"], doc["reason"] + f" (cached in {path})", cached=True)
            except (OSError, ValueError):
                pass  # measured again below
        rng = np.random.default_rng(0)
        rgbs = rng.integers(0, 256, (batch, *hw, 3), dtype=np.uint8)
        runs = {}
        for name in names:
            det = Detector.load(opened, device="cpu", backend=name, tracker_noise=False)
            runs[name] = partial(det.segment_windows if windows else det.segment, rgbs)
        ms = time_in_turns(runs, budget_s)
    finally:
        torch.set_num_threads(saved_threads)
    best = min(ms, key=ms.__getitem__)
    what = f"{batch} windows of {hw[1]}x{hw[0]} px" if windows else f"{batch} frames of {hw[1]}x{hw[0]} px"
    timed = ", ".join(f"{n} {v:.2f}" for n, v in sorted(ms.items(), key=lambda kv: kv[1]))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    reason = (f"runtime auto: {best} for {folder} ({what}, {threads} thread{'s' if threads > 1 else ''} on "
              f"{cpu_model()}, load {load:.1f} on {os.cpu_count()} cores: {timed} ms a call"
              + (f"; not timed: {'; '.join(unusable)}" if unusable else "") + ")")
    if use_cache:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, json.dumps({"key": key, "runtime": best, "ms": ms, "reason": reason}, indent=1))
        except OSError as exc:
            log.warning("cannot cache the runtime decision in %s (%s)", path, exc.strerror)
    return Pick(best, ms, reason)
