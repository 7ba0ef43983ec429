"""The level report's plan: every condition it runs, built once before the first episode, each
seeded from a named stream; and the envs that run them (:class:`LevelEnvs`).

A condition is one policy in one mode for a number of seeded episodes (:class:`Condition`).
:func:`level_plan` lists them all, in the order they run: the pooled table (random actions, the
no-aim pushers, the striker, each learner in each mode, the Fig. 9 and from-pixels runs), the
y grid, then the tolerance curves. The report's progress total is the plan's episodes. Its
seeds come from :data:`SEED_STREAMS`, so two reports on the same ``--seed`` play the same starts
whatever else they hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rl.evaluation.evaluate import summarise
from rl.evaluation.rollouts import Policy, run_episodes
from rl.perception.config import EstimateNoise
from rl.registry import task_for
from rl.spec import RunSpec, resolve_spec
from rl.vec.factory import make_env, make_vec_env
from vision.post_fit import post_errors

__all__ = ["BEST_PUSHER", "NO_NOISE", "PIXELS", "SCENE_ORACLE", "SEED_STREAMS", "Condition", "LevelEnvs",
           "detector_errors", "level_plan", "perceiving_mode"]

NO_NOISE = EstimateNoise()
"""The estimates as the source gives them."""
SCENE_ORACLE = "oracle (perceiving looks)"
"""With --detector, the column of the simulator's state on the perceiving columns' scenes (their
looks: textures, light, camera, the solid distractors): what the scene costs without perception."""
PIXELS = "pixels"
"""The from-pixels runs' mode: the frame itself."""
BEST_PUSHER = "best no-aim pusher"
"""The y grid's pusher: the speed that did best in the pooled table (known once it ran)."""

SEED_STREAMS = {"level": 0, "y grid": 1000, "tolerance": 7_000, "reset errors": 50_000}
"""Each stream's offset from ``--seed``: the pooled table's episodes (every policy in every mode
on the same starts); the y grid's (its ``j``-th y: ``(j + 1)`` times the offset); the tolerance
curves' (every bias and sigma on the same starts); and the resets at which the detector's error
is read (:func:`detector_errors`)."""


def perceiving_mode(source: str, calibration: str) -> str:
    """A perceiving row's name: its source and its camera model."""
    return f"{source} ({calibration})"


@dataclass(frozen=True)
class Condition:
    """One condition: ``policy`` (a name the report's policies hold, or :data:`BEST_PUSHER`) in
    ``mode`` for ``episodes`` episodes from its stream's seeds, its summary kept under ``key``."""

    key: tuple[Any, ...]
    policy: str
    mode: str
    episodes: int
    stream: str = "level"
    index: int = 0
    """Its place in the stream (the y grid's y)."""
    options: dict[str, Any] | None = None
    noise: EstimateNoise = NO_NOISE

    @property
    def seed_offset(self) -> int:
        """Its episodes' offset from ``--seed`` (:data:`SEED_STREAMS`)."""
        base = SEED_STREAMS[self.stream]
        return base * (self.index + 1) if self.stream == "y grid" else base


def level_plan(args: Any, modes: list[str], learners: dict[str, list[str]], fig9: list[str], pixels: list[str],
               grid: dict[str, str], tolerance: dict[str, str], leading: bool) -> list[Condition]:
    """Every condition of a report of ``args`` (its ``LevelReportArgs``), in order.

    Args:
        modes: the pooled table's modes (oracle, the scene's control, each perceiving row).
        learners: each learner's policies' names (PPO first), played in every mode.
        fig9: the Fig. 9 training's policies, pooled in oracle mode only.
        pixels: the from-pixels policies, in pixels mode only.
        grid: the policies on the y grid (oracle mode), by their rows' labels.
        tolerance: the policies of the tolerance curves (oracle mode, injected error), by their
            curves' labels.
        leading: the level's ball moves: its pusher that leads it too.
    """
    n = args.episodes
    plan = [Condition(("random",), "random", "oracle", n)]
    plan += [Condition(("pusher", v), f"pusher {v}", "oracle", n) for v in args.pusher_speeds]
    if leading:
        plan += [Condition(("leading", v), f"leading {v}", "oracle", n) for v in args.pusher_speeds]
    plan += [Condition(("striker", m), "striker", m, n) for m in modes]
    for algo, names in learners.items():
        plan += [Condition((algo, m, i), name, m, n) for m in modes for i, name in enumerate(names)]
    plan += [Condition(("fig9", i), name, "oracle", n) for i, name in enumerate(fig9)]
    plan += [Condition((PIXELS, i), name, PIXELS, n) for i, name in enumerate(pixels)]
    for label, name in grid.items():
        plan += [Condition(("grid", label, j), name, "oracle", n, "y grid", j,
                           {"ball_x_m": args.fig9_x, "ball_y_range_m": y}) for j, y in enumerate(args.ys)]
    if args.tolerance_episodes:
        k = args.tolerance_episodes
        for label, name in tolerance.items():
            plan += [Condition(("bias", label, b), name, "oracle", k, "tolerance",
                               noise=EstimateNoise(ball_bias_m=b / 1000, bucket_bias_m=b / 1000))
                     for b in args.biases_mm]
            plan += [Condition(("sigma", label, s), name, "oracle", k, "tolerance",
                               noise=EstimateNoise(ball_sigma_m=s / 1000, bucket_sigma_m=s / 1000))
                     for s in args.sigmas_mm]
    return plan


class LevelEnvs:
    """The report's specs, one per mode, and one vector env per (mode, noise), reused across
    the conditions that play in it (:meth:`run`)."""

    def __init__(self, args: Any, bar: Any) -> None:
        self.args, self.bar = args, bar
        oracle_id = f"{args.level}-Oracle-v0"
        self.task = task_for(oracle_id)
        self.specs: dict[str, RunSpec] = {"oracle": resolve_spec(oracle_id, latency_frames=args.latency_frames)}
        if args.detector is not None:
            for source in args.sources:
                for c in args.calibrations:
                    self.specs[perceiving_mode(source, c)] = resolve_spec(
                        f"{args.level}-{source.title()}-v0", args.detector, **args.overrides(), calibration=c)
        self.perceiving = [m for m in self.specs if m != "oracle"]
        self.looks_from = self.specs[self.perceiving[0]].looks_from if self.perceiving else None
        if self.perceiving:  # the control: the perceiving scenes (looks, solid distractors), no perception
            self.specs[SCENE_ORACLE] = resolve_spec(oracle_id, looks=self.specs[self.perceiving[0]].looks,
                                                    latency_frames=args.latency_frames)
        if args.pixels_runs:  # the frame itself: the from-pixels policies' only mode
            self.specs[PIXELS] = resolve_spec(f"{args.level}-Pixels-v0", pixels_px=args.pixels_px)
        self._venvs: dict[tuple[str, EstimateNoise], Any] = {}

    def venv(self, mode: str, noise: EstimateNoise = NO_NOISE) -> Any:
        key = (mode, noise)
        if key not in self._venvs:
            spec = self.specs[mode]
            spec = replace(spec, perception=replace(spec.perception, noise=noise))
            self._venvs[key] = make_vec_env(spec, self.args.n_envs, self.args.seed,
                                            "pool" if self.args.n_envs > 1 else "dummy")
        return self._venvs[key]

    def run(self, c: Condition, policy: Policy) -> dict[str, Any]:
        """Play condition ``c`` with ``policy``: its summary, failures included."""
        res = run_episodes(self.venv(c.mode, c.noise), policy, c.episodes, self.args.seed + c.seed_offset,
                           c.options, self.bar)
        if c.noise.active:  # one use per noise level: free its workers
            self._venvs.pop((c.mode, c.noise)).close()
        return summarise(res, self.specs["oracle"].scene.bucket.inner_half_extent)

    def close(self) -> None:
        for v in self._venvs.values():
            v.close()
        self._venvs.clear()


def detector_errors(ev: LevelEnvs, mode: str, n: int) -> dict[str, Any]:
    """The perception's in-loop error at reset (its calibration and all), against the truth, over
    ``n`` resets of the ``"reset errors"`` stream."""
    spec = ev.specs[mode]
    env = make_env(replace(spec, detector=replace(spec.detector, device="cpu")))  # type: ignore[arg-type]
    base, layout = env.unwrapped, ev.task.layout
    ball, bucket, posts, false_posts, n_posts = [], [], [], 0, 0
    try:
        for k in range(n):
            obs, info = env.reset(seed=ev.args.seed + SEED_STREAMS["reset errors"] + k)
            truth_ball, truth_bucket, _ = base.truth()  # type: ignore[attr-defined]
            if info["ball_found"]:
                ball.append(1000 * (obs[layout.ball] - truth_ball)[:2])
            if info["bucket_found"]:
                bucket.append(1000 * (obs[layout.bucket] - truth_bucket)[:2])
            if layout.obstacles is not None:  # the posts read at reset against the standing ones
                truth = [tuple(p[:3]) for p in layout.posts(base.task.own_slots(obs.copy()))]  # type: ignore[attr-defined]
                matched, false = post_errors(tuple(tuple(p[:3]) for p in layout.posts(obs)), truth)
                posts, false_posts, n_posts = posts + matched, false_posts + false, n_posts + len(truth)
    finally:
        env.close()

    def stats(e: list[np.ndarray]) -> dict[str, Any]:
        a = np.asarray(e, dtype=float).reshape(-1, 2)
        d = np.linalg.norm(a, axis=1)
        return {"n": int(len(a)), "median_mm": float(np.median(d)) if len(a) else math.nan,
                "p95_mm": float(np.percentile(d, 95)) if len(a) else math.nan,
                "mean_xy_mm": a.mean(axis=0).tolist() if len(a) else [math.nan, math.nan]}

    out = {"resets": n, "ball": stats(ball), "bucket": stats(bucket)}
    if layout.obstacles is not None:
        pos, rad = np.array([e[0] for e in posts]), np.array([e[1] for e in posts])
        out["posts"] = {"n": n_posts, "found": len(posts), "false": false_posts,
                        "median_mm": float(np.median(pos)) if len(pos) else math.nan,
                        "p95_mm": float(np.percentile(pos, 95)) if len(pos) else math.nan,
                        "radius_median_mm": float(np.median(rad)) if len(rad) else math.nan}
    return out
