"""``python -m rl evaluate``: the paper's Fig. 9 protocol for PPO (oracle and detector mode),
the scripted striker and the baselines (random actions, the no-aim pusher), with 95% Wilson
intervals, the figures, ``report.md`` and ``metrics.json``.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from armstrike import (
    UserError,
    atomic_write,
    check_at_least,
    check_choice,
    check_range,
    commit,
    cpu_model,
    probe_out,
    progress,
    renamed,
    write_json,
)
from rl.env.config import EnvConfig
from rl.env.recording import Recorder
from rl.env.tasks import task_class
from rl.evaluation.plots import (
    draw_detection,
    plot_success_vs_y,
    plot_training,
    plot_trajectories,
    write_gif,
)
from rl.evaluation.rollouts import EpisodeResult, Policy, run_episodes, wilson_interval
from rl.perception.colour_detector import COLOUR
from rl.perception.config import PerceptionConfig, configs_from_dict, split_overrides
from rl.perception.options import PerceptionArgs
from rl.perception.tracking import track_frames
from rl.policies.baselines import NoAimPusher, RandomPolicy
from rl.policies.format import policy_for
from rl.policies.striker import ScriptedStriker
from rl.spec import RunSpec, resolve_spec
from rl.training.run import load_run_config
from rl.vec.factory import VecKind, check_n_envs, make_env, make_vec_env
from sim import SceneConfig

__all__ = ["EvaluateArgs", "evaluate", "summarise"]

PAPER_YS = (0.005, 0.01, 0.02, 0.05, 0.1)
"""The paper's Fig. 9 start ranges y, metres."""


@dataclass(frozen=True)
class EvaluateArgs(PerceptionArgs):
    """Evaluate a trained run (and the scripted striker) with the paper's Fig. 9 protocol; the
    perception options start from the run's own (without --detector, the one it trained with)."""

    model: Annotated[Path | None, renamed("policy", "--model")] = None
    """Run folder from `python -m rl train` (or one of its .zip files, or a policy exported by
    `rl export`, e.g. rl/models/aim_ppo_s0.json); None: the scripted striker only. The policy is
    read from the safetensors and JSON (nothing unpickled)."""
    allow_pickle: bool = False
    """Accept a --policy zip with no .json beside it (not written by this rl's train), loaded with
    SB3's PPO.load, which unpickles it and so runs any code inside: only for files you trust."""
    ys: tuple[float, ...] = PAPER_YS
    """Ball start ranges y, metres: the ball starts at (0.8, U(-y, y), 0)."""
    episodes: int = 300
    """Episodes per policy, mode and y."""
    seed: int = 12345
    """Root seed of the evaluation episodes (the same starts for every policy)."""
    modes: tuple[str, ...] = ("oracle", "detector")
    """Observation sources to evaluate in: oracle, detector, tracker (the detector's frames
    through vision's 3-D ball tracker)."""
    striker: bool = True
    """Evaluate the scripted striker too."""
    baselines: bool = True
    """Evaluate, in oracle mode, random actions and the no-aim pusher (each of
    --pusher-speeds; the table shows the best, by mean success over the ys)."""
    pusher_speeds: tuple[float, ...] = (0.6, 0.8, 1.0)
    """Commanded push speeds of the no-aim pusher, m/s."""
    best: bool = False
    """Use the run's best_model.zip (best evaluation) instead of model.zip."""
    out: Path | None = None
    """Output folder; None: RUN/eval for a run folder, else runs/eval."""
    n_envs: int = 8
    """Envs per condition (batched policy calls; detector mode: spread over --vec)."""
    vec: VecKind = "pool"
    """Detector mode's vector env: "pool" (one worker per core, each detecting its chunk in one
    batch), "subproc" (one env per process) or "dummy" (all in this process)."""
    gif: bool = True
    """Write a top-down rollout GIF with the detections drawn."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.ys:
            raise UserError("--ys: give at least one start range, metres")
        for y in self.ys:
            check_range("--ys", y, 0)
        check_at_least("--episodes", self.episodes)
        check_at_least("--seed", self.seed, 0)
        for m in self.modes:
            check_choice("--modes", m, ("oracle", "detector", "tracker"))
        for v in self.pusher_speeds:
            check_range("--pusher-speeds", v, 0, low_open=True)
        check_n_envs(self.n_envs)
        if self.best and (self.model is None or self.model.suffix == ".zip"):
            raise UserError("--best picks a run folder's best_model.zip: pass --policy RUN (a folder), not a zip")
        if set(self.modes) == {"oracle"} and not self.gif:
            for option, value in (("--detector", self.detector), ("--looks", self.appearance)):
                if value is not None:
                    raise UserError(f"{option} does nothing with --modes oracle and --no-gif: drop it, or add "
                                    "--modes detector")


def summarise(results: list[EpisodeResult], bucket_half_width_m: float | None = None) -> dict[str, Any]:
    """Success rate, its 95% Wilson interval, contact rate, mean reward and steps of a condition;
    with ``bucket_half_width_m``, also how many episodes failed each way (:meth:`EpisodeResult.failure`)."""
    n = len(results)
    k = sum(r.success for r in results)
    lo, hi = wilson_interval(k, n)
    return {
        "episodes": n,
        "successes": k,
        "success_rate": k / n if n else 0.0,
        "ci_low": lo,
        "ci_high": hi,
        "contact_rate": float(np.mean([r.contact for r in results])) if n else 0.0,
        "mean_reward": float(np.mean([r.reward for r in results])) if n else 0.0,
        "mean_steps": float(np.mean([r.steps for r in results])) if n else 0.0,
        "detector_miss_steps": int(sum(r.detector_misses for r in results)),
    } | ({"failures": _failures(results, bucket_half_width_m)} if bucket_half_width_m is not None else {})


def _failures(results: list[EpisodeResult], half_width_m: float) -> dict[str, int]:
    counts = {k: 0 for k in ("no contact", "fouled", "short", "long", "wide", "missed")}
    for r in results:
        why = r.failure(half_width_m)
        if why is not None:
            counts[why] += 1
    return counts


def _model_path(args: EvaluateArgs) -> tuple[Path | None, dict[str, Any]]:
    if args.model is None:
        return None, {}
    m = Path(args.model)
    if m.suffix == ".json":  # a policy exported by `rl export`: it records its run
        if not m.is_file():
            raise UserError(f"--policy {m} does not exist")
        return m, load_run_config(m)
    if m.suffix == ".zip":
        if not m.is_file():
            raise UserError(f"--policy {m} does not exist")
        return m, {}
    cfg = load_run_config(m)
    path = m / ("best_model.zip" if args.best else "model.zip")
    if not path.is_file():
        raise UserError(f"{path} is missing: let the run finish, or pass --best to use best_model.zip")
    return path, cfg


def _report(metrics: dict[str, Any]) -> str:
    lines = ["# BucketStrike evaluation", "",
             f"Fig. 9 protocol: ball at (0.8, U(-y, y), 0), {metrics['episodes_per_condition']} "
             f"episodes per y, seed {metrics['seed']}; success with its 95% Wilson interval.", ""]
    ys = metrics["ys"]
    lines.append("| policy | " + " | ".join(f"y = {y:g} m" for y in ys) + " |")
    lines.append("| --- |" + " --- |" * len(ys))
    for name, rows in metrics["results"].items():
        cells = [f"{100 * r['success_rate']:.1f}% [{100 * r['ci_low']:.1f}, {100 * r['ci_high']:.1f}]"
                 for r in rows]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("")
    if "training" in metrics:
        t = metrics["training"]
        start = (f", starting from the policy of {t['init_from']} ({t['init_timesteps']} env steps)"
                 if "init_from" in t else "")
        lines += [f"Training: {t.get('env_id')}, {t.get('timesteps')} env steps, "
                  f"{t.get('wall_time_s', float('nan')):.0f} s wall time, seed {t.get('seed')}{start}.", ""]
    if metrics.get("detector"):
        lines += [f"Detector: {metrics['detector']}; detector-mode looks: {metrics.get('appearance', '?')}.", ""]
    if "gap_points" in metrics:
        gaps = ", ".join(f"{g:+.1f}" for g in metrics["gap_points"])
        lines += [f"Oracle minus detector success (points, per y): {gaps}.", ""]
    if metrics.get("pusher_speeds"):
        each = "; ".join(f"{k.removeprefix('no-aim pusher at ').removesuffix(' (oracle)')}: " + ", ".join(
            f"{100 * r['success_rate']:.0f}%" for r in rows) for k, rows in metrics["pusher_speeds"].items())
        lines += ["Baselines (oracle mode): random actions, and the no-aim pusher (lines up behind the ball, "
                  f"pushes along +x whatever the bucket) at its best speed; each speed per y: {each}.", ""]
    lines += ["Figures: `fig8_training.png` (when the run logged episodes), `fig9_success_vs_y.png`, "
              "`fig10_11_trajectories.png` (the simulator's paths; with a detector, the ball tracked from "
              "the frames beside them, dashed), `rollout.gif`.", ""]
    return "\n".join(lines)


def evaluate(args: EvaluateArgs) -> int:
    """Run the protocol, write the figures, ``metrics.json`` and ``report.md``; returns 0.
    ``metrics.json``'s ``provenance``: the commit, CPU model, cores and wall time of the run."""
    code, t0 = commit(), time.perf_counter()  # the code this process runs, read before its episodes
    model_path, run_cfg = _model_path(args)
    policies: dict[str, Policy] = {}
    if model_path is not None:
        policies["ppo"] = policy_for(model_path, args.allow_pickle)
    out = args.out or ((Path(args.model) / "eval") if model_path and run_cfg and Path(args.model).is_dir()
                       else Path("runs/eval"))
    probe_out(out)  # before the first episode: an --out that cannot be written is refused now
    base, seeing = (configs_from_dict(run_cfg["env_config"], run_cfg.get("perception")) if run_cfg
                    else (EnvConfig(), PerceptionConfig()))
    env_fields, perception_fields = split_overrides(args.overrides(), "rl evaluate")
    base, seeing = replace(base, **env_fields), replace(seeing, **perception_fields)
    detector = args.detector or run_cfg.get("args", {}).get("detector")
    modes = [m for m in args.modes if m == "oracle" or detector is not None]
    # detector mode's spec, once: also the rollout GIF's (the colour stand-in without a detector)
    seen = (resolve_spec(base, detector or COLOUR, perception=replace(seeing, source="detector"))
            if (detector or args.gif) else None)
    looks_from = seen.looks_from if seen is not None else "full"

    if args.striker:
        layout = task_class(base.task).layout
        policies["striker"] = ScriptedStriker(base.robot.action_scale_m, SceneConfig().physics.control_dt_s,
                                              layout=layout)
    if not policies:
        raise UserError("nothing to evaluate: pass --policy RUN or keep --striker")
    baselines: dict[str, Policy] = {}
    if args.baselines and "oracle" in modes:
        layout, dt = task_class(base.task).layout, SceneConfig().physics.control_dt_s
        baselines["random"] = RandomPolicy(args.seed)
        baselines |= {f"no-aim pusher at {v:g} m/s": NoAimPusher(base.robot.action_scale_m, dt, None, layout,
                                                                speed_mps=v) for v in args.pusher_speeds}

    n_total = (len(policies) * len(modes) + len(baselines)) * len(args.ys) * args.episodes
    bar = progress(total=n_total, desc="evaluate", unit="ep", disable=not args.progress)
    results: dict[str, list[dict[str, Any]]] = {}
    try:
        for mode in modes:
            spec = resolve_spec(base, detector, perception=replace(seeing, source=mode),  # type: ignore[arg-type]
                                looks=seen.looks if seen is not None else None)
            venv = make_vec_env(spec, args.n_envs, args.seed, "dummy" if mode == "oracle" else args.vec)
            try:
                for name, policy in (policies | (baselines if mode == "oracle" else {})).items():
                    rows = []
                    for j, y in enumerate(args.ys):
                        eps = run_episodes(venv, policy, args.episodes, args.seed + 1000 * j,
                                           {"ball_y_range_m": y}, bar)
                        rows.append({"y_m": y, **summarise(eps)})
                    results[f"{name} ({mode})"] = rows
            finally:
                venv.close()
    finally:
        bar.close()
    pushers = {k: results.pop(k) for k in list(results) if k.startswith("no-aim pusher")}
    if pushers:  # the best speed in the table, every speed in metrics.json
        best = max(pushers, key=lambda k: np.mean([r["success_rate"] for r in pushers[k]]))
        results[best] = pushers[best]

    metrics: dict[str, Any] = {"ys": list(args.ys), "episodes_per_condition": args.episodes,
                               "seed": args.seed, "detector": detector, "appearance": looks_from,
                               "results": results, "args": asdict(args)}
    if pushers:
        metrics["pusher_speeds"] = pushers
    if "ppo (oracle)" in results and "ppo (detector)" in results:
        metrics["gap_points"] = [100 * (a["success_rate"] - b["success_rate"])
                                 for a, b in zip(results["ppo (oracle)"], results["ppo (detector)"], strict=True)]
    out.mkdir(parents=True, exist_ok=True)
    if run_cfg:
        metrics["training"] = {k: run_cfg.get(k) for k in ("env_id", "timesteps", "wall_time_s", "seed")
                               if k in run_cfg}
        metrics["training"] |= {k: run_cfg[k] for k in ("init_from", "init_timesteps") if k in run_cfg}
        episodes_csv = Path(args.model) / "episodes.csv"  # type: ignore[arg-type]
        if episodes_csv.is_file():
            plot_training(episodes_csv, out / "fig8_training.png")
    plot_success_vs_y(results, out / "fig9_success_vs_y.png")
    _pictures(args, policies, base, replace(seeing, source="oracle"), seen, out)
    metrics["provenance"] = {"cpu_model": cpu_model(), "commit": code, "cores": os.cpu_count(),
                             "wall_s": round(time.perf_counter() - t0, 1)}
    write_json(out / "metrics.json", metrics, indent=2, default=str)
    atomic_write(out / "report.md", _report(metrics))
    print(_report(metrics))
    print(f"wrote {out}/report.md, metrics.json and the figures")
    return 0


def _play(env: Recorder, policy: Policy, seed: int, y: float) -> dict[str, list[Any]]:
    """One recorded episode with the ball starting at ``y``; its trace."""
    obs, _ = env.reset(seed=seed, options={"ball_y_m": y})
    done = False
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, term, trunc, _ = env.step(action)
        done = term or trunc
    return env.trace


def _pictures(args: EvaluateArgs, policies: dict[str, Policy], base: EnvConfig, oracle: PerceptionConfig,
              seen: RunSpec | None, out: Path) -> None:
    """Trajectory figure (Figs. 10-11) and the rollout GIF, from the first policy; ``seen``:
    detector mode's spec (its env's perception holds the detector that draws the detections)."""
    name, policy = next(iter(policies.items()))
    seeing = make_env(seen) if seen is not None else None
    detector = seeing.perception.source.detector if seeing is not None else None  # type: ignore[attr-defined]
    try:
        env = Recorder(make_env(resolve_spec(base, perception=oracle)), frames=detector is not None,
                       detector=detector)
        try:
            traces = []
            for y in (0.005, 0.05, -0.1):
                trace = {**_play(env, policy, args.seed, y), "label": f"{name}, y = {y:g} m"}
                if detector is not None:  # the ball as the tracker sees it, beside the simulator's
                    cam = env.unwrapped.camera
                    trace["tracked_xyz"] = track_frames(trace.pop("detections"), trace.pop("frames"), cam.K,
                                                        cam.T_cam_world, env.unwrapped.scene)
                traces.append(trace)
        finally:
            env.close()
        plot_trajectories(traces, env.unwrapped.scene, out / "fig10_11_trajectories.png")
        if args.gif and seeing is not None:
            trace = _play(Recorder(seeing, frames=True, detector=detector), policy, args.seed, 0.05)
            write_gif([draw_detection(f, d) for f, d in zip(trace["frames"], trace["detections"], strict=True)],
                      out / "rollout.gif")
    finally:
        if seeing is not None:
            seeing.close()
