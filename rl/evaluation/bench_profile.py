"""``python -m rl benchmark --tracker --profile``: where a tracker-mode step's time goes.

The same envs as :func:`rl.evaluation.timing.bench_tracker` (a rolling ball, every step rendered and
detected, ``n_envs`` envs in this process, one core) stepped under :mod:`cProfile`; the
stages are the cumulative times of the functions that do them, per frame. cProfile's own
overhead falls mostly on the many small Python calls (the share "the rest": the vector env,
the observation, the filter's bookkeeping), so the stages' sum is more than an unprofiled
step's; the unprofiled rate of the same envs is reported beside them.
"""

from __future__ import annotations

import cProfile
import io
import pstats
from pathlib import Path
from typing import Any

from armstrike import atomic_write
from rl.evaluation.timing import bench_tracker

__all__ = ["STAGES", "nested_stages", "profile_tracking_step", "stage_times"]

# stage name -> (the end of the function's file name, the function's name); the functions
# do not nest inside one another, so the stages add up
STAGES: dict[str, tuple[str, str]] = {
    "render (TinyRenderer)": ("sim/compositor.py", "render"),  # sim.WindowRenderer, as the env renders
    "network (input, forward, softmax)": ("vision/detector.py", "_segment"),
    "silhouette geometry": ("vision/frame_geometry.py", "analyse_frame"),
    "tracker filter": ("vision/tracking/tracker.py", "update"),
    "physics (sim.World.step)": ("sim/world.py", "step"),
}


def _stage_of(key: tuple[str, int, str]) -> str | None:
    """The :data:`STAGES` entry a profiler key ``(file, line, function)`` is, if any."""
    for stage, (suffix, name) in STAGES.items():
        if key[0].replace("\\", "/").endswith(suffix) and key[2] == name:
            return stage
    return None


def stage_times(stats: pstats.Stats, frames: int) -> dict[str, float]:
    """Each :data:`STAGES` function's cumulative time in ``stats``, ms per frame."""
    raw: dict[tuple[str, int, str], tuple[Any, ...]] = stats.stats  # type: ignore[attr-defined]
    out = dict.fromkeys(STAGES, 0.0)
    for key, (_cc, _nc, _tt, cum, _callers) in raw.items():
        stage = _stage_of(key)
        if stage is not None:
            out[stage] += 1e3 * cum / frames
    return out


def profile_tracking_step(n_envs: int, detector: str, window_px: int, seed: int = 0, backend: str = "torch",
                          window_detector: str | None = None, steps_per_env: int = 100,
                          out: Path | None = None, name: str = "profile.txt",
                          overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Profile ``steps_per_env`` tracker-mode steps of ``n_envs`` envs in this process.

    Returns ``{"stages_ms": {stage: ms per frame}, "profiled_ms": ms per frame under the
    profiler, "unprofiled_ms": the same without it, "windowed_share": ...}``; with ``out``
    also writes ``out/name`` (the 40 functions of largest cumulative time).
    """
    rate, share = bench_tracker(n_envs, detector, window_px, seed, "dummy", backend,
                                steps_per_env=steps_per_env, window_detector=window_detector, overrides=overrides)
    profiler = cProfile.Profile()
    prof_rate, _ = bench_tracker(n_envs, detector, window_px, seed, "dummy", backend,
                                 steps_per_env=steps_per_env, window_detector=window_detector,
                                 profiler=profiler, overrides=overrides)
    stats = pstats.Stats(profiler)
    frames = steps_per_env * n_envs
    result = {"stages_ms": stage_times(stats, frames), "profiled_ms": 1e3 / prof_rate,
              "unprofiled_ms": 1e3 / rate, "windowed_share": share, "n_envs": n_envs, "frames": frames}
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        text = io.StringIO()
        pstats.Stats(profiler, stream=text).sort_stats("cumulative").print_stats(40)
        atomic_write(out / name, text.getvalue())
    return result | {"nested_stages": nested_stages(stats)}


def nested_stages(stats: pstats.Stats) -> list[tuple[str, str]]:
    """Pairs ``(inner, outer)`` of :data:`STAGES` whose functions nest (the inner one called,
    directly or not, from the outer one) in ``stats``; empty when the stages add up."""
    raw: dict[tuple[str, int, str], tuple[Any, ...]] = stats.stats  # type: ignore[attr-defined]
    pairs = set()
    for key in raw:
        inner = _stage_of(key)
        if inner is None:
            continue
        seen, todo = {key}, list(raw[key][4])
        while todo:
            caller = todo.pop()
            if caller in seen or caller not in raw:
                continue
            seen.add(caller)
            outer = _stage_of(caller)
            if outer is not None and outer != inner:
                pairs.add((inner, outer))
            todo.extend(raw[caller][4])
    return sorted(pairs)
