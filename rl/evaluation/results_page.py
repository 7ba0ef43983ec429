"""``python -m rl results``: the results page of ``make reproduce``, written from its stages' outputs.

One section per claim: the figure, its target, the paper's stated value where it gives one,
and the interval (Wilson's 95 % for a success rate, the seeds' range beside it). Beside the
page, ``provenance.json`` gives each figure's stage, command, commit, CPU model, cores and wall
time, from the stage's ``stage.json`` (:mod:`armstrike.stage`); the page itself names none.
A stage not run (or not finished) leaves its figures "not measured", never a number from
elsewhere.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from armstrike import UserError, atomic_write, cpu_model, write_json
from armstrike.stage import read_record
from rl.evaluation.rollouts import wilson_interval
from rl.training.run import FINE_TUNED

__all__ = ["BudgetArgs", "Figure", "ResultsArgs", "budget", "budget_rows", "figures", "results"]

PROFILES_FILE = Path(__file__).resolve().parents[2] / "reproduce.yaml"


@dataclass(frozen=True)
class ResultsArgs:
    """Write the results page of a profile's stages (``make reproduce`` runs it last)."""

    profile: str = "smoke"
    """The profile (reproduce.yaml's ``profiles``): its label heads the page."""
    root: Path = Path("runs/reproduce/smoke")
    """The profile's stage folders (runs/reproduce/PROFILE)."""
    out: Path = Path("runs/reproduce/smoke/results")
    """Where results.md and provenance.json go."""


@dataclass(frozen=True)
class Figure:
    """One figure of the page."""

    section: str
    name: str
    value: str
    target: str
    paper: str
    stage: str


def _read(path: Path) -> dict[str, Any] | None:
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def _dig(d: Any, *keys: Any) -> Any:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def _done(root: Path, stage: str) -> bool:
    rec = read_record(root / stage)
    return bool(rec and rec.get("done"))


def _rate(c: dict[str, Any] | list[dict[str, Any]] | None) -> str:
    """A success rate with its Wilson interval; a learner's seeds (a list) pooled, their range beside."""
    seeds = c if isinstance(c, list) else [c] if c else []
    seeds = [x for x in seeds if isinstance(x, dict) and x.get("episodes")]
    if not seeds:
        return "not measured"
    k, n = sum(int(x["successes"]) for x in seeds), sum(int(x["episodes"]) for x in seeds)
    low, high = wilson_interval(k, n)
    spread = "" if len(seeds) == 1 else (f"; seeds {100 * min(x['success_rate'] for x in seeds):.1f}-"
                                         f"{100 * max(x['success_rate'] for x in seeds):.1f} %")
    return f"{100 * k / n:.1f} % [{100 * low:.1f}, {100 * high:.1f}] of {n}{spread}"


def _mm(stats: dict[str, Any] | None) -> str:
    if not stats or stats.get("median") is None or stats.get("n", 0) == 0:
        return "not measured"
    return f"{stats['median']:.2f} / {stats['p95']:.2f} mm ({stats['n']} frames)"


def _detector(root: Path) -> list[Figure]:
    m = _read(root / "detector_benchmark" / "report" / "metrics.json") if _done(root, "detector_benchmark") else None
    s, st = "The detector", "detector_benchmark"
    found = _dig(m, "ball_detection", "found_rate")
    return [
        Figure(s, "mIoU on the test frames", "not measured" if m is None else f"{m['miou']:.3f}", ">= 0.95", "", st),
        Figure(s, "ball found where at least half visible",
               "not measured" if found is None else
               f"{100 * found:.1f} % of {_dig(m, 'ball_detection', 'frames_should_find')} frames", ">= 99.5 %", "", st),
        Figure(s, "ball world error on the table, median / p95",
               _mm(_dig(m, "ball_error_on_table", "unet_refined", "mm")), "<= 1.0 / 3 mm", "", st),
        Figure(s, "bucket centre, median / p95", _mm(_dig(m, "bucket_error", "unet_fit", "mm")),
               "median <= 3 mm", "", st),
    ]


def _named(learner: str) -> str:
    """A learner's figure name: ``"ppo"``, ``"ppo (warm-started from the striker)"``
    (:func:`rl.training.run.learner`'s label, how it started in brackets)."""
    algo, _, how = learner.partition(" ")
    return f"{algo} ({how})" if how else algo


def _level(root: Path, level: str, section: str, ys: bool) -> list[Figure]:
    st = f"{level}_report"
    m = _read(root / st / "report" / "metrics.json") if _done(root, st) else None
    pooled = _dig(m, "pooled") or {}
    rows = []
    for name in [n for n in pooled if n.startswith("ppo")] or ["ppo"]:
        rows.append(Figure(section, f"{_named(name)}, the level's resets, oracle",
                           _rate(_dig(pooled, name, "oracle")), ">= 98 %" if level == "aim" else "", "", st))
    for name in [n for n in pooled if not n.startswith("ppo")]:
        rows.append(Figure(section, f"{name}, the level's resets, oracle", _rate(_dig(pooled, name, "oracle")),
                           "", "", st))
    if ys:
        at = {}  # y = 0.005 m, the paper's claim; a learner's seeds together
        for name, points in (_dig(m, "y_grid") or {}).items():
            point = next((p for p in points if abs(p.get("y_m", -1) - 0.005) < 1e-9), None)
            at.setdefault(name.split(" seed ")[0], []).append(point)
        for name, points in at.items():
            ppo = name.startswith("ppo")
            rows.append(Figure(section, f"{_named(name) if ppo else name} at y = 0.005 m (Fig. 9)", _rate([p for p in points if p]),
                               ">= 90 %" if ppo else "", "above 90 %" if ppo else "", st))
    return rows


def _perception(root: Path, level: str, section: str) -> list[Figure]:
    """The report of a level's two last stages on the same episodes: each seed from the state (its
    ``{level}_oracle`` run) and then through the tracker (its ``{level}_perception`` run, a row of
    its own in the report: PPO fine-tuned through the tracker, :func:`rl.training.run.learner`)."""
    st = f"{level}_perception_report"
    m = _read(root / st / "report" / "metrics.json") if _done(root, st) else None
    learners = {n: row for n, row in (_dig(m, "pooled") or {}).items() if n.startswith("ppo")}
    rows = []
    for stage, later in (("from the state", False), ("then through the tracker", True)):
        for mode, target in (("oracle", ">= 98 %"), ("tracker (scene)", ">= 95 %, each seed >= 93 %")):
            picked = [s for n, row in learners.items() if (FINE_TUNED in n) == later for s in row.get(mode) or []]
            rows.append(Figure(section, f"ppo {stage}, the level's resets, {mode}", _rate(picked), target, "", st))
    rows.append(Figure(section, "scripted striker, the level's resets, tracker (scene)",
                       _rate(_dig(m, "pooled", "scripted striker", "tracker (scene)")), "", "", st))
    return rows


def _tracking(root: Path) -> list[Figure]:
    m = _read(root / "tracking" / "report" / "metrics.json") if _done(root, "tracking") else None
    agree = _dig(m, "outcome", "agreement")
    return [Figure("Tracking", "outcomes the tracker judges right",
                   "not measured" if agree is None else f"{100 * agree:.1f} %", ">= 99 %", "", "tracking")]


def _render(root: Path) -> list[Figure]:
    m = _read(root / "render_benchmark" / "bench" / "bench.json") if _done(root, "render_benchmark") else None
    value = "not measured" if m is None else f"{m['frames_per_s']:.1f} frames/s ({m['frames']} frames, {m['workers']} workers)"
    return [Figure("Datasets", "render speed at 128 x 128, full randomisation", value, ">= 150 frames/s", "",
                   "render_benchmark")]


def figures(root: Path) -> list[Figure]:
    """Every figure of the page, from the stage folders under ``root`` (unfinished: "not measured")."""
    return [*_render(root), *_detector(root), *_level(root, "paper", "The paper level (PPO from the state)", True),
            *_level(root, "aim", "The aim level (PPO from the state)", False),
            *_perception(root, "aim", "The aim level through the tracker (the shipped chain's last stage)"),
            *_tracking(root)]


def _label(profile: str) -> str:
    try:
        profiles = yaml.safe_load(PROFILES_FILE.read_text())["profiles"]
    except (OSError, KeyError, TypeError, yaml.YAMLError) as exc:
        raise UserError(f"{PROFILES_FILE}: cannot read its profiles ({exc})") from exc
    if profile not in profiles:
        raise UserError(f"--profile {profile!r}: not one of reproduce.yaml's ({', '.join(profiles)})")
    return str(profiles[profile]["label"])


def results(args: ResultsArgs) -> int:
    """Write OUT/results.md and OUT/provenance.json; returns 0."""
    label = _label(args.profile)
    if not args.root.is_dir():
        raise UserError(f"--root {args.root} is not a folder: run `make reproduce PROFILE={args.profile}` first")
    figs = figures(args.root)
    lines = ["# Results", "", f"*{label}.* Written by `make reproduce PROFILE={args.profile}` from its stages' "
             "outputs; each figure's stage, command, commit, CPU model and wall time are in "
             "[provenance.json](provenance.json).", ""]
    section = None
    for f in figs:
        if f.section != section:
            section = f.section
            lines += ["", f"## {section}", "", "| figure | measured [95 % interval] | target | the paper |",
                      "| --- | --- | --- | --- |"]
        lines.append(f"| {f.name} | {f.value} | {f.target or '-'} | {f.paper or '-'} |")
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out / "results.md", "\n".join(lines) + "\n")
    stages = sorted(p.parent.name for p in args.root.glob("*/stage.json"))  # the trainings' too
    write_json(args.out / "provenance.json", {
        "profile": args.profile, "label": label,
        "figures": [{"section": f.section, "figure": f.name, "value": f.value, "stage": f.stage} for f in figs],
        "stages": {s: read_record(args.root / s) for s in stages}}, indent=1)
    print(f"wrote {args.out / 'results.md'} and provenance.json ({len(figs)} figures, "
          f"{sum(f.value != 'not measured' for f in figs)} measured)")
    return 0


@dataclass(frozen=True)
class BudgetArgs:
    """Print a profile's budget table (``make reproduce`` prints it before it starts)."""

    profile: str = "smoke"
    """The profile (reproduce.yaml's ``profiles``)."""
    probe_s: float = 2.0
    """Seconds of oracle env steps that scale the unit costs to this CPU (0: no probe)."""


# Unit costs, seconds, measured on a 2-core AMD EPYC (AVX2 only, fp32), most by `make demo`'s stages:
# 4,000 frames rendered in 35 s with 2 workers; 1.2 s a batch of 32 64-px crops in `vision train`;
# 166 s for 102,400 oracle PPO steps with aim's recipe on the paper level, 930 steps/s on aim; a
# level report's episode about 0.1 s a condition; the probe's own oracle steps at about 1,650
# steps/s there (1,563, 1,649 and 2,223 in three 3-s probes: the estimate is rough, as that
# machine's speed was). The warm start's striker episode and fit step, from `config.json`'s
# warm_start wall_s of `rl train --env BucketStrikeAim-Oracle-v0 --warm-start striker
# --total-timesteps 4096 --vec dummy`, one process alone: 4.2 s with --warm-start-episodes 400
# --warm-start-updates 100, 68.2 s with 16 and 15000 (solved for the two).
# PPO through the tracker, on the AMD EPYC with AVX-512 BF16 (its 2-s probe 0.34 of the reference's
# time): 142 env steps/s alone through a 128 px detector's tracker, so about 1/48 s a step on the
# reference; its report's tracker episode (2,687 s for 7 policies' 300 episodes each, beside other
# work) about 1.3 s, left unscaled.
_UNIT_S = {"frame": 35 / 4000, "frame_epoch": 1.2 / 32, "paper_step": 166 / 102_400, "aim_step": 1 / 930,
           "report_episode": 0.1, "warm_episode": 0.0094, "warm_update": 0.00454, "tracker_step": 1 / 48,
           "tracker_episode": 1.3}
_PROBE_STEPS_PER_S = 1650.0
_STAGE_S = 12.0  # a stage's fixed cost: its processes' start, imports and a runtime's measurement (smoke: 100 s in all)
_REPORT_CONDITIONS = 8  # the pooled table's policies and modes, about


def _probe(seconds: float) -> float:
    """This CPU's oracle env steps/s on the paper level, over ``seconds`` of random actions."""
    env = gym.make("BucketStrike-Oracle-v0")
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        n += 1
        if term or trunc:
            env.reset()
    env.close()
    return n / (time.perf_counter() - t0)


def _option(args: str, name: str, default: int) -> int:
    words = args.split()
    return int(words[words.index(name) + 1]) if name in words[:-1] else default


def _warm_start_s(train_args: str) -> float:
    """A seed's warm start, seconds (``--warm-start striker``: its episodes and its fit), else 0."""
    if "--warm-start striker" not in train_args:
        return 0.0
    episodes = _option(train_args, "--warm-start-episodes", 400)
    updates = _option(train_args, "--warm-start-updates", 15_000)
    return episodes * _UNIT_S["warm_episode"] + updates * _UNIT_S["warm_update"]


def budget_rows(profile: str, scale: float = 1.0) -> list[tuple[str, str, float]]:
    """(stage, what it does, estimated hours) for each stage of ``profile`` (``scale``: this CPU's
    time over the reference CPU's)."""
    try:
        spec = yaml.safe_load(PROFILES_FILE.read_text())
        p = spec["profiles"][profile]
    except (OSError, KeyError, TypeError, yaml.YAMLError) as exc:
        raise UserError(f"--profile {profile!r}: not in {PROFILES_FILE.name}'s profiles ({exc})") from exc
    frames = p["train_frames"] + p["val_frames"] + p["test_frames"]
    rows = [("data", f"{frames:,} frames", frames * _UNIT_S["frame"]),
            ("detector", f"{p['epochs']} epochs of {p['train_frames']:,} frames",
             p["epochs"] * p["train_frames"] * _UNIT_S["frame_epoch"]),
            ("detector_benchmark", f"{p['test_frames']:,} frames", p["test_frames"] * 0.15)]
    if spec.get("finetunes"):  # the aim level's own frames and detector, for the stages through perception
        aim = p["train_frames"] + p["val_frames"]
        rows += [("aim_data", f"{aim:,} frames of the aim level", aim * _UNIT_S["frame"]),
                 ("aim_detector", f"{p['epochs']} epochs of {p['train_frames']:,} frames",
                  p["epochs"] * p["train_frames"] * _UNIT_S["frame_epoch"])]
    for name, t in spec["trainings"].items():
        if t["profile"] != profile:
            continue
        seeds = len(str(t["seeds"]).split())
        unit = _UNIT_S["aim_step" if t["level"] == "aim" else "paper_step"]
        warm = _warm_start_s(str(t["train_args"]))
        rows.append((f"oracle@{name}", f"{seeds} seed{'s' if seeds > 1 else ''} x {t['steps']:,} env steps" + (", warm-started" if warm else ""),
                     seeds * (t["steps"] * unit + warm)))
        episodes = int(str(t["report_args"]).split("--episodes ")[1].split()[0]) if "--episodes" in t["report_args"] else 300
        rows.append((f"report@{name}", f"{episodes} episodes a condition",
                     episodes * _REPORT_CONDITIONS * seeds * _UNIT_S["report_episode"]))
    for name, t in (spec.get("finetunes") or {}).items():
        if t["profile"] != profile:
            continue
        seeds = len(str(t["seeds"]).split())
        rows.append((f"perception@{name}", f"{seeds} seed{'s' if seeds > 1 else ''} x {t['steps']:,} env steps "
                     "through the tracker", seeds * t["steps"] * _UNIT_S["tracker_step"]))
        episodes = _option(str(t["report_args"]), "--episodes", 300)
        rows.append((f"perception_report@{name}", f"{episodes} episodes a condition",
                     episodes * (2 * seeds + 1) * _UNIT_S["tracker_episode"]
                     + episodes * _REPORT_CONDITIONS * seeds * _UNIT_S["report_episode"]))
    rows += [("tracking", f"{p['seq_episodes']} sequences", p["seq_episodes"] * 9.0),
             ("render_benchmark", f"{p['bench_frames']:,} frames", p["bench_frames"] * _UNIT_S["frame"] / 1.5)]
    return [(s, what, scale * (sec + _STAGE_S) / 3600) for s, what, sec in rows]


def budget(args: BudgetArgs) -> int:
    """Print the budget table; returns 0."""
    scale = 1.0
    if args.probe_s > 0:
        scale = _PROBE_STEPS_PER_S / max(_probe(args.probe_s), 1e-9)
    rows = budget_rows(args.profile, scale)
    print(f"profile {args.profile}: estimated hours on this {cpu_model()} (unit costs of a 2-core AMD EPYC, "
          f"scaled x{scale:.2f} by a {args.probe_s:.0f}-s probe of the physics)")
    print(f"  {'stage':<28} {'budget':<48} {'hours':>7} {'minutes':>8}")
    for stage, what, hours in [*rows, ("all", "", sum(h for _, _, h in rows))]:
        print(f"  {stage:<28} {what:<48} {hours:7.2f} {60 * hours:8.1f}")
    return 0
