"""The level report's ``report.md``: its tables and lines, from the metrics (:mod:`rl.evaluation.level_report`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from rl.perception.config import EstimateNoise

__all__ = ["cell", "report_text", "seeds_cell"]


def cell(r: dict[str, Any]) -> str:
    """One condition's success with its Wilson interval."""
    return f"{100 * r['success_rate']:.1f}% [{100 * r['ci_low']:.1f}, {100 * r['ci_high']:.1f}]"


def seeds_cell(rows: list[dict[str, Any]]) -> str:
    """A learner's conditions over its seeds: the mean with the min and max (one seed: :func:`cell`)."""
    rates = [100 * r["success_rate"] for r in rows]
    if len(rates) == 1:
        return cell(rows[0])
    return f"{np.mean(rates):.1f}% (min {min(rates):.1f}, max {max(rates):.1f}; {len(rates)} seeds)"


_WAYS = ("no contact", "fouled", "short", "long", "wide")


def _failure_table(pooled: dict[str, dict[str, Any]]) -> list[str]:
    """How each policy's pooled episodes failed, by mode (PPO summed over its seeds)."""
    rows = []
    for name, modes in pooled.items():
        for mode, res in modes.items():
            runs = res if isinstance(res, list) else [res]
            if not all("failures" in r for r in runs):
                continue
            n = sum(r["episodes"] for r in runs)
            f = {w: sum(r["failures"].get(w, 0) for r in runs) for w in _WAYS}
            rows.append(f"| {name} | {mode} | {n} | " + " | ".join(f"{100 * f[w] / n:.1f}%" for w in _WAYS) + " |")
    if not rows:
        return []
    return ["", "How the episodes failed (share of all episodes; short / long / wide: where the ball came "
            "to rest against the bucket, along the line from its start to the bucket; a ball that bounces off "
            "the rim usually comes to rest beyond it, so long counts those too):", "",
            "| policy | mode | episodes | " + " | ".join(_WAYS) + " |", "| --- | --- | --- |" + " --- |" * len(_WAYS),
            *rows]


def report_text(m: dict[str, Any]) -> str:
    """``report.md`` of a level report's ``metrics``."""
    a = m["args"]
    lines = [f"# {m['level']}: baselines, PPO and both protocols", "",
             f"{m['episodes']} episodes per condition, seed {a['seed']}; success with its 95% Wilson "
             "interval; PPO is the mean over its seeds with the min and max.", "",
             "## Our protocol: the level's whole reset range, pooled", ""]
    pooled = m["pooled"]
    modes = m.get("modes") or ["oracle", "detector"]  # older metrics: one detector column
    lines += ["| policy | " + " | ".join(modes) + " |", "| --- |" + " --- |" * len(modes)]
    learners = m.get("learners") or ["ppo", "ppo (Fig. 9 training)"]  # older metrics: PPO alone
    for name, row in pooled.items():
        if name in learners:
            continue
        lines.append(f"| {name} | " + " | ".join(cell(row[k]) if row.get(k) else "-" for k in modes) + " |")
    for name in learners:
        if name in pooled:
            row = pooled[name]
            lines.append(f"| {name} | " + " | ".join(seeds_cell(row[k]) if row.get(k) else "-" for k in modes) + " |")
    if "pixels" in modes:
        lines += ["", f"`pixels`: the camera's frame itself ({m['args'].get('pixels_px')} px square) beside the arm's own "
                  "slots, no detector: PPO's CNN policy learns the ball and the bucket from it."]
    if "oracle (perceiving looks)" in modes:
        lines += ["", "`oracle (perceiving looks)`: the simulator's state on the perceiving columns' scenes (their "
                  "looks, with the solid distractors): the scene's own cost, without perception's error."]
    if "pusher_speeds" in m:
        each = ", ".join(f"{float(v):g} m/s: {100 * r['success_rate']:.1f}%"  # (JSON's keys are strings)
                         for v, r in m["pusher_speeds"].items())
        lines += ["", f"No-aim pusher, each speed (oracle): {each}; the table shows the best."]
    if "leading_pusher_speeds" in m:
        each = ", ".join(f"{float(v):g} m/s: {100 * r['success_rate']:.1f}%"
                         for v, r in m["leading_pusher_speeds"].items())
        lines += ["", f"No-aim pusher leading the rolling ball (it meets the ball as the striker does, then "
                      f"pushes along +x in the ball's frame), each speed (oracle): {each}."]
    gaps = m.get("gap_points")
    if gaps is not None:
        gaps = gaps if isinstance(gaps, dict) else {"detector": gaps}
        algo, _, how = str(m.get("gap_of", "ppo")).partition(" ")  # "ppo warm-started from ...": PPO warm-started ...
        lines += ["", f"{' '.join([algo.upper(), how]).strip()} oracle minus perceiving success (mean over seeds): "
                  + ", ".join(f"{k} {v:+.1f} points" for k, v in gaps.items()) + "."]
    lines += _failure_table(pooled)
    lines += ["", f"## The y grid: ball at ({a['fig9_x']:g}, U(-y, y)), the bucket drawn as usual", "",
              "| policy | " + " | ".join(f"y = {y:g} m" for y in m["ys"]) + " |",
              "| --- |" + " --- |" * len(m["ys"])]
    for name, rows in m["y_grid"].items():
        lines.append(f"| {name} | " + " | ".join(f"{100 * r['success_rate']:.1f}%" for r in rows) + " |")
    if m.get("training"):
        lines += ["", "## How the learners were trained", ""]
        for t in m["training"]:
            start = (f", fine-tuned from {t['init_from']} ({t['init_timesteps']} steps before)"
                     if t.get("init_from") else "")
            noise = (t.get("perception") or t.get("env_config") or {}).get("noise") or {}
            noisy = _noise_words(noise)
            wall = (f"{t['wall_time_s']:.0f} s ({t['timesteps'] / t['wall_time_s']:.0f} steps/s), "
                    if t.get("wall_time_s") and t.get("timesteps") else "")
            shaping = f", reward shaping {t['shaping']}" if t.get("shaping") else ""
            where = f", on {t['cpu']} at {t['commit']}" if t.get("cpu") else ""
            lines.append(f"- `{t['run']}`: {t.get('algo', 'ppo').upper()}, {t.get('env_id')}, {t.get('timesteps')} "
                         f"env steps, {wall}seed {t.get('seed')}{shaping}{start}{noisy}{where}")
    if m.get("detector_error"):
        errors = m["detector_error"]
        if "ball" in errors:  # older metrics: one detector mode
            errors = {"detector": errors}
        lines += ["", f"## Perception in the loop ({m.get('detector')}; looks: {m.get('looks_from')})", "",
                  "Error at reset in the table plane against the simulator, each row over the same resets "
                  "(mean signed error near zero: the error is each episode's, not a bias):", "",
                  "| mode | resets | ball median / p95 | ball found | bucket median / p95 | bucket found "
                  "| mean signed ball (x, y) | mean signed bucket (x, y) |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for mode, e in errors.items():
            b, k = e["ball"], e["bucket"]
            (bx, by), (kx, ky) = b.get("mean_xy_mm", [np.nan] * 2), k.get("mean_xy_mm", [np.nan] * 2)
            lines.append(f"| {mode} | {e['resets']} | {b['median_mm']:.2f} / {b['p95_mm']:.2f} mm | {b['n']} | "
                         f"{k['median_mm']:.2f} / {k['p95_mm']:.2f} mm | {k['n']} | ({bx:+.2f}, {by:+.2f}) mm | "
                         f"({kx:+.2f}, {ky:+.2f}) mm |")
        posts = {mode: e["posts"] for mode, e in errors.items() if "posts" in e}
        if posts:
            lines += ["", "The obstacle posts read at reset (each standing post against the nearest read "
                      "within 20 mm; `vision.post_fit`):", "",
                      "| mode | posts | read | false posts | position median / p95 | radius error median |",
                      "| --- | --- | --- | --- | --- | --- |"]
            lines += [f"| {mode} | {p['n']} | {p['found']} | {p['false']} | {p['median_mm']:.2f} / "
                      f"{p['p95_mm']:.2f} mm | {p['radius_median_mm']:+.2f} mm |" for mode, p in posts.items()]
    if m.get("tolerance"):
        lines += ["", "## Tolerance to perception error (oracle mode plus injected error)", "",
                  f"{m['tolerance']['episodes']} episodes per point.", "",
                  "| policy | " + " | ".join(f"bias {b:g} mm" for b in a["biases_mm"]) + " | "
                  + " | ".join(f"sigma {s:g} mm" for s in a["sigmas_mm"]) + " |",
                  "| --- |" + " --- |" * (len(a["biases_mm"]) + len(a["sigmas_mm"]))]
        for name in m["tolerance"]["bias"]:
            cells = [f"{100 * r['success_rate']:.0f}%" for r in m["tolerance"]["bias"][name]]
            cells += [f"{100 * r['success_rate']:.0f}%" for r in m["tolerance"]["sigma"][name]]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    learning = {k: c for k, c in (m.get("learning") or {}).items() if c["steps"]}
    if learning:
        lines += ["", "## The learners through training (`learning.png`; per learner, mean and spread: "
                  "`learning_mean.png`)", "",
                  "| run | env steps logged | training success, last 200k steps | evaluations, last 4 | "
                  "their mean reward |",
                  "| --- | --- | --- | --- | --- |"]
        for name, c in learning.items():
            steps = np.asarray(c["steps"])
            last = np.asarray(c["train_success"])[steps >= steps.max() - 200_000]
            evals = ", ".join(f"{100 * e:.0f}%" for e in c["eval_success"][-4:]) or "-"
            rewards = ", ".join(f"{r:.1f}" for r in (c.get("eval_reward") or [])[-4:]) or "-"
            lines.append(f"| {name} | {c['last_step']:,} | {100 * last.mean():.1f}% | {evals} | {rewards} |")
    rewards_drawn = any(c.get("eval_reward") for c in learning.values())
    figures = ["`success_vs_y.png`"] + (["`tolerance.png`"] if m.get("tolerance") else []) + (
        ["`learning.png`", "`learning_mean.png`"] if learning else []) + (
        ["`learning_reward.png`"] if rewards_drawn else [])
    lines += ["", "Figures: " + ", ".join(figures) + ".", ""]
    return "\n".join(lines)


def _noise_words(noise: Any) -> str:
    """A training line's estimate noise (its ``perception.noise``), "" where there is none."""
    try:
        model = EstimateNoise(**noise)
    except TypeError:  # not a model this code knows: as it is
        return f"; estimate noise {noise}" if noise else ""
    return f"; estimate noise: {model.describe()}" if model.active else ""
