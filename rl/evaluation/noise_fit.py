"""``python -m rl fit-noise``: fit the estimate-noise model (:class:`~rl.perception.config.EstimateNoise`)
to a perception's measured residuals on a level, for ``rl train --noise-from`` to train through.

Each episode is a seeded reset of the level's perceiving id, driven by the scripted striker on
what the perception reports. At every observation the ball's estimate (while the ball is still at
rest: what the policy aims from) and the bucket's are compared with the simulator's, in the
table plane. The model has two parts per object, as the env injects them:

- **bias**: a per-episode offset of fixed length in a random direction. Its length is the RMS over
  the episodes of the episode's mean residual, so the model's second moment is the measured one;
- **sigma**: per-observation Gaussian noise on each axis, the pooled spread of the residuals
  about their episode's mean;
- **the tails** (unless ``--no-tails``): :data:`QUANTILES` quantiles of the episode means' lengths
  and of the residuals' lengths about them, which the env draws from instead of the two figures;
  a quantile over :data:`~rl.perception.config.NOISE_MAX_M` (a gross misread) is kept at that bound.
  Perception's errors are heavy-tailed (a rare episode's offset is many times the median one),
  and a fixed length and a Gaussian leave that out.

Every observation weighs the same by default (``--weigh observation``): a long episode counts for
more. ``--weigh episode`` gives each episode the same weight in sigma, the tails and the
residuals' percentiles (each observation ``1 / n`` of its episode's ``n``), so that a few episodes
in which the striker hovers to the step limit (on a level with obstacles, when perception reads a
hard scene badly) do not rule the fit.

The file holds the model (``noise``, the fields of ``EstimateNoise``) and what it was fitted to
(the residuals' percentiles, counts, the perception, the command, CPU and commit).
"""

from __future__ import annotations

import shlex
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import (
    UserError,
    check_at_least,
    check_choice,
    commit,
    cpu_model,
    probe_out,
    progress,
    write_json,
)
from rl.perception.config import NOISE_MAX_M, EstimateNoise
from rl.perception.options import PerceptionArgs
from rl.policies.aim_striker import LandingModel
from rl.registry import ENV_IDS, level_prefix, perception_config_for, scripted_for
from rl.spec import resolve_spec
from rl.vec.factory import make_env

__all__ = ["QUANTILES", "TIP_BINS_M", "WEIGHS", "FitNoiseArgs", "by_tip_distance", "command_line", "fit_noise",
           "fit_residuals", "observation_weights"]

TIP_BINS_M = (0.0, 0.03, 0.06, 0.10, np.inf)
"""Bins of the bat tip's distance to the ball in the table plane, metres, for the ball's
residuals by how near the arm is (the arm shades and covers the ball as it strikes)."""

QUANTILES = 101
"""Evenly spaced quantiles (every 1 %, the extremes included) of each measured length."""

AT_REST_MPS = 1e-3
"""A ball slower than this is at rest: its residuals count (after the strike it rolls, and the
policy no longer aims from it)."""


@dataclass(frozen=True)
class FitNoiseArgs(PerceptionArgs):
    """Fit the estimate-noise model (a per-episode bias and per-observation noise) to the
    residuals of --source's perception on a level; write it for `rl train --noise-from`."""

    level: str = "aim"
    """The level: its short name (aim, rolling, obstacles, paper) or its ids' prefix (BucketStrikeAim)."""
    source: str = "detector"
    """The perceiving source: "detector" or "tracker"."""
    episodes: int = 100
    """Seeded episodes, each driven by the scripted striker through the perception."""
    seed: int = 60_000
    """Root seed of the episodes (away from the level report's 2024 and its error resets)."""
    out: Path = Path("runs/noise.json")
    """The JSON file to write."""
    tails: bool = True
    """Fit the lengths' quantiles too (the measured tails), not only a bias and a sigma."""
    weigh: str = "observation"
    """What weighs the same in sigma, the tails and the percentiles: each "observation", or each
    "episode" (a long episode no more than a short one)."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "level", level_prefix(self.level))
        if self.detector is None:
            raise UserError("fit-noise needs --detector: a vision checkpoint folder (or \"colour\") whose residuals to fit")
        check_choice("--source", self.source, ("detector", "tracker"))
        check_choice("--weigh", self.weigh, WEIGHS)
        check_at_least("--episodes", self.episodes, 2, hint="the bias is a spread over episodes")
        check_at_least("--seed", self.seed, 0)
        env_id = f"{self.level}-{self.source.title()}-v0"
        if env_id not in ENV_IDS:
            raise UserError(f"--level {self.level} --source {self.source}: no id {env_id} (known: "
                            f"{', '.join(i for i in ENV_IDS if not i.endswith('Oracle-v0'))})")
        if self.out.suffix != ".json":
            raise UserError(f"--out {self.out}: give a .json file")


def fit_residuals(episodes: list[np.ndarray], weigh: str = "observation") -> tuple[float, float, dict[str, Any]]:
    """The model of one object's residuals: ``episodes``, each ``(n_i, 2)`` metres (an episode's
    observations; empty ones skipped). Returns (bias length, sigma per axis, in metres) and their
    summary in millimetres (with the :data:`WORST_EPISODES` episodes of the largest RMS residual,
    by their index in ``episodes``), with the :data:`QUANTILES` quantiles of the episode means' lengths
    and of the residuals' lengths about them (``bias_quantiles_m``, ``jitter_quantiles_m``).
    ``weigh="episode"`` weighs each observation ``1 / n_i`` in sigma, the residuals' quantiles
    and percentiles (:func:`observation_weights`)."""
    index = [k for k, e in enumerate(episodes) if len(e)]
    kept = [episodes[k] for k in index]
    if len(kept) < 2:
        raise UserError(f"the perception found the object in {len(kept)} of {len(episodes)} episodes: too few "
                        "to fit; check the detector and the level")
    means = np.array([e.mean(axis=0) for e in kept])
    spread = np.concatenate([e - m for e, m in zip(kept, means, strict=True)])
    w = observation_weights([len(e) for e in kept], weigh)
    wt = np.ones(len(spread)) if w is None else w
    bias = float(np.sqrt(np.mean(np.sum(means**2, axis=1))))
    sigma = float(np.sqrt(np.sum(wt * np.sum(spread**2, axis=1)) / (2 * np.sum(wt))))
    lengths = [np.linalg.norm(e, axis=1) * 1e3 for e in kept]
    every = np.concatenate(lengths)
    norms = np.linalg.norm(means, axis=1) * 1e3
    median, p95 = _quantile(every, (0.5, 0.95), w)
    rms = [float(np.sqrt(np.mean(d**2))) for d in lengths]
    worst = sorted(range(len(kept)), key=lambda i: -rms[i])[:WORST_EPISODES]
    return bias, sigma, {
        "episodes": len(kept), "observations": int(sum(len(e) for e in kept)), "weigh": weigh,
        "residual_mm": {"median": float(median), "p95": float(p95), "max": float(every.max())},
        "episode_bias_mm": {"median": float(np.median(norms)), "p95": float(np.percentile(norms, 95)),
                            "max": float(norms.max())},
        "mean_xy_mm": (means.mean(axis=0) * 1e3).tolist(),
        "bias_rms_mm": bias * 1e3, "sigma_mm": sigma * 1e3,
        "bias_quantiles_m": _quantiles(np.linalg.norm(means, axis=1)),
        "jitter_quantiles_m": _quantiles(np.linalg.norm(spread, axis=1), w),
        "episode_observations": {"median": float(np.median([len(e) for e in kept])),
                                 "max": int(max(len(e) for e in kept))},
        "worst_episodes": [{"episode": index[i], "observations": len(kept[i]),
                            "rms_mm": rms[i], "max_mm": float(lengths[i].max())}
                           for i in worst]}


WORST_EPISODES = 5
"""The episodes a fit lists by their residuals' RMS (``worst_episodes``): where to look first."""


WEIGHS = ("observation", "episode")
"""What weighs the same in a fit (``--weigh``)."""


def observation_weights(lengths: list[int], weigh: str) -> np.ndarray | None:
    """Each observation's weight, episode after episode (``lengths``: their observations): None
    for ``"observation"`` (all the same), ``1 / n`` for ``"episode"``."""
    check_choice("weigh", weigh, WEIGHS)
    if weigh == "observation":
        return None
    return np.concatenate([np.full(n, 1.0 / n) for n in lengths])


def _quantile(values: np.ndarray, qs: Any, weights: np.ndarray | None) -> np.ndarray:
    """Quantiles of ``values``: numpy's linear ones unweighted, the weighted CDF's inverse with
    ``weights``."""
    if weights is None:
        return np.quantile(values, qs)
    return np.quantile(values, qs, weights=weights, method="inverted_cdf")


def _quantiles(lengths: np.ndarray, weights: np.ndarray | None = None) -> list[float]:
    """:data:`QUANTILES` evenly spaced quantiles of ``lengths``, metres to the micrometre."""
    return [round(float(q), 6) for q in _quantile(lengths, np.linspace(0.0, 1.0, QUANTILES), weights)]


def by_tip_distance(residuals: np.ndarray, distances: np.ndarray,
                    weights: np.ndarray | None = None) -> list[dict[str, Any]]:
    """The ball's residual norms (``(n, 2)`` metres) in bins of the tip's distance to the ball
    (``(n,)`` metres, :data:`TIP_BINS_M`): count, median, p95 and max in millimetres, the
    quantiles weighted by ``weights`` (:func:`observation_weights`) where given."""
    norms = np.linalg.norm(residuals, axis=1) * 1e3
    rows = []
    for lo, hi in zip(TIP_BINS_M[:-1], TIP_BINS_M[1:], strict=True):
        inside = (distances >= lo) & (distances < hi)
        d = norms[inside]
        if len(d):
            median, p95 = _quantile(d, (0.5, 0.95), None if weights is None else weights[inside])
        rows.append({"from_m": lo, "to_m": None if np.isinf(hi) else hi, "observations": int(len(d)),
                     **({"median_mm": float(median), "p95_mm": float(p95), "max_mm": float(d.max())}
                        if len(d) else {})})
    return rows


def _bin_label(row: dict[str, Any]) -> str:
    lo = f"{row['from_m'] * 100:g}"
    return f"{lo}-{row['to_m'] * 100:g} cm" if row["to_m"] is not None else f"over {lo} cm"


def _episodes(args: FitNoiseArgs) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], int]:
    """Each episode's ball residuals (at rest) with the tip's distance to the ball at each, its
    bucket residuals, and the episodes the striker scored."""
    spec = resolve_spec(f"{args.level}-{args.source.title()}-v0", args.detector, **args.overrides())
    if spec.detector is not None:
        spec = replace(spec, detector=replace(spec.detector, device="cpu"))
    env = make_env(spec)
    base, layout = env.unwrapped, spec.task.layout
    striker = scripted_for(spec.task.name)[0].for_env(env, LandingModel.load())
    balls, tips, buckets, scored = [], [], [], 0
    bar = progress(total=args.episodes, desc="fit-noise", unit="ep", disable=not args.progress)
    try:
        for k in range(args.episodes):
            obs, info = env.reset(seed=args.seed + k)
            ball, tip, bucket = [], [], []
            done = False
            while True:
                truth_ball, truth_bucket, velocity = base.truth()
                if info["ball_found"] and np.linalg.norm(velocity) < AT_REST_MPS:
                    ball.append((obs[layout.ball] - truth_ball)[:2])
                    tip.append(float(np.linalg.norm((base.robot.tip_xyz() - truth_ball)[:2])))
                if info["bucket_found"]:
                    bucket.append((obs[layout.bucket] - truth_bucket)[:2])
                if done:
                    break
                obs, _, terminated, truncated, info = env.step(striker.act(obs))
                done = terminated or truncated
            scored += bool(info.get("is_success"))
            balls.append(np.asarray(ball, dtype=float).reshape(-1, 2))
            tips.append(np.asarray(tip, dtype=float))
            buckets.append(np.asarray(bucket, dtype=float).reshape(-1, 2))
            bar.update()
    finally:
        bar.close()
        env.close()
    return balls, tips, buckets, scored


def command_line(args: FitNoiseArgs) -> str:
    """The command that reproduces ``args``' fit."""
    words = ["python", "-m", "rl", "fit-noise", "--level", args.level, "--source", args.source, *args.option_words()]
    return shlex.join(words + ["--episodes", str(args.episodes), "--seed", str(args.seed), "--out", str(args.out)]
                      + ([] if args.tails else ["--no-tails"])
                      + ([] if args.weigh == "observation" else ["--weigh", args.weigh]))


def fit_noise(args: FitNoiseArgs) -> int:
    """Run the episodes, fit, write ``--out`` and print the model; returns 0."""
    probe_out(args.out, file=True)  # before the first episode: an --out that cannot be written is refused now
    balls, tips, buckets, scored = _episodes(args)
    ball_bias, ball_sigma, ball = fit_residuals(balls, args.weigh)
    ball["by_tip_distance"] = by_tip_distance(np.concatenate(balls), np.concatenate(tips),
                                              observation_weights([len(b) for b in balls], args.weigh))
    bucket_bias, bucket_sigma, bucket = fit_residuals(buckets, args.weigh)
    for d in (ball, bucket):
        d["worst_episodes"] = [{**w, "seed": args.seed + w["episode"]} for w in d["worst_episodes"]]
    tails = {}
    for name, d in (("ball", ball), ("bucket", bucket)):
        for part in ("bias_quantiles", "jitter_quantiles"):
            q = d.pop(f"{part}_m")
            d[f"{part}_clipped"] = sum(v > NOISE_MAX_M for v in q)
            tails[f"{name}_{part}_m"] = [min(v, NOISE_MAX_M) for v in q]
    noise = EstimateNoise(ball_bias_m=round(ball_bias, 6), ball_sigma_m=round(ball_sigma, 6),
                          bucket_bias_m=round(bucket_bias, 6), bucket_sigma_m=round(bucket_sigma, 6),
                          **(tails if args.tails else {}))
    try:
        noise.check("the fit")
    except UserError as exc:  # a Gaussian figure past the bound: the perception misreads too often
        raise UserError(f"{exc} (nothing written to {args.out}; --weigh episode, or a better --detector for "
                        "--level, may keep it in range)") from exc
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {args.out}: cannot create its folder: {exc.strerror}") from exc
    env_id = f"{args.level}-{args.source.title()}-v0"
    write_json(args.out, {"noise": {k: v for k, v in asdict(noise).items() if v != ()},  # no empty tails
                          "ball": ball, "bucket": bucket,
                          "striker_success_rate": scored / args.episodes,
                          "perception": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()
                                         if k not in ("out", "progress", "tails", "weigh")}
                          | {"calibration": args.calibration or perception_config_for(env_id).calibration},
                          "command": command_line(args), "cpu": cpu_model(), "commit": commit()}, indent=2)
    for name, d in (("ball", ball), ("bucket", bucket)):
        clipped = d["bias_quantiles_clipped"] + d["jitter_quantiles_clipped"]
        if args.tails and clipped:
            print(f"{name}: {clipped} of its tails' quantiles were over {NOISE_MAX_M:g} m (gross misreads), "
                  "kept at that")
        print(f"{name}: bias {d['bias_rms_mm']:.3f} mm (RMS over {d['episodes']} episodes; median "
              f"{d['episode_bias_mm']['median']:.3f}, p95 {d['episode_bias_mm']['p95']:.3f}), sigma "
              f"{d['sigma_mm']:.3f} mm per axis over {d['observations']} observations (each {d['weigh']} weighs the "
              f"same); residual p95 "
              f"{d['residual_mm']['p95']:.3f} mm")
    near = ", ".join(f"{_bin_label(r)}: p95 {r['p95_mm']:.2f} mm, max {r['max_mm']:.2f} ({r['observations']})"
                     for r in ball["by_tip_distance"] if r["observations"])
    print(f"ball residual by the tip's distance to it: {near}")
    worst = ", ".join(f"seed {w['seed']}: {w['rms_mm']:.2f} mm RMS over {w['observations']} observations"
                      for w in ball["worst_episodes"][:3])
    print(f"the ball's worst episodes: {worst} (of {ball['episode_observations']['median']:g} at the median)")
    print(f"the striker scored {scored} of {args.episodes} episodes through it; wrote {args.out} "
          f"(rl train --noise-from {args.out})")
    return 0
