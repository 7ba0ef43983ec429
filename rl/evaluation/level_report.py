"""``python -m rl level-report``: a level's table with every baseline, both protocols and the
tolerance curves, in one ``report.md`` with its plots and ``metrics.json``.

Policies: random actions, the no-aim pusher (each of ``--pusher-speeds``; the table shows
the best), the scripted striker with its fitted landing model (it defines what is
feasible), and PPO (one run per seed; mean and min-max over the seeds).

Protocols:

- **ours**: PPO trained over the level's whole reset range (``--policies``), evaluated over the
  same distribution, pooled, plus the y grid;
- **the paper's Fig. 9**: PPO trained at the fixed start, ball at (``--fig9-x``, U(+-0.005))
  (``--fig9-policies``), evaluated on the y grid, ball at (``--fig9-x``, U(-y, y)).

Every condition is ``--episodes`` seeded episodes (the same starts for every policy) with a
95% Wilson interval. The perceiving columns (``--detector``) are each source (``--sources``)
under each camera model (``--calibrations``: scene, nominal, frame), the same seeds for all. The tolerance curves inject a per-episode bias
and a per-observation noise into both estimates in oracle mode (``rl.perception.config.EstimateNoise``)
and mark the detector's own error, measured in the loop against the simulator.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from armstrike import (
    UserError,
    atomic_write,
    check_at_least,
    check_choice,
    check_finite,
    check_range,
    commit,
    cpu_model,
    probe_out,
    progress,
    read_json,
    renamed,
    write_json,
)
from rl.env.core import action_space
from rl.evaluation.learners import FROM_PIXELS, learning_curves, load_run_policy, unique_label
from rl.evaluation.level_plan import (
    BEST_PUSHER,
    PIXELS,
    SCENE_ORACLE,
    LevelEnvs,
    detector_errors,
    level_plan,
    perceiving_mode,
)
from rl.evaluation.level_text import report_text
from rl.evaluation.plots import (
    plot_learning_curves,
    plot_recipe_curves,
    plot_success_curves,
    plot_success_vs_y,
)
from rl.evaluation.rollouts import Policy
from rl.perception.options import PerceptionArgs
from rl.perception.pixels import pixels_space
from rl.policies.aim_striker import LandingModel
from rl.policies.baselines import NoAimPusher, RandomPolicy
from rl.policies.format import check_spaces
from rl.registry import ENV_IDS, level_prefix, scripted_for, task_for
from rl.vec.factory import check_n_envs

FROM_PIXELS_ROW = "ppo" + FROM_PIXELS
"""Their row."""

__all__ = ["LevelReportArgs", "level_report"]

ALGO_ORDER = ("ppo", "sac", "tqc")
"""The learners' rows, in this order (PPO, the paper's, first)."""
FIG9_YS = (0.005, 0.01, 0.02, 0.05, 0.1)
"""The paper's Fig. 9 start ranges y, metres."""


@dataclass(frozen=True)
class LevelReportArgs(PerceptionArgs):
    """Evaluate every baseline and PPO on a level with both protocols; write report.md (the
    perception options set the perceiving rows, one per --calibrations)."""

    level: str = "aim"
    """The level: its short name (aim, rolling, obstacles, paper) or its ids' prefix
    (BucketStrikeAim; its -Oracle-v0 and -Detector-v0 ids are played)."""
    runs: Annotated[tuple[Path, ...], renamed("policies", "--runs")] = ()
    """PPO run folders (or checkpoints, RUN/checkpoints/ppo_N_steps.zip, or policies exported by
    `rl export`, such as rl/models/aim_ppo_s0.json) trained over the level's whole range (our
    protocol), one per seed."""
    fig9_runs: Annotated[tuple[Path, ...], renamed("fig9-policies", "--fig9-runs")] = ()
    """PPO run folders (or checkpoints) trained at the fixed start (the paper's Fig. 9
    protocol), one per seed."""
    pixels_runs: Annotated[tuple[Path, ...], renamed("pixels-policies", "--pixels-runs")] = ()
    """PPO runs trained from the frame itself (the level's -Pixels-v0 id, at --pixels-px), one per
    seed: their own row, played in pixels mode only."""
    sources: tuple[str, ...] = ("detector",)
    """With --detector: the perceiving sources, "detector" (every frame detected) and/or
    "tracker" (the frames through the 3-D ball tracker)."""
    calibrations: tuple[str, ...] = ("scene", "nominal", "frame")
    """With --detector: each perceiving row under each camera model: "scene" (calibrated from
    the frame each episode), "nominal" (the rig's, the stress case), "frame" (the exact camera)."""
    episodes: int = 300
    """Episodes per condition."""
    ys: tuple[float, ...] = FIG9_YS
    """The y grid: ball at (--fig9-x, U(-y, y)), metres."""
    fig9_x: float = 0.8
    """The ball's x on the y grid (the paper's start)."""
    pusher_speeds: tuple[float, ...] = (0.6, 0.8, 1.0)
    """Commanded push speeds of the no-aim pusher, m/s (the best is reported)."""
    tolerance_episodes: int = 100
    """Episodes per point of the tolerance curves (0: skip them)."""
    biases_mm: tuple[float, ...] = (0.0, 5.0, 10.0, 20.0, 30.0)
    """Per-episode bias on both estimates, random directions, millimetres."""
    sigmas_mm: tuple[float, ...] = (0.0, 2.0, 5.0, 10.0)
    """Per-observation noise sigma on both estimates, millimetres."""
    error_episodes: int = 100
    """Resets over which the detector's in-loop error is measured (with --detector)."""
    seed: int = 2024
    """Root seed of the evaluation episodes."""
    n_envs: int = 2
    """Envs (worker processes) per condition."""
    best: bool = False
    """Use each run's best_model.zip instead of model.zip."""
    allow_pickle: bool = False
    """Accept a run's zip with no .json beside it (not written by this rl's train), loaded with
    SB3's PPO.load, which unpickles it and so runs any code inside: only for files you trust."""
    out: Path = Path("runs/level_report")
    """Output folder."""
    target_success: float | None = 0.95
    """PPO's success target, drawn on learning.png (None: none)."""
    step_budget: int | None = 3_000_000
    """PPO's env-step budget per seed, drawn on learning.png (None: none)."""
    replot: bool = False
    """Run no episodes: draw --out's figures and report.md again from its metrics.json (after a
    change to the plots or the text), with this command's --target-success and --step-budget."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "level", level_prefix(self.level))
        if self.calibration is not None:
            raise UserError(f"--calibration {self.calibration}: the level report runs each of --calibrations: give "
                            f"--calibrations {self.calibration}")
        check_at_least("--episodes", self.episodes)
        if not self.ys or not self.pusher_speeds:
            raise UserError("--ys and --pusher-speeds: give at least one value each")
        for y in self.ys:
            check_range("--ys", y, 0)
        check_finite("--fig9-x", self.fig9_x)
        for v in self.pusher_speeds:
            check_range("--pusher-speeds", v, 0, low_open=True)
        check_at_least("--tolerance-episodes", self.tolerance_episodes, 0)
        for b in self.biases_mm:
            check_range("--biases-mm", b, 0)
        for s in self.sigmas_mm:
            check_range("--sigmas-mm", s, 0)
        check_at_least("--error-episodes", self.error_episodes)
        check_at_least("--seed", self.seed, 0)
        check_n_envs(self.n_envs)
        for source in self.sources:
            check_choice("--sources", source, ("detector", "tracker"))
        for c in self.calibrations:
            check_choice("--calibrations", c, ("scene", "nominal", "frame"))
        if self.detector is not None and not (self.sources and self.calibrations):
            raise UserError("--sources and --calibrations: give at least one each with --detector")
        if self.target_success is not None:
            check_range("--target-success", self.target_success, 0, 1)
        if self.step_budget is not None:
            check_at_least("--step-budget", self.step_budget)
        if self.pixels_runs and f"{self.level}-Pixels-v0" not in ENV_IDS:
            raise UserError(f"--pixels-policies: --level {self.level} has no -Pixels-v0 id (known: "
                            f"{', '.join(i.removesuffix('-Pixels-v0') for i in ENV_IDS if i.endswith('-Pixels-v0'))})")


def _plots(metrics: dict[str, Any], out: Path) -> None:
    plot_success_vs_y(metrics["y_grid"], out / "success_vs_y.png")
    if any(c["steps"] for c in (metrics.get("learning") or {}).values()):
        plot_learning_curves(metrics["learning"], out / "learning.png", target=metrics["args"].get("target_success"),
                             budget_steps=metrics["args"].get("step_budget"))
        groups = {g: [metrics["learning"][n] for n in names] for g, names in metrics.get("learning_groups", {}).items()}
        plot_recipe_curves(groups, out / "learning_mean.png", target=metrics["args"].get("target_success"),
                           budget_steps=metrics["args"].get("step_budget"))
        if any(c.get("eval_reward") for c in metrics["learning"].values()):
            plot_recipe_curves(groups, out / "learning_reward.png", budget_steps=metrics["args"].get("step_budget"),
                               key="eval_reward")
    tol = metrics.get("tolerance")
    if not tol:
        return
    errors = metrics.get("detector_error") or {}
    mode, err = next(iter(errors.items())) if errors else ("", {})
    marks = [(err[w]["p95_mm"], f"{mode} {w} p95 {err[w]['p95_mm']:.1f} mm") for w in ("ball", "bucket")
             if w in err and np.isfinite(err[w]["p95_mm"])]
    panels = [(label, {name: [{"x": r["mm"], **r} for r in rows] for name, rows in tol[kind].items()})
              for kind, label in (("bias", "bias on both estimates (mm)"),
                                  ("sigma", "noise sigma on both estimates (mm)"))]
    plot_success_curves(panels, out / "tolerance.png",
                        "tolerance to perception error (oracle mode plus injected error)", [marks])


def _write(metrics: dict[str, Any], out: Path) -> None:
    _plots(metrics, out)
    write_json(out / "metrics.json", metrics, indent=2, default=str)
    text = report_text(metrics)
    atomic_write(out / "report.md", text)
    print(text)
    print(f"wrote {out}/report.md, metrics.json and the figures")


def _metrics(args: LevelReportArgs, ev: LevelEnvs, results: dict[tuple[Any, ...], dict[str, Any]], modes: list[str],
             groups: dict[str, list[str]], n_fig9: int, n_pixels: int, grid: dict[str, str],
             tolerance: dict[str, str], leading: bool) -> dict[str, Any]:
    """The report's metrics from its plan's ``results`` (each condition's summary by its key)."""
    metrics: dict[str, Any] = {"level": args.level, "episodes": args.episodes, "ys": list(args.ys),
                               "args": asdict(args), "detector": args.detector, "looks_from": ev.looks_from}
    pooled: dict[str, dict[str, Any]] = {"random": {"oracle": results[("random",)]}}
    speeds = {v: results[("pusher", v)] for v in args.pusher_speeds}
    best_v = max(speeds, key=lambda v: speeds[v]["success_rate"])
    metrics["pusher_speeds"] = speeds
    pooled[f"no-aim pusher ({best_v:g} m/s)"] = {"oracle": speeds[best_v]}
    if leading:
        lead = {v: results[("leading", v)] for v in args.pusher_speeds}
        best_l = max(lead, key=lambda v: lead[v]["success_rate"])
        metrics["leading_pusher_speeds"] = lead
        pooled[f"no-aim pusher leading the ball ({best_l:g} m/s)"] = {"oracle": lead[best_l]}
    pooled["scripted striker"] = {m: results[("striker", m)] for m in modes}
    for algo, names in groups.items():
        pooled[algo] = {m: [results[(algo, m, i)] for i in range(len(names))] for m in modes}
    metrics["learners"] = [*groups, *(["ppo (Fig. 9 training)"] if n_fig9 else []),
                           *([FROM_PIXELS_ROW] if n_pixels else [])]
    if n_fig9:  # the Fig. 9 protocol's policy is judged on the y grid; pooled in oracle mode only
        pooled["ppo (Fig. 9 training)"] = {"oracle": [results[("fig9", i)] for i in range(n_fig9)]}
    if n_pixels:  # the frame itself, in pixels mode only
        pooled[FROM_PIXELS_ROW] = {PIXELS: [results[(PIXELS, i)] for i in range(n_pixels)]}
    metrics["pooled"] = pooled
    metrics["modes"] = modes + ([PIXELS] if n_pixels else [])
    if groups and args.detector:
        head = next(iter(groups))  # PPO when there is a PPO run
        o = np.mean([r["success_rate"] for r in pooled[head]["oracle"]])
        metrics["gap_points"] = {m: float(100 * (o - np.mean([r["success_rate"] for r in pooled[head][m]])))
                                 for m in ev.perceiving}
        metrics["gap_of"] = head
    label = {BEST_PUSHER: f"no-aim pusher ({best_v:g} m/s)"}
    metrics["y_grid"] = {label.get(name, name): [{"y_m": y, **results[("grid", name, j)]} for j, y in enumerate(args.ys)]
                         for name in grid}
    if args.detector:
        # the reset's read is the same whatever the source (the tracker's first estimate is the
        # detection itself): measured once per calibration, under the first source's mode
        first = {ev.specs[m].perception.calibration: m for m in reversed(ev.perceiving)}
        metrics["detector_error"] = {m: detector_errors(ev, m, args.error_episodes)
                                     for m in ev.perceiving if m in first.values()}
    if args.tolerance_episodes:
        metrics["tolerance"] = {"episodes": args.tolerance_episodes,
                                "bias": {name: [{"mm": b, **results[("bias", name, b)]} for b in args.biases_mm]
                                         for name in tolerance},
                                "sigma": {name: [{"mm": x, **results[("sigma", name, x)]} for x in args.sigmas_mm]
                                          for name in tolerance}}
    return metrics


def level_report(args: LevelReportArgs) -> int:
    """Evaluate, plot, and write ``report.md`` and ``metrics.json``; returns 0."""
    if args.replot:
        metrics = read_json(args.out / "metrics.json", missing_hint="run the level report into --out first")
        if not isinstance(metrics, dict) or "pooled" not in metrics:
            raise UserError(f"{args.out / 'metrics.json'}: not a level report's metrics: run the report again")
        # the figures' lines are this command's (a level's own target): the episodes are the report's
        metrics["args"] |= {"target_success": args.target_success, "step_budget": args.step_budget}
        _write(metrics, args.out)
        return 0
    ppo = [load_run_policy(r, args.best, args.allow_pickle) for r in args.runs]
    fig9 = [load_run_policy(r, args.best, args.allow_pickle) for r in args.fig9_runs]
    pixels = [load_run_policy(r, args.best, args.allow_pickle) for r in args.pixels_runs]
    for run, (_, info) in zip(args.pixels_runs, pixels, strict=True):
        px = info["perception"].get("pixels_px")
        if px is not None and px != args.pixels_px:
            raise UserError(f"--pixels-policies {run}: trained on {px} px frames; pass --pixels-px {px}")
    level_space = task_for(f"{args.level}-Oracle-v0").layout.space()
    for option, runs, loaded, space in (("--policies", args.runs, ppo, level_space),
                                        ("--fig9-policies", args.fig9_runs, fig9, level_space),
                                        ("--pixels-policies", args.pixels_runs, pixels,
                                         pixels_space(task_for(f"{args.level}-Oracle-v0").layout, args.pixels_px))):
        for run, (policy, _) in zip(runs, loaded, strict=True):
            check_spaces(policy, space, action_space(), f"{option} {run}",
                         f"pass policies trained on --level {args.level}" + ("'s -Pixels-v0 id" if loaded is pixels else ""))
    code = commit()  # the code this process runs, read before its hour of episodes
    probe_out(args.out)  # before the first episode: an --out that cannot be written is refused now
    modes = ["oracle"] + ([SCENE_ORACLE] if args.detector is not None else []) + [
        perceiving_mode(s, c) for s in args.sources for c in args.calibrations if args.detector is not None]
    t0 = time.perf_counter()
    ev = LevelEnvs(args, None)
    try:
        n_m, dt = ev.specs["oracle"].config.robot.action_scale_m, ev.specs["oracle"].scene.physics.control_dt_s
        layout = ev.task.layout
        striker_class, leading_class = scripted_for(ev.task.name)
        policies: dict[str, Policy] = {"random": RandomPolicy(args.seed),
                                       "striker": striker_class(n_m, dt, LandingModel.load(), layout)}
        policies |= {f"pusher {v}": NoAimPusher(n_m, dt, None, layout, speed_mps=v) for v in args.pusher_speeds}
        if leading_class is not None:  # a moving ball: the pusher that meets it, and still ignores the bucket
            policies |= {f"leading {v}": leading_class(n_m, dt, None, layout, speed_mps=v) for v in args.pusher_speeds}
        groups: dict[str, list[str]] = {}  # PPO (the paper's) first, then SAC and TQC; a row per learner
        for k, (p, info) in sorted(enumerate(ppo), key=lambda r: ALGO_ORDER.index(r[1][1]["algo"])):
            policies[f"run {k}"] = p
            groups.setdefault(info["learner"], []).append(f"run {k}")
        policies |= {f"fig9 {k}": p for k, (p, _) in enumerate(fig9)} | {f"pixels {k}": p for k, (p, _) in enumerate(pixels)}
        grid = {"scripted striker": "striker", BEST_PUSHER: BEST_PUSHER}
        for k, (_, info) in enumerate(ppo):
            grid[unique_label(f"{info['learner']} seed {info.get('seed')}", grid)] = f"run {k}"
        grid |= {f"ppo Fig. 9 training, seed {info.get('seed')}": f"fig9 {k}" for k, (_, info) in enumerate(fig9)}
        tolerance = {"scripted striker": "striker"}
        if ppo:
            k, (_, info) = min(enumerate(ppo), key=lambda r: ALGO_ORDER.index(r[1][1]["algo"]))
            tolerance[f"{info['learner']} seed {info.get('seed')}"] = f"run {k}"
        plan = level_plan(args, modes, groups, [f"fig9 {k}" for k in range(len(fig9))],
                          [f"pixels {k}" for k in range(len(pixels))], grid, tolerance, leading_class is not None)
        ev.bar = progress(total=sum(c.episodes for c in plan), desc="level report", unit="ep",
                                disable=not args.progress)
        results: dict[tuple[Any, ...], dict[str, Any]] = {}
        speeds: dict[float, dict[str, Any]] = {}
        for c in plan:
            if c.policy == BEST_PUSHER and not speeds:  # the pooled pushers have run: the best speed's
                speeds = {v: results[("pusher", v)] for v in args.pusher_speeds}
                policies[BEST_PUSHER] = policies[f"pusher {max(speeds, key=lambda v: speeds[v]['success_rate'])}"]
            results[c.key] = ev.run(c, policies[c.policy])
        metrics = _metrics(args, ev, results, modes, groups, len(fig9), len(pixels), grid, tolerance,
                           leading_class is not None)
        metrics["training"] = [info for _, info in ppo + fig9 + pixels]
        metrics["learning"], metrics["learning_groups"] = learning_curves(
            [("", [i for _, i in ppo]), (" (Fig. 9 training)", [i for _, i in fig9]), (FROM_PIXELS, [i for _, i in pixels])])
    finally:
        ev.close()
        if ev.bar is not None:
            ev.bar.close()
    metrics["provenance"] = {"cpu_model": cpu_model(), "commit": code, "cores": os.cpu_count(),
                             "wall_s": round(time.perf_counter() - t0, 1)}
    args.out.mkdir(parents=True, exist_ok=True)
    _write(metrics, args.out)
    return 0

