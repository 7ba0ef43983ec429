"""``python -m rl scenes``: the scripted striker and policies on named resets of a level, through
detector mode with each jump gate.

A level report pools hundreds of episodes; the scenes perception reads worst are a handful of
them (on ``obstacles``: a ball of the table's colour, a shadow's edge across it), and a change
that matters there is lost in the pool. This plays each named reset (``--seeds``, the seeds
``fit-noise``'s ``worst_episodes`` name) and, with ``--scan N``, the ``--worst`` of N resets from
``--scan-seed`` (the largest ball read error at rest as the striker drives them, no gate: the
scenes of that kind), once per policy and per gate (``--gates``, metres; 0: no gate,
:attr:`rl.perception.config.PerceptionConfig.jump_gate_m`). It writes ``scenes.json`` and
``scenes.md``: each episode's outcome, the ball's largest read error at rest, and the reads the
gate held back.
"""

from __future__ import annotations

import shlex
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import (
    UserError,
    atomic_write,
    check_at_least,
    check_range,
    commit,
    cpu_model,
    probe_out,
    progress,
    write_json,
)
from rl.env.core import action_space
from rl.evaluation.learners import load_run_policy
from rl.evaluation.rollouts import EpisodeResult
from rl.perception.config import JUMP_M
from rl.perception.core import LastEstimateFilter
from rl.perception.options import PerceptionArgs
from rl.policies.aim_striker import LandingModel
from rl.policies.format import check_spaces
from rl.registry import ENV_IDS, level_prefix, scripted_for, task_for
from rl.spec import resolve_spec
from rl.vec.factory import make_env

__all__ = ["ScenesArgs", "scenes"]

AT_REST_MPS = 1e-3
"""A ball slower than this is at rest: its read errors count (a rolling ball's are the tracker's)."""


@dataclass(frozen=True)
class ScenesArgs(PerceptionArgs):
    """Play the scripted striker (and --policies) on named resets of a level in detector mode,
    once per jump gate; write each episode's outcome and the ball's read errors."""

    level: str = "obstacles"
    """The level: its short name (aim, obstacles, paper) or its ids' prefix (its -Detector-v0 id
    is played)."""
    seeds: tuple[int, ...] = ()
    """Reset seeds to play (env.reset(seed=...); fit-noise's worst_episodes name them)."""
    scan: int = 0
    """Also drive this many resets from --scan-seed with the striker, no gate, and play the
    --worst of them by the ball's largest read error at rest (0: --seeds only)."""
    scan_seed: int = 60_000
    """The first reset seed of the scan (fit-noise's episodes start there)."""
    worst: int = 3
    """With --scan: the scanned resets to play."""
    policies: tuple[Path, ...] = ()
    """Policies to play beside the striker: exported files (rl/models/obstacles_ppo_s0.json),
    run folders or their checkpoints."""
    gates: tuple[float, ...] = (0.0, JUMP_M)
    """The jump gates to play each scene with, metres (0: none)."""
    allow_pickle: bool = False
    """Accept a policy zip with no .json beside it (SB3's PPO.load unpickles it: trusted files only)."""
    out: Path = Path("runs/scenes")
    """The folder to write scenes.json and scenes.md to."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "level", level_prefix(self.level))
        if self.detector is None:
            raise UserError("scenes needs --detector: a vision checkpoint folder (or \"colour\") to read the scenes with")
        if self.jump_gate_m != PerceptionArgs.jump_gate_m:
            raise UserError("--jump-gate-m: scenes plays each of --gates; give the gates there")
        if f"{self.level}-Detector-v0" not in ENV_IDS:
            raise UserError(f"--level {self.level}: no id {self.level}-Detector-v0 (known: "
                            f"{', '.join(i[:-len('-Detector-v0')] for i in ENV_IDS if i.endswith('-Detector-v0'))})")
        if not self.seeds and not self.scan:
            raise UserError("give the resets to play: --seeds S [S ...], or --scan N to find the worst read of N")
        for s in self.seeds:
            check_at_least("--seeds", s, 0)
        check_at_least("--scan", self.scan, 0, hint="or 0: --seeds only")
        check_at_least("--scan-seed", self.scan_seed, 0)
        check_at_least("--worst", self.worst, 1)
        if not self.gates:
            raise UserError("--gates: give at least one jump gate, metres (0: none)")
        for g in self.gates:
            check_range("--gates", g, 0.0, 1.0, hint="metres; 0: no gate")


def _filters(env: Any) -> list[LastEstimateFilter]:
    """The detector-mode filters of ``env``'s perception (one: a batch of one)."""
    while env is not None:
        perception = getattr(env, "perception", None)
        if perception is not None:
            return list(perception.filters)
        env = getattr(env, "env", None)
    raise RuntimeError("no perception found under the env")


def play(env: Any, policy: Any, seed: int) -> dict[str, Any]:
    """One episode of ``policy`` (SB3's ``predict``) in ``env`` (a perceiving single env) from
    ``env.reset(seed=seed)``: its outcome, and the ball's read errors at rest (millimetres)."""
    base, layout = env.unwrapped, env.unwrapped.task.layout
    obs, info = env.reset(seed=seed)
    errors: list[float] = []
    reward, done, reads, frames = 0.0, False, 0, 0
    while True:
        truth_ball, _, velocity = base.truth()
        reads, frames = reads + bool(info["ball_found"]), frames + 1
        if info["ball_found"] and float(np.linalg.norm(velocity)) < AT_REST_MPS:
            errors.append(1e3 * float(np.linalg.norm((obs[layout.ball] - truth_ball)[:2])))
        if done:
            break
        actions, _ = policy.predict(obs[None], deterministic=True)
        obs, r, terminated, truncated, info = env.step(np.asarray(actions)[0])
        reward, done = reward + float(r), terminated or truncated
    result = EpisodeResult(
        success=bool(info["is_success"]), contact=bool(info["contact"]), reward=reward, steps=int(info["steps"]),
        ball_start_y_m=float(info["ball_start_xyz"][1]), ball_final_xyz=tuple(map(float, info["ball_final_xyz"])),
        detector_misses=0, fouled=bool(info.get("fouled", False)),
        ball_start_xyz=tuple(map(float, info["ball_start_xyz"])),
        bucket_xyz=tuple(map(float, info["bucket_xyz"])) if "bucket_xyz" in info else None)
    held = sum(f.held for f in _filters(env))
    return {"seed": seed, "success": result.success,
            "outcome": result.failure(base.scene.bucket.inner_half_extent) or "success",
            "steps": result.steps, "reward": round(reward, 4), "ball_reads": reads, "frames": frames,
            "held": int(held),
            "ball_error_max_mm": round(max(errors), 2) if errors else None,
            "ball_error_median_mm": round(float(np.median(errors)), 2) if errors else None}


def _scan(args: ScenesArgs, env: Any, striker: Any, bar: Any) -> list[dict[str, Any]]:
    """The ``--scan`` resets driven by the striker with no gate, each with its ball's largest
    read error, worst first."""
    rows = []
    for k in range(args.scan):
        rows.append(play(env, striker, args.scan_seed + k))
        bar.update()
    return sorted(rows, key=lambda r: -(r["ball_error_max_mm"] or 0.0))


def command_line(args: ScenesArgs) -> str:
    """The command that reproduces ``args``' table."""
    words = ["python", "-m", "rl", "scenes", "--level", args.level, *args.option_words()]
    if args.seeds:
        words += ["--seeds", *map(str, args.seeds)]
    if args.scan:
        words += ["--scan", str(args.scan), "--scan-seed", str(args.scan_seed), "--worst", str(args.worst)]
    if args.policies:
        words += ["--policies", *map(str, args.policies)]
    return shlex.join(words + ["--gates", *(f"{g:g}" for g in args.gates), "--out", str(args.out)])


def _gate_label(g: float) -> str:
    return f"gate {g * 100:g} cm" if g > 0 else "no gate"


def scenes_text(doc: dict[str, Any]) -> str:
    """``scenes.md``: one row per scene and policy, one column group per gate."""
    gates = doc["gates"]
    head = "| scene | policy | " + " | ".join(f"{_gate_label(g)}: outcome, steps, ball read, held, ball error max"
                                            for g in gates) + " |"
    lines = [f"# Scenes of {doc['level']} through the detector", "", f"`{doc['command']}`", "",
             f"{doc['cpu']}, {doc['wall_time_s']:.0f} s.", "", head, "|" + " --- |" * (2 + len(gates))]
    for row in doc["rows"]:
        cells = []
        for g in gates:
            e = row["by_gate"][f"{g:g}"]
            err = "-" if e["ball_error_max_mm"] is None else f"{e['ball_error_max_mm']:.1f} mm"
            cells.append(f"{e['outcome']}, {e['steps']}, {e['ball_reads']}/{e['frames']}, {e['held']}, {err}")
        lines.append(f"| {row['seed']}{' (scan)' if row['scanned'] else ''} | {row['policy']} | " + " | ".join(cells) + " |")
    scan = doc["scan"]
    if scan["resets"]:
        lines += ["", f"Scanned {scan['resets']} resets with the striker and no gate: {scan['striker_successes']} "
                  f"successes; the ball never read in {len(scan['ball_never_read'])} "
                  f"({', '.join(map(str, scan['ball_never_read'])) or 'none'}); the rows marked (scan) are the "
                  f"{len(scan['worst'])} of the largest ball read error."]
    lines += ["", "| policy | " + " | ".join(f"{_gate_label(g)}: successes" for g in gates) + " |",
              "|" + " --- |" * (1 + len(gates))]
    for name in doc["policies"]:
        mine = [r for r in doc["rows"] if r["policy"] == name]
        lines.append(f"| {name} | " + " | ".join(
            f"{sum(r['by_gate'][f'{g:g}']['success'] for r in mine)} of {len(mine)}" for g in gates) + " |")
    return "\n".join(lines) + "\n"


def scenes(args: ScenesArgs) -> int:
    """Play the scenes, write ``scenes.json`` and ``scenes.md``, print the table; returns 0."""
    env_id = f"{args.level}-Detector-v0"
    loaded = [(str(p), load_run_policy(p, False, args.allow_pickle)[0]) for p in args.policies]
    for name, policy in loaded:
        check_spaces(policy, task_for(env_id).layout.space(), action_space(), f"--policies {name}",
                     f"pass policies trained on --level {args.level}")
    code, start = commit(), time.perf_counter()
    probe_out(args.out)
    gates = tuple(dict.fromkeys(args.gates + ((0.0,) if args.scan else ())))  # the scan reads with no gate
    envs = {}
    for g in gates:
        spec = resolve_spec(env_id, args.detector, **args.overrides(), jump_gate_m=g)
        envs[g] = make_env(replace(spec, detector=replace(spec.detector, device="cpu")))  # type: ignore[arg-type]
    striker = scripted_for(task_for(env_id).name)[0].for_env(envs[gates[0]], LandingModel.load())
    policies = [("striker", striker), *loaded]
    bar = progress(total=args.scan + (len(args.seeds) + (args.worst if args.scan else 0)) * len(policies) * len(args.gates),
                   desc="scenes", unit="ep", disable=not args.progress)
    try:
        scan_rows = _scan(args, envs[0.0], striker, bar) if args.scan else []
        scanned = scan_rows[:args.worst]
        picked = [(s, False) for s in args.seeds] + [(r["seed"], True) for r in scanned if r["seed"] not in args.seeds]
        rows = []
        for seed, from_scan in picked:
            for name, policy in policies:
                by_gate = {}
                for g in args.gates:
                    by_gate[f"{g:g}"] = play(envs[g], policy, seed)
                    bar.update()
                rows.append({"seed": seed, "scanned": from_scan, "policy": name, "by_gate": by_gate})
    finally:
        bar.close()
        for env in envs.values():
            env.close()
    doc = {"level": args.level, "gates": list(args.gates), "policies": [n for n, _ in policies], "rows": rows,
           "scan": {"resets": len(scan_rows), "striker_successes": sum(r["success"] for r in scan_rows),
                    "ball_never_read": [r["seed"] for r in scan_rows if not r["ball_reads"]],
                    "worst": [{k: r[k] for k in ("seed", "outcome", "ball_reads", "frames", "ball_error_max_mm")}
                              for r in scanned]},
           "perception": {"detector": args.detector, **args.overrides()}, "command": command_line(args),
           "cpu": cpu_model(), "commit": code, "wall_time_s": round(time.perf_counter() - start, 1)}
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "scenes.json", doc, indent=2, default=str)
    text = scenes_text(doc)
    atomic_write(args.out / "scenes.md", text)
    print(text)
    print(f"wrote {args.out}/scenes.json and scenes.md")
    return 0
