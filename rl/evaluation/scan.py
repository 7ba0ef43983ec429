"""``python -m rl scan``: fit the ``aim`` striker's landing model and measure the level's tolerance.

Two parts, both from seeded strikes in the oracle env:

1. **Landing scan.** Balls drawn over the level's strike region and directions drawn
   towards the level's buckets; the bucket itself is moved 1.5 m out along the line so
   that nothing stops the ball; a grid of commanded speeds. Each strike's travel to where
   the ball's centre passes the rim height is fitted by :class:`rl.policies.aim_striker.LandingModel`
   (written to ``--model``, by default the committed ``rl/models/aim_landing.json``).
2. **Tolerance.** The fitted striker (the level's own: :func:`rl.registry.scripted_for`)
   on the level's own resets, its speed scaled and its direction turned: success against each, with the window where it stays at least half
   of the unperturbed success (``tolerance.json``, ``tolerance.png``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import UserError, check_at_least, check_finite, check_range, progress, write_json
from rl.env.rewards import strike_direction
from rl.evaluation.plots import plot_success_curves
from rl.evaluation.rollouts import run_episodes, wilson_interval
from rl.policies.aim_striker import DEFAULT_MODEL_PATH, AimStriker, LandingModel, geometry_key
from rl.registry import ENV_IDS, perception_config_for, scripted_for, task_for
from rl.spec import resolve_spec
from rl.vec.factory import check_n_envs, make_vec_env

__all__ = ["ScanArgs", "landing_scan", "scan", "tolerance_scan"]


@dataclass(frozen=True)
class ScanArgs:
    """Fit the aim level's landing model, then measure its speed and angle tolerance."""

    env: str = "BucketStrikeAim-Oracle-v0"
    """The level's oracle env id."""
    strikes: int = 600
    """Strikes in the landing scan."""
    speeds: tuple[float, float] = (0.3, 1.6)
    """Range of commanded strike speeds scanned, m/s."""
    model: Path | None = None
    """Where to write the fitted model (with --no-fit: the model to read); None: the committed
    rl/models/aim_landing.json."""
    fit: bool = True
    """Run the landing scan and fit the model (--no-fit: read --model and measure only the
    tolerance, of the level's own striker, as on the rolling and obstacles levels)."""
    episodes: int = 100
    """Level resets per point of the tolerance curves (0: skip them)."""
    speed_scales: tuple[float, ...] = (0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.6)
    """Factors on the model's speed, for the speed tolerance."""
    angles_deg: tuple[float, ...] = (-8.0, -6.0, -4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0)
    """Turns of the strike direction, degrees, for the angle tolerance."""
    seed: int = 0
    """Root seed."""
    n_envs: int = 2
    """Processes for the tolerance episodes."""
    out: Path = Path("runs/scan")
    """Folder for tolerance.json, tolerance.png and landing.csv."""

    def __post_init__(self) -> None:
        check_n_envs(self.n_envs)
        check_at_least("--strikes", self.strikes, 20, hint="the model has six coefficients")
        if not self.fit and self.episodes <= 0:
            raise UserError("--no-fit with --episodes 0 measures nothing: give --episodes N")
        low, high = (check_range("--speeds", v, 0, low_open=True) for v in self.speeds)
        if low >= high:
            raise UserError(f"--speeds {low:g} {high:g}: give the lower speed first, then a higher one")
        check_at_least("--episodes", self.episodes, 0)
        for k in self.speed_scales:
            check_range("--speed-scales", k, 0, low_open=True)
        for a in self.angles_deg:
            check_finite("--angles-deg", a)
        check_at_least("--seed", self.seed, 0)


def landing_scan(env: Any, strikes: int, speeds: tuple[float, float], seed: int,
                 bar: Any = None) -> dict[str, np.ndarray]:
    """Seeded strikes with the bucket out of the way; per strike: the commanded speed ``v``,
    the run to the edge ``s``, the travel to the rim-height crossing (NaN: it never
    crossed, the ball stopped on the table) and the ball's launch speed."""
    base = env.unwrapped
    rim_z = base.scene.bucket.rim_z
    edge = base.scene.table.x_max
    states: list[Any] = []
    base.rollout_hooks.append(states.append)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    out: dict[str, list[float]] = {"v": [], "s": [], "travel": [], "launch": []}
    try:
        for k in range(strikes):
            draw = base.task.level.draw(rng, base.scene)
            ball, bucket = draw.ball_xyz, draw.bucket_rim_xyz
            d = strike_direction(ball, bucket)
            v = float(rng.uniform(*speeds))
            far = ball[:2] + 1.5 * d[:2]
            obs, _ = env.reset(seed=seed + k, options={"ball_xy": ball[:2], "bucket_xy": far})
            striker = AimStriker.for_env(env, speed_mps=v)
            states.clear()
            for _ in range(base.config.max_steps):
                obs, _, term, trunc, _ = env.step(striker.act(obs))
                if term or trunc:
                    break
            travel = math.nan
            prev = ball
            for st in states:
                if st.ball_xyz[2] < rim_z:
                    f = (prev[2] - rim_z) / max(prev[2] - st.ball_xyz[2], 1e-12)
                    cross = prev[:2] + f * (st.ball_xyz[:2] - prev[:2])
                    travel = float(np.linalg.norm(cross - ball[:2]))
                    break
                prev = st.ball_xyz
            out["v"].append(v)
            out["s"].append(max(edge - ball[0], 0.0) / max(d[0], 1e-3))
            out["travel"].append(travel)
            out["launch"].append(float(np.linalg.norm(states[0].ball_velocity_xyz)) if states else 0.0)
            if bar is not None:
                bar.update(1)
    finally:
        base.rollout_hooks.remove(states.append)
    return {k: np.asarray(v) for k, v in out.items()}


def tolerance_scan(env_id: str, model: LandingModel, episodes: int, factors: dict[str, tuple[float, ...]],
                   seed: int, n_envs: int, bar: Any = None) -> dict[str, list[dict[str, float]]]:
    """Success of the fitted striker over the level's resets, per speed factor and per turn."""
    spec = resolve_spec(env_id)
    venv = make_vec_env(spec, n_envs, seed, "pool" if n_envs > 1 else "dummy")
    try:
        n, dt = spec.config.robot.action_scale_m, spec.scene.physics.control_dt_s
        layout, striker_class = spec.task.layout, scripted_for(spec.task.name)[0]
        curves: dict[str, list[dict[str, float]]] = {}
        for name, values in factors.items():
            rows = []
            for value in values:
                kw = ({"speed_scale": value} if name == "speed_scale" else
                      {"angle_offset_rad": math.radians(value)})
                striker = striker_class(n, dt, model, layout, **kw)
                res = run_episodes(venv, striker, episodes, seed)
                k = sum(r.success for r in res)
                lo, hi = wilson_interval(k, episodes)
                rows.append({"value": value, "success": k / episodes, "lo": lo, "hi": hi})
                if bar is not None:
                    bar.update(1)
            curves[name] = rows
        return curves
    finally:
        venv.close()


def window(rows: list[dict[str, float]], centre: float) -> tuple[float, float]:
    """The contiguous range of values around ``centre`` where success stays at least half of
    the success at ``centre``."""
    values = [r["value"] for r in rows]
    i0 = int(np.argmin(np.abs(np.asarray(values) - centre)))
    half = rows[i0]["success"] / 2.0
    lo = hi = i0
    while lo > 0 and rows[lo - 1]["success"] >= half:
        lo -= 1
    while hi < len(rows) - 1 and rows[hi + 1]["success"] >= half:
        hi += 1
    return values[lo], values[hi]


def _fit(args: ScanArgs, model_path: Path) -> LandingModel:
    """The landing scan and the model's fit: written to ``model_path`` and ``landing.csv``."""
    import gymnasium as gym

    args.out.mkdir(parents=True, exist_ok=True)
    env = gym.make(args.env)
    base = env.unwrapped
    try:
        with progress(total=args.strikes, desc="landing scan", unit="strike") as bar:
            data = landing_scan(env, args.strikes, args.speeds, args.seed, bar)
    finally:
        env.close()
    ok = np.isfinite(data["travel"])
    if ok.sum() < 20:
        raise UserError(f"only {int(ok.sum())} of {args.strikes} strikes left the table: raise --speeds")
    model = LandingModel.fit(data["v"][ok], data["s"][ok], data["travel"][ok], base.scene.table.x_max,
                             geometry_key(base.scene, base.config.robot))
    model_path.parent.mkdir(parents=True, exist_ok=True)
    model.save(model_path)
    rows = np.column_stack([data[k] for k in ("v", "s", "travel", "launch")])
    np.savetxt(args.out / "landing.csv", rows, delimiter=",", header="v_cmd_mps,run_to_edge_m,travel_m,launch_mps",
               comments="", fmt="%.6g")
    print(f"landing model: {ok.sum()} of {args.strikes} strikes crossed the rim height; RMS residual "
          f"{model.rms_m * 1000:.1f} mm; written to {model_path}")
    return model


def scan(args: ScanArgs) -> int:
    """Run the landing scan, fit and write the model (unless ``--no-fit``), then the tolerance curves."""
    if args.env not in ENV_IDS or perception_config_for(args.env).source != "oracle":
        raise UserError(f"--env {args.env}: pass an oracle id of a level with a landing model "
                        "(BucketStrikeAim-Oracle-v0)")
    if args.fit and task_for(args.env).name != "aim":
        raise UserError(f"--env {args.env}: the landing model is fitted on the aim level, where the ball rests "
                        "and nothing stands in its way: pass --no-fit to measure this level's tolerance")
    model_path = args.model if args.model is not None else DEFAULT_MODEL_PATH
    model = _fit(args, model_path) if args.fit else LandingModel.load(model_path)
    if args.episodes <= 0:
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    factors = {"speed_scale": args.speed_scales, "angle_deg": args.angles_deg}
    with progress(total=sum(map(len, factors.values())), desc="tolerance", unit="point") as bar:
        curves = tolerance_scan(args.env, model, args.episodes, factors, args.seed + 1, args.n_envs, bar)
    speed_win, angle_win = window(curves["speed_scale"], 1.0), window(curves["angle_deg"], 0.0)
    at_model = next(r for r in curves["speed_scale"] if r["value"] == min(args.speed_scales, key=lambda v: abs(v - 1)))
    summary = {"episodes_per_point": args.episodes, "success_at_model": at_model["success"],
               "speed_window_factor": speed_win, "angle_window_deg": angle_win, "curves": curves,
               "model": str(model_path), "rms_m": model.rms_m}
    write_json(args.out / "tolerance.json", summary, indent=1)
    panels = [(label, {"scripted striker": [{"x": r["value"], "success_rate": r["success"], "ci_low": r["lo"],
                                              "ci_high": r["hi"]} for r in curves[name]]})
              for name, label in (("speed_scale", "speed / model's speed"), ("angle_deg", "direction turned by (deg)"))]
    plot_success_curves(panels, args.out / "tolerance.png",
                        f"{args.env}: the scripted striker's tolerance (95% Wilson intervals)")
    print(f"striker at the model's speed: {at_model['success']:.0%} of {args.episodes}; success stays at "
          f"least half of that for speed x{speed_win[0]:g} to x{speed_win[1]:g} and a turn of "
          f"{angle_win[0]:g} to {angle_win[1]:g} deg; {args.out}/tolerance.json, tolerance.png")
    return 0

