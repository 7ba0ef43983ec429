"""``python -m rl evaluate``: the paper's Fig. 9 protocol for PPO (oracle and detector mode)
and the scripted striker, with 95% Wilson intervals, the figures, ``report.md`` and ``metrics.json``.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from armstrike import UserError
from rl.config import EnvConfig, env_config_from_dict
from rl.env import BucketStrikeEnv
from rl.perception import COLOUR, load_detector
from rl.plots import draw_detection, plot_success_vs_y, plot_training, plot_trajectories, write_gif
from rl.rollouts import EpisodeResult, Policy, run_episodes, wilson_interval
from rl.striker import ScriptedStriker
from rl.train import load_run_config
from sim import SceneConfig
from vision.types import DetectorProtocol

__all__ = ["EvaluateArgs", "evaluate", "summarise"]

PAPER_YS = (0.005, 0.01, 0.02, 0.05, 0.1)
"""The paper's Fig. 9 start ranges y, metres."""


@dataclass(frozen=True)
class EvaluateArgs:
    """Evaluate a trained run (and the scripted striker) with the paper's Fig. 9 protocol."""

    model: Path | None = None
    """Run folder from `python -m rl train` (or a model .zip); None: the scripted striker only."""
    ys: tuple[float, ...] = PAPER_YS
    """Ball start ranges y, metres: the ball starts at (0.8, U(-y, y), 0)."""
    episodes: int = 300
    """Episodes per policy, mode and y."""
    seed: int = 12345
    """Root seed of the evaluation episodes (the same starts for every policy)."""
    detector: str | None = None
    """Detector for detector mode: a vision checkpoint or "colour"; None: the run's own, else skip."""
    modes: tuple[str, ...] = ("oracle", "detector")
    """Observation sources to evaluate in."""
    appearance: Literal["jitter", "full"] | None = None
    """Detector mode's look randomisation; None: the run's own (see ``rl train --appearance``)."""
    striker: bool = True
    """Evaluate the scripted striker too."""
    best: bool = False
    """Use the run's best_model.zip (best evaluation) instead of model.zip."""
    out: Path | None = None
    """Output folder; None: RUN/eval (or runs/eval for the striker alone)."""
    n_envs: int = 8
    """Envs run in lock-step in this process (batched policy calls)."""
    gif: bool = True
    """Write a top-down rollout GIF with the detections drawn."""
    progress: bool = True
    """Show a progress bar."""


def summarise(results: list[EpisodeResult]) -> dict[str, Any]:
    """Success rate, its 95% Wilson interval, contact rate, mean reward and steps of a condition."""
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
    }


def _model_path(args: EvaluateArgs) -> tuple[Path | None, dict[str, Any]]:
    if args.model is None:
        return None, {}
    m = Path(args.model)
    if m.suffix == ".zip":
        if not m.is_file():
            raise UserError(f"--model {m} does not exist")
        return m, {}
    cfg = load_run_config(m)
    path = m / ("best_model.zip" if args.best else "model.zip")
    if not path.is_file():
        raise UserError(f"{path} is missing: let the run finish, or pass --best to use best_model.zip")
    return path, cfg


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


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
        look = {"full": "the datasets' full randomisation", "jitter": "colour and light jitter"}.get(
            metrics.get("appearance", ""), metrics.get("appearance", "?"))
        lines += [f"Detector: {metrics['detector']}; detector-mode looks: {look}.", ""]
    if "gap_points" in metrics:
        gaps = ", ".join(f"{g:+.1f}" for g in metrics["gap_points"])
        lines += [f"Oracle minus detector success (points, per y): {gaps}.", ""]
    lines += ["Figures: `fig8_training.png` (when the run logged episodes), `fig9_success_vs_y.png`, "
              "`fig10_11_trajectories.png`, `rollout.gif`.", ""]
    return "\n".join(lines)


def evaluate(args: EvaluateArgs) -> int:
    """Run the protocol, write the figures, ``metrics.json`` and ``report.md``; returns 0."""
    from tqdm import tqdm

    if args.episodes < 1 or not args.ys or any(y < 0 for y in args.ys):
        raise UserError("--episodes must be >= 1 and --ys non-negative metres")
    bad = [m for m in args.modes if m not in ("oracle", "detector")]
    if bad:
        raise UserError(f"--modes {bad} unknown: use oracle and/or detector")
    model_path, run_cfg = _model_path(args)
    out = args.out or ((Path(args.model) / "eval") if model_path and run_cfg else Path("runs/eval"))
    out.mkdir(parents=True, exist_ok=True)
    base = env_config_from_dict(run_cfg["env_config"]) if run_cfg else EnvConfig()
    if args.appearance is not None:
        base = replace(base, appearance=args.appearance)
    detector = args.detector or run_cfg.get("args", {}).get("detector")
    modes = [m for m in args.modes if m == "oracle" or detector is not None]
    scene = SceneConfig()
    camera = replace(scene.camera, width=base.image_size_px, height=base.image_size_px)
    det_obj = load_detector(detector or COLOUR, camera.K, camera.T_cam_world, scene.ball_start_xyz[2],
                            scene.bucket.rim_z) if (detector or args.gif) else None

    policies: dict[str, Policy] = {}
    if model_path is not None:
        from stable_baselines3 import PPO

        policies["ppo"] = PPO.load(model_path, device="cpu")
    if args.striker:
        dt = base.control_substeps * 1.0 / 240.0
        policies["striker"] = ScriptedStriker(base.action_scale_m, dt)
    if not policies:
        raise UserError("nothing to evaluate: pass --model RUN or keep --striker")

    n_total = len(policies) * len(modes) * len(args.ys) * args.episodes
    bar = tqdm(total=n_total, desc="evaluate", unit="ep", disable=not args.progress)
    results: dict[str, list[dict[str, Any]]] = {}
    try:
        for mode in modes:
            cfg = replace(base, source=mode)  # type: ignore[arg-type]
            # detector mode: the envs render, run_episodes detects in one batch per round
            envs = [BucketStrikeEnv(cfg) for _ in range(args.n_envs)]
            try:
                for name, policy in policies.items():
                    rows = []
                    for j, y in enumerate(args.ys):
                        eps = run_episodes(envs, policy, args.episodes, args.seed + 1000 * j,
                                           {"ball_y_range_m": y}, bar,
                                           det_obj if mode == "detector" else None)
                        rows.append({"y_m": y, **summarise(eps)})
                    results[f"{name} ({mode})"] = rows
            finally:
                for e in envs:
                    e.close()
    finally:
        bar.close()

    metrics: dict[str, Any] = {"ys": list(args.ys), "episodes_per_condition": args.episodes,
                               "seed": args.seed, "detector": detector, "appearance": base.appearance,
                               "results": results,
                               "args": asdict(args)}
    if "ppo (oracle)" in results and "ppo (detector)" in results:
        metrics["gap_points"] = [100 * (a["success_rate"] - b["success_rate"])
                                 for a, b in zip(results["ppo (oracle)"], results["ppo (detector)"], strict=True)]
    if run_cfg:
        metrics["training"] = {k: run_cfg.get(k) for k in ("env_id", "timesteps", "wall_time_s", "seed")
                               if k in run_cfg}
        metrics["training"] |= {k: run_cfg[k] for k in ("init_from", "init_timesteps") if k in run_cfg}
        episodes_csv = Path(args.model) / "episodes.csv"  # type: ignore[arg-type]
        if episodes_csv.is_file():
            plot_training(episodes_csv, out / "fig8_training.png")
    plot_success_vs_y(results, out / "fig9_success_vs_y.png")
    _pictures(args, policies, base, det_obj, out)
    tmp = out / ".metrics.json.tmp"
    tmp.write_text(json.dumps(metrics, indent=2, default=str) + "\n")
    os.replace(tmp, out / "metrics.json")
    _write_text(out / "report.md", _report(metrics))
    print(_report(metrics))
    print(f"wrote {out}/report.md, metrics.json and the figures")
    return 0


def _pictures(args: EvaluateArgs, policies: dict[str, Policy], base: EnvConfig,
              detector: DetectorProtocol | None, out: Path) -> None:
    """Trajectory figure (Figs. 10-11) and the rollout GIF, from the first policy."""
    name, policy = next(iter(policies.items()))
    env = BucketStrikeEnv(replace(base, source="oracle"), record=True)
    traces = []
    try:
        for y in (0.005, 0.05, -0.1):
            obs, _ = env.reset(seed=args.seed, options={"ball_y_m": y})
            done = False
            while not done:
                action, _ = policy.predict(obs, deterministic=True)
                obs, _, term, trunc, _ = env.step(action)
                done = term or trunc
            traces.append({**env.trace, "label": f"{name}, y = {y:g} m"})
    finally:
        env.close()
    plot_trajectories(traces, env.scene, out / "fig10_11_trajectories.png")
    if not args.gif or detector is None:
        return
    gif_env = BucketStrikeEnv(replace(base, source="detector", randomize_appearance=False),
                              detector=detector, record_frames=True)
    try:
        obs, _ = gif_env.reset(seed=args.seed, options={"ball_y_m": 0.05})
        done = False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, term, trunc, _ = gif_env.step(action)
            done = term or trunc
        frames = [draw_detection(f, d) for f, d in
                  zip(gif_env.trace["frames"], gif_env.trace["detections"], strict=False)]
        write_gif(frames, out / "rollout.gif")
    finally:
        gif_env.close()
