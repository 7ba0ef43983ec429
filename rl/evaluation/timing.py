"""The measurements of ``python -m rl benchmark``: env steps per second in oracle, detector and tracker mode.

Oracle mode runs one env in this process (one core) under two policies: uniform random
actions (125-step episodes that rarely touch the ball) and the scripted striker (short
episodes that each end in a phase 2 roll-out); resets and roll-outs are included. Detector
mode steps ``n_envs`` envs the way ``python -m rl train`` does (``vec="pool"``: one worker
process per core, each rendering its chunk of envs and detecting their frames in one batch).
"""

from __future__ import annotations

import cProfile
import time
from typing import Any

import numpy as np

from rl.env.config import EnvConfig
from rl.env.core import BucketStrikeEnv
from rl.perception.config import PerceptionConfig
from rl.perception.detectors import DetectorSpec
from rl.policies.striker import ScriptedStriker
from rl.spec import resolve_spec
from rl.vec.factory import VecKind, child_seeds, make_vec_env

__all__ = ["bench_detector", "bench_oracle", "bench_tracker", "bench_tracking_step"]


def bench_oracle(steps: int, policy: str, seed: int = 0) -> float:
    """Oracle-mode env steps per second of one env in this process (``policy``: random or striker)."""
    env = BucketStrikeEnv(EnvConfig())  # the oracle's observation: no perception wrapper
    striker = ScriptedStriker.for_env(env)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    try:
        obs, _ = env.reset(seed=seed)
        t0 = time.perf_counter()
        for _ in range(steps):
            a = striker.act(obs) if policy == "striker" else rng.uniform(-1, 1, 3).astype(np.float32)
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                obs, _ = env.reset()
        return steps / (time.perf_counter() - t0)
    finally:
        env.close()


def bench_detector(steps: int, n_envs: int, detector: str | DetectorSpec, seed: int = 0, detect_every: int = 1,
                   appearance: str | None = "full", vec: VecKind = "pool", backend: str = "torch",
                   overrides: dict[str, Any] | None = None) -> float:
    """Detector-mode env steps per second (all envs together), random actions; ``overrides``: more
    :class:`~rl.perception.config.PerceptionConfig` fields (the camera model, the latency)."""
    seeing = PerceptionConfig(source="detector", detect_every=detect_every, detector_backend=backend,
                              **(overrides or {}))
    venv = make_vec_env(resolve_spec(EnvConfig(appearance=appearance), detector, perception=seeing), n_envs, seed, vec)
    rng = np.random.default_rng(np.random.SeedSequence(child_seeds(seed, 1)[0]))
    try:
        venv.reset()
        for _ in range(5):  # warm up the workers
            venv.step(rng.uniform(-1, 1, (n_envs, 3)).astype(np.float32))
        n_steps = max(steps // n_envs, 1)
        t0 = time.perf_counter()
        for _ in range(n_steps):
            venv.step(rng.uniform(-1, 1, (n_envs, 3)).astype(np.float32))
        return n_steps * n_envs / (time.perf_counter() - t0)
    finally:
        venv.close()


def bench_tracker(n_envs: int, detector: str | DetectorSpec, window_px: int, seed: int = 0, vec: VecKind = "pool",
                  backend: str = "torch", steps_per_env: int = 50, window_detector: str | None = None,
                  source: str = "Tracker", profiler: cProfile.Profile | None = None,
                  overrides: dict[str, Any] | None = None) -> tuple[float, float]:
    """Tracker mode on a moving ball (``BucketStrikeAim-Tracker-v0``): each env's ball starts at
    y = -0.12 m rolling at 0.3 m/s across the view, the arm still; every step rendered and
    detected (a window once locked, unless ``window_px`` is 0; segmented by ``window_detector``
    if given). ``source="Oracle"`` steps the same envs without perception. Returns env
    steps/s (all envs together) and the share of steps that rendered only a window.
    ``profiler`` (a :class:`cProfile.Profile`), if given, runs over the timed steps only;
    ``overrides``: more :class:`~rl.perception.config.PerceptionConfig` fields of the perceiving envs (the native reads')."""
    more = (overrides or {}) if source != "Oracle" else {}
    spec = resolve_spec(f"BucketStrikeAim-{source}-v0", detector, window_px=window_px, detector_backend=backend,
                        window_detector=window_detector, **more)
    venv = make_vec_env(spec, n_envs, seed, vec)
    try:
        venv.env_method("schedule", [seed + 1 + i for i in range(n_envs)],
                        {"ball_y_m": -0.12, "ball_velocity_xyz": (0.0, 0.3, 0.0)})
        venv.reset()
        still = np.zeros((n_envs, 3), np.float32)
        for _ in range(3):  # the network's first calls trace and freeze it
            venv.step(still)
        windowed, t0 = 0, time.perf_counter()
        if profiler is not None:
            profiler.enable()
        try:
            for _ in range(steps_per_env):
                infos = venv.step(still)[3]
                windowed += sum(bool(i.get("window")) for i in infos)
        finally:
            if profiler is not None:
                profiler.disable()
        return steps_per_env * n_envs / (time.perf_counter() - t0), windowed / (steps_per_env * n_envs)
    finally:
        venv.close()


def bench_tracking_step(n_envs: int, detector: str | DetectorSpec, window_px: int, seed: int = 0, backend: str = "torch",
                        window_detector: str | None = None, repeats: int = 3,
                        overrides: dict[str, Any] | None = None) -> tuple[float, float]:
    """The tracking step's cost (render the window, detect, filter) per frame on one core, in ms:
    ``n_envs`` tracker-mode envs in this process (one batch, as one worker of ``--vec pool``
    runs its chunk) less the same envs in oracle mode, which step the same physics and
    observe nothing; the best of ``repeats`` of each. Returns the ms and the windowed share."""
    tracker = [bench_tracker(n_envs, detector, window_px, seed, "dummy", backend,
                             window_detector=window_detector, overrides=overrides) for _ in range(repeats)]
    oracle = max(bench_tracker(n_envs, detector, window_px, seed, "dummy", source="Oracle")[0]
                 for _ in range(repeats))
    best = max(tracker)
    return 1e3 * (1.0 / best[0] - 1.0 / oracle), best[1]
