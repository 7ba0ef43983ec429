"""``python -m rl bench``: env steps per second in oracle mode (one core) and in detector mode.

Oracle mode runs one env in this process (one core) under two policies: uniform
random actions (125-step episodes that rarely touch the ball) and the scripted
striker (short episodes that each end in a phase 2 roll-out); resets and roll-outs
are included. Detector mode steps ``n_envs`` envs split over one worker process per
core (:class:`rl.vec_workers.WorkerVecEnv`); each worker renders its envs' frames and
detects them in one batch, as ``python -m rl train`` does.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from rl.config import EnvConfig
from rl.env import BucketStrikeEnv
from rl.perception import COLOUR
from rl.striker import ScriptedStriker
from rl.vec import child_seeds, make_vec_env, usable_cores

__all__ = ["BenchArgs", "bench", "bench_detector", "bench_oracle"]


@dataclass(frozen=True)
class BenchArgs:
    """Time the BucketStrike envs."""

    steps: int = 20_000
    """Env steps per oracle-mode measurement."""
    detector_steps: int = 1_500
    """Env steps (summed over envs) for the detector-mode measurement."""
    n_envs: int = 16
    """Envs in detector mode (split over one worker process per core)."""
    appearance: Literal["jitter", "full"] = "full"
    """Detector mode's look randomisation (see ``rl train --appearance``)."""
    detect_every: int = 1
    """Detector mode: detect at every reset and every k-th step (1: every step, the paper's)."""
    detector: str | None = None
    """Detector checkpoint; None: the built-in colour-threshold stand-in (said in the output)."""
    seed: int = 0
    """Seed of the envs and the random actions."""
    out: Path | None = None
    """Also write the figures to OUT/bench.json."""


def bench_oracle(steps: int, policy: str, seed: int = 0) -> float:
    """Oracle-mode env steps per second of one env in this process (``policy``: random or striker)."""
    env = BucketStrikeEnv(EnvConfig(source="oracle"))
    striker = ScriptedStriker(env.config.action_scale_m, env.config.control_substeps / 240.0)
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


def bench_detector(steps: int, n_envs: int, detector: str, seed: int = 0, detect_every: int = 1,
                   appearance: Literal["jitter", "full"] = "full") -> float:
    """Detector-mode env steps per second (all envs together), random actions."""
    cfg = EnvConfig(source="detector", detect_every=detect_every, appearance=appearance)
    venv = make_vec_env(cfg, n_envs, seed, "subproc", detector)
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


def bench(args: BenchArgs) -> int:
    """Print (and optionally write) the steps-per-second figures; returns 0."""
    import torch

    torch.set_num_threads(1)
    figures: dict[str, Any] = {"args": asdict(replace(args, out=str(args.out) if args.out else None))}
    figures["oracle_random_steps_per_s_per_core"] = bench_oracle(args.steps, "random", args.seed)
    print(f"oracle mode, random actions:  {figures['oracle_random_steps_per_s_per_core']:8.0f} "
          "env steps/s on one core (125-step episodes)")
    figures["oracle_striker_steps_per_s_per_core"] = bench_oracle(args.steps, "striker", args.seed)
    print(f"oracle mode, scripted striker: {figures['oracle_striker_steps_per_s_per_core']:8.0f} "
          "env steps/s on one core (short episodes, each with a phase 2 roll-out)")
    spec = args.detector if args.detector is not None else COLOUR
    figures["detector"] = spec
    figures["detector_steps_per_s"] = bench_detector(args.detector_steps, args.n_envs, spec, args.seed,
                                                     args.detect_every, args.appearance)
    what = ("the built-in colour-threshold stand-in (no --detector CKPT given, NOT the ResNet18-UNet)"
            if args.detector is None else f"detector {spec}")
    every = "every step" if args.detect_every == 1 else f"every {args.detect_every} steps and at resets"
    workers = min(args.n_envs, usable_cores())
    print(f"detector mode, {args.n_envs} envs in {workers} workers: {figures['detector_steps_per_s']:8.0f} "
          f"env steps/s with {what} in the loop (each worker renders its envs and detects their frames "
          f"in one batch, detecting {every}; appearance {args.appearance})")
    print(f"cores available: {os.cpu_count()}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        tmp = args.out / ".bench.json.tmp"
        tmp.write_text(json.dumps(figures, indent=2) + "\n")
        os.replace(tmp, args.out / "bench.json")
        print(f"wrote {args.out}/bench.json")
    return 0
