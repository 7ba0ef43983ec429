"""One page that joins the demo's stages: world, dataset, detector benchmark, the aim level's
shipped policies beside its baselines, policy evaluation, tracking; and the demo's checks, each
step's figure against what shows it working (:data:`CHECKS`), printed too.

It reads only the files the stages wrote (``snapshot.json``, ``dataset.json``, the
vision benchmark's ``metrics.json``, the level report's and the rl evaluation's
``metrics.json``), so it imports nothing of theirs but the level report's cell format;
every number on the page comes from those files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from armstrike import atomic_write, read_json
from rl.evaluation.level_text import cell, seeds_cell

__all__ = ["CHECKS", "Check", "ReportArgs", "demo_checks", "report"]

CHECKS = {"miou": 0.85, "ppo_detector": 0.90, "tracker_outcomes": 0.90}
"""What shows each of the demo's steps working: the detector's test-set mIoU, PPO's success
through the detector at y = :data:`CHECK_Y_M` (the paper's Fig. 9 start), the share of strike
episodes whose outcome the tracker judges right. On the aim level the shipped policy must beat
the baselines: its success interval above theirs."""
CHECK_Y_M = 0.005


@dataclass(frozen=True)
class ReportArgs:
    """Write DEMO/report.md from the outputs of the demo's stages."""

    demo: Path = Path("runs/demo")
    """The demo folder (make demo's runs/demo)."""
    dataset: Path = Path("runs/demo/data/train")
    """Training dataset folder."""
    vision: Path = Path("runs/demo/vision/benchmark")
    """Folder of `python -m vision benchmark`'s report (metrics.json)."""
    evaluation: Path = Path("runs/demo/rl/eval")
    """Folder of `python -m rl evaluate`'s report (metrics.json)."""
    level: Path | None = None
    """Folder of `python -m rl level-report`'s report on the aim level with a shipped policy
    (metrics.json; the demo's runs/demo/aim); None: no such section."""
    tracking: Path | None = None
    """Folder of `python -m vision track-benchmark`'s report (metrics.json; the demo's
    runs/demo/tracking); None: no such check."""


@dataclass(frozen=True)
class Check:
    """One of the demo's checks: the step, its figure as read, the target, and whether it holds."""

    step: str
    figure: str
    target: str
    met: bool


def _ppo_check(e: dict[str, Any]) -> Check:
    target = f">= {CHECKS['ppo_detector']:.0%} at y = {CHECK_Y_M:g} m"
    rows = e["results"].get("ppo (detector)")
    ys = [float(y) for y in e["ys"]]
    if rows is None or CHECK_Y_M not in ys:
        return Check("PPO through the detector", "not evaluated", target, False)
    r = rows[ys.index(CHECK_Y_M)]
    return Check("PPO through the detector", f"{r['success_rate']:.0%} ({r.get('successes', '?')} of "
                 f"{r.get('episodes', '?')})", target, r["success_rate"] >= CHECKS["ppo_detector"])


def _level_check(m: dict[str, Any]) -> Check:
    """The aim level's learners against its baselines (random actions, the no-aim pusher)."""
    pooled = m["pooled"]
    base = {n: r["oracle"] for n, r in pooled.items() if n == "random" or n.startswith("no-aim pusher")}
    policies = [(n, r) for n in m.get("learners") or [] for r in pooled.get(n, {}).get("oracle") or []]
    if not base or not policies:
        return Check("aim: the shipped policy beats the baselines", "not evaluated", "", False)
    top = max(base, key=lambda n: base[n]["ci_high"])
    low = min(policies, key=lambda p: p[1]["ci_low"])
    figure = f"{low[0]} {cell(low[1])} against {top} {cell(base[top])}"
    return Check("aim: the shipped policy beats the baselines", figure, "its interval above theirs",
                 low[1]["ci_low"] > base[top]["ci_high"])


def demo_checks(vision: dict[str, Any], evaluation: dict[str, Any], tracking: dict[str, Any] | None = None,
                level: dict[str, Any] | None = None) -> list[Check]:
    """The demo's checks on its stages' ``metrics.json`` (a stage not given: no check of it)."""
    checks = [Check("the detector's mIoU (test set)", f"{vision['miou']:.3f}", f">= {CHECKS['miou']}",
                    vision["miou"] >= CHECKS["miou"]), _ppo_check(evaluation)]
    if tracking is not None:
        agree, n = tracking["outcome"]["agreement"], int(tracking["episodes"])
        checks.append(Check("the tracker judges the outcomes", f"{round(agree * n)} of {n} episodes",
                            f">= {CHECKS['tracker_outcomes']:.0%}", agree >= CHECKS["tracker_outcomes"]))
    if level is not None:
        checks.append(_level_check(level))
    return checks


def _checks_section(checks: list[Check]) -> list[str]:
    lines = ["## The demo's checks", "", "| step | figure | target | |", "| --- | --- | --- | --- |"]
    lines += [f"| {c.step} | {c.figure} | {c.target} | {'met' if c.met else 'MISSED'} |" for c in checks]
    return lines + [""]


def _load(path: Path) -> dict[str, Any]:
    return read_json(path, "run the stage that writes it first (see make demo)")


def _rel(target: Path, start: Path) -> str:
    return os.path.relpath(target, start)


def _vision_section(v: dict[str, Any], folder: Path, demo: Path) -> list[str]:
    iou = v["iou"]
    lines = ["## Detector (`python -m vision benchmark`)", "",
             f"Test set `{v['data']}` ({v['frames']} frames), checkpoint `{v['checkpoint']}`.", "",
             "| " + " | ".join(iou) + " | mIoU |", "|" + " --- |" * (len(iou) + 1),
             "| " + " | ".join(f"{x:.3f}" for x in iou.values()) + f" | {v['miou']:.3f} |", ""]
    det = v["ball_detection"]
    lines.append(f"Ball found in {det['found_rate']:.1%} of the {det['frames_should_find']} frames where at "
                 f"least half of it is visible.")
    lines += ["", "| ball centre, on the table | mm median | mm p95 |", "| --- | --- | --- |"]
    for method, err in v["ball_error_on_table"].items():
        lines.append(f"| {method} | {err['mm']['median']:.2f} | {err['mm']['p95']:.2f} |")
    lines += ["", "| bucket centre | mm median | mm p95 |", "| --- | --- | --- |"]
    for method, err in v["bucket_error"].items():
        lines.append(f"| {method} | {err['mm']['median']:.2f} | {err['mm']['p95']:.2f} |")
    lines += ["", f"Full report: [{_rel(folder / 'report.md', demo)}]({_rel(folder / 'report.md', demo)})", ""]
    for png in sorted(folder.glob("*.png")):
        lines.append(f"![{png.stem}]({_rel(png, demo)})")
    return lines + [""]


def _training_line(e: dict[str, Any]) -> list[str]:
    t = e.get("training")
    if not t:
        return []
    line = f"Policy trained {t.get('timesteps')} env steps on `{t.get('env_id')}`"
    if "init_from" in t:
        line += f", starting from the policy of `{t['init_from']}` ({t['init_timesteps']} env steps before)"
    return [line + f"; {t.get('wall_time_s', float('nan')):.0f} s.", ""]


def _rl_section(e: dict[str, Any], folder: Path, demo: Path) -> list[str]:
    ys = e["ys"]
    lines = ["## Policy (`python -m rl evaluate`, the paper's Fig. 9 protocol)", "",
             f"{e['episodes_per_condition']} episodes per condition; success rate (95% Wilson interval).", "",
             *_training_line(e),
             "| policy | " + " | ".join(f"y = {y:g} m" for y in ys) + " |", "|" + " --- |" * (len(ys) + 1)]
    for name, rows in e["results"].items():
        cells = [f"{r['success_rate']:.0%} ({r['ci_low']:.0%}-{r['ci_high']:.0%})" for r in rows]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", f"Full report: [{_rel(folder / 'report.md', demo)}]({_rel(folder / 'report.md', demo)})", ""]
    for png in sorted(folder.glob("*.png")):
        lines.append(f"![{png.stem}]({_rel(png, demo)})")
    gif = folder / "rollout.gif"
    if gif.exists():
        lines.append(f"![rollout]({_rel(gif, demo)})")
    return lines + [""]


def _level_section(m: dict[str, Any], folder: Path, demo: Path) -> list[str]:
    """The level report's pooled table (oracle mode): the baselines and the shipped policies."""
    learners = m.get("learners") or []
    lines = ["## The `aim` level: shipped policies beside the baselines (`python -m rl level-report`)", "",
             f"{m['episodes']} episodes over the level's resets, seed {m['args']['seed']}, oracle mode; success "
             "rate with its 95% Wilson interval (a learner: the mean over its policies).", "",
             "| policy | oracle |", "| --- | --- |"]
    for name, row in m["pooled"].items():
        if row.get("oracle"):
            lines.append(f"| {name} | {seeds_cell(row['oracle']) if name in learners else cell(row['oracle'])} |")
    for t in m.get("training") or []:
        before = int(t.get("init_timesteps") or 0)
        steps = (f"{before + int(t.get('timesteps') or 0):,} env steps ({before:,} before its last fine-tuning, "
                 f"from `{t.get('init_from')}`)" if before else f"{int(t.get('timesteps') or 0):,} env steps")
        lines.append(f"\nPolicy `{t['run']}`: {t.get('algo', 'ppo').upper()}, trained {steps} "
                     f"on `{t.get('env_id')}`, seed {t.get('seed')}.")
    return lines + ["", f"Full report: [{_rel(folder / 'report.md', demo)}]({_rel(folder / 'report.md', demo)})", ""]


def report(args: ReportArgs) -> int:
    """Write the demo's report page and print where it went."""
    demo = args.demo
    manifest = _load(args.dataset / "dataset.json")
    vision = _load(args.vision / "metrics.json")
    evaluation = _load(args.evaluation / "metrics.json")
    level = _load(args.level / "metrics.json") if args.level is not None else None
    tracking = _load(args.tracking / "metrics.json") if args.tracking is not None else None
    checks = demo_checks(vision, evaluation, tracking, level)
    lines = ["# armstrike demo report", "",
             "Every number below was read from the files the demo's commands wrote (`make demo`).", "",
             *_checks_section(checks)]
    if (demo / "arm.png").exists():
        lines += ["## The world (`python -m sim snapshot`)", "", "![arm](arm.png)", ""]
    balance = ", ".join(f"{k} {v:.2%}" for k, v in manifest["class_fraction"].items())
    lines += ["## Training data (`python -m datagen render`)", "",
              f"`{args.dataset}`: {manifest['frames']} frames at {manifest['resolution']} px, seed "
              f"{manifest['seed']}, preset `{manifest['config']['preset']}`; class balance: {balance}.", ""]
    sheet = args.dataset.parent / "train_sheet.png"
    if sheet.exists():
        lines += [f"![contact sheet]({_rel(sheet, demo)})", ""]
    lines += _vision_section(vision, args.vision, demo)
    if level is not None and args.level is not None:
        lines += _level_section(level, args.level, demo)
    lines += _rl_section(evaluation, args.evaluation, demo)
    if args.tracking is not None:
        page = _rel(args.tracking / "report.md", demo)
        lines += ["## Tracking (`python -m vision track-benchmark`)", "", f"Full report: [{page}]({page})", ""]
    out = demo / "report.md"
    atomic_write(out, "\n".join(lines) + "\n")
    print(f"demo report: {out}")
    for c in checks:
        print(f"  {'met   ' if c.met else 'MISSED'} {c.step}: {c.figure} (target {c.target})")
    return 0
