"""Measure rendering throughput and the workers' resident memory over a long render."""

from __future__ import annotations

import os
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from armstrike import UserError, folder_contents
from datagen.frames import RenderJob, render_dataset

__all__ = ["BenchResult", "bench_render", "rss_mb"]


def rss_mb(pid: int) -> float:
    """Resident set size of process ``pid`` in MiB (Linux ``/proc``; NaN elsewhere)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def _children(pid: int) -> list[int]:
    try:
        return [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


@dataclass
class BenchResult:
    """Throughput and memory samples of one benchmark render."""

    frames: int
    workers: int
    resolution: int
    seconds: float
    samples: list[tuple[float, int, float]] = field(default_factory=list)
    """(seconds since start, frames done, total RSS of main + workers in MiB), while rendering."""

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.seconds

    def rss_growth_mb(self) -> float:
        """RSS at the end minus RSS after the first 10% of frames (warm-up excluded)."""
        warm = [s for s in self.samples if 0.1 * self.frames <= s[1] < self.frames]
        return warm[-1][2] - warm[0][2] if len(warm) >= 2 else float("nan")


def bench_render(frames: int, workers: int, resolution: int, seed: int = 0,
                 out: Path | None = None, progress=None) -> BenchResult:
    """Render ``frames`` frames into ``out`` (a temporary folder by default), sampling memory.

    ``out`` must be new or empty (its lock aside): the bench times a render from scratch, so it
    neither resumes a dataset there nor replaces one; raises :class:`armstrike.UserError`
    before anything is made otherwise.
    """
    if out is not None and (names := folder_contents(out)):
        what = ("holds a dataset (dataset.json)" if "dataset.json" in names else
                f"is not empty ({', '.join(names[:4])}{' ...' if len(names) > 4 else ''})")
        raise UserError(f"{out} {what}: the bench times a render from scratch and replaces nothing; choose a new "
                        "or empty --out (or leave --out out: a temporary folder)")
    job = RenderJob(frames=frames, seed=seed, resolution=resolution)
    done = {"n": 0}
    samples: list[tuple[float, int, float]] = []
    stop = threading.Event()
    t0 = time.perf_counter()

    def on_progress(n: int, total: int) -> None:
        done["n"] = n
        if progress is not None:
            progress(n, total)

    def sampler() -> None:
        while not stop.wait(1.0):
            pids = [os.getpid(), *_children(os.getpid())]
            if done["n"] >= frames:  # the workers are shutting down
                break
            samples.append((time.perf_counter() - t0, done["n"], sum(rss_mb(p) for p in pids)))

    thread = threading.Thread(target=sampler, daemon=True)
    thread.start()
    with tempfile.TemporaryDirectory(prefix="armstrike_bench_") as tmp:
        result = render_dataset(job, out or Path(tmp) / "data", workers=workers, progress=on_progress)
    stop.set()
    thread.join()
    return BenchResult(frames, workers, resolution, result.seconds, samples)
