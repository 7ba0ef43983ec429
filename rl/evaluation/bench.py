"""``python -m rl benchmark``: env steps per second in oracle mode (one core) and in detector mode.

Oracle mode runs one env in this process (one core) under two policies: uniform
random actions (125-step episodes that rarely touch the ball) and the scripted
striker (short episodes that each end in a phase 2 roll-out); resets and roll-outs
are included. Detector mode steps ``n_envs`` envs the way ``python -m rl train`` does
(``--vec pool``: one worker process per core, each rendering its chunk of envs and
detecting their frames in one batch, :class:`rl.vec.chunked_subproc.ChunkedSubprocVecEnv`);
``--vec pool subproc`` also times SB3's SubprocVecEnv with a one-thread detector per env.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from armstrike import UserError, check_at_least, commit, cpu_model, probe_out, write_json
from rl.env.observation import PAPER_LAYOUT
from rl.evaluation.bench_profile import profile_tracking_step
from rl.evaluation.timing import bench_detector, bench_oracle, bench_tracker, bench_tracking_step
from rl.perception.colour_detector import COLOUR
from rl.perception.config import PerceptionConfig
from rl.perception.detectors import DetectorSpec
from rl.perception.factory import make_perception
from rl.perception.options import PerceptionArgs
from rl.spec import resolve_spec
from rl.vec.factory import VecKind, check_n_envs, usable_cores
from sim import SceneConfig
from vision.runtime import check_runtime

__all__ = ["BenchArgs", "bench"]


@dataclass(frozen=True)
class BenchArgs(PerceptionArgs):
    """Time the BucketStrike envs: oracle mode, then the perceiving envs (the perception options;
    without --detector, the colour stand-in) in each of --backends."""

    steps: int = 20_000
    """Env steps per oracle-mode measurement."""
    detector_steps: int = 1_500
    """Env steps (summed over envs) for the detector-mode measurement."""
    n_envs: int = 16
    """Envs in detector mode (split over one worker process per core)."""
    vec: tuple[VecKind, ...] = ("pool",)
    """Detector mode's vector envs to time: "pool" (what training uses), "subproc", "dummy"."""
    backends: tuple[str, ...] = ("auto",)
    """The checkpoint's network runtimes to time: "auto" (what the envs pick: the fastest
    measured on this CPU, vision.runtime) and/or any of torch, onnxruntime, openvino,
    openvino-int8, onnxruntime-int8."""
    tracker: bool = False
    """Also time tracker mode on a rolling ball (the aim level), with the fast path's window
    and with the full frame every step."""
    profile: bool = False
    """With --tracker, also profile the tracking step (8 envs in this process, the windows by
    --window-detector if given) and print where its time goes; OUT/profile.txt holds the
    profiler's table."""
    seed: int = 0
    """Seed of the envs and the random actions."""
    out: Path | None = None
    """Also write the figures to OUT/bench.json."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.backend != "auto":
            raise UserError(f"--backend {self.backend}: the bench times each of --backends: give --backends {self.backend}")
        check_at_least("--steps", self.steps)
        check_at_least("--detector-steps", self.detector_steps)
        check_n_envs(self.n_envs)
        check_at_least("--window-px", self.window_px)
        check_at_least("--seed", self.seed, 0)
        for backend in self.backends:
            check_runtime(backend, "--backends")
        if not self.tracker:
            for option, given in (("--profile", self.profile), ("--window-detector", self.window_detector is not None),
                                  ("--window-px", self.window_px != BenchArgs.window_px),
                                  ("--sensor-px", self.sensor_px != 0),
                                  ("--native-detector", self.native_detector is not None)):
                if given:
                    raise UserError(f"{option} works on the tracking step: add --tracker")


_OWN = ("window_px", "window_detector", "detect_every", "detector_backend")
"""Perception options the bench sets itself in each measurement."""


def _native(args: BenchArgs) -> dict[str, Any]:
    """The tracker-mode envs' other perception settings: the native reads (none without
    --sensor-px), the camera model and the latency, where given."""
    return {k: v for k, v in args.overrides().items() if k not in _OWN and k != "appearance"}


def _detector_mode(args: BenchArgs) -> dict[str, Any]:
    """The detector-mode envs' camera model and latency, where given (no native reads there)."""
    return {k: v for k, v in _native(args).items() if k in ("calibration", "latency_frames")}


def _resolved(args: BenchArgs, detector: str, backend: str, source: str, window_px: int = 0,
              window_detector: str | None = None) -> DetectorSpec:
    """The detector spec the envs of one measurement run: ``backend`` "auto" measured and named
    once (:func:`rl.spec.resolve_spec`), as every env's spec is."""
    if detector == COLOUR:
        return DetectorSpec(COLOUR, "torch")
    env = "BucketStrikeAim-Tracker-v0" if source == "tracker" else "BucketStrike-Detector-v0"
    overrides = {"window_px": window_px, "window_detector": window_detector, **_native(args)} if source == "tracker" else {}
    spec = resolve_spec(env, detector, detector_backend=backend, **overrides).detector
    assert spec is not None
    return spec


def _runtimes(spec: DetectorSpec) -> dict[str, str]:
    return {"detector": spec.backend, **({"native": spec.native_backend} if spec.native is not None else {})}


def _label(spec: DetectorSpec) -> str:
    """The runtimes a measurement ran, for its line."""
    if not spec.is_checkpoint:
        return "no network"
    return spec.backend + (f"; native reads {spec.native_backend}" if spec.native is not None else "")


def _profile(args: BenchArgs, spec: str, backend: str, window_detector: str | None) -> dict[str, Any]:
    """Profile the tracking step and print its stages (:mod:`rl.evaluation.bench_profile`)."""
    name = "profile.txt" if backend == "torch" else f"profile_{backend}.txt"
    prof = profile_tracking_step(8, spec, args.window_px, args.seed, backend, window_detector, out=args.out,
                                 name=name, overrides=_native(args))
    if prof["nested_stages"]:
        print(f"warning: profile stages nest ({prof['nested_stages']}): their sum counts time twice")
    net = "the detector" if window_detector is None else window_detector
    print(f"profile of a tracker-mode step ({args.window_px} px windows by {net}, {backend}; 8 envs in one "
          f"process, one core, {100 * prof['windowed_share']:.0f} % windowed): {prof['unprofiled_ms']:.2f} ms "
          f"per env step unprofiled, {prof['profiled_ms']:.2f} ms under cProfile, of which")
    for stage, ms in prof["stages_ms"].items():
        print(f"  {stage:36s} {ms:6.2f} ms")
    rest = prof["profiled_ms"] - sum(prof["stages_ms"].values())
    print(f"  {'the rest (vector env, observation, ...)':36s} {rest:6.2f} ms")
    return prof


def bench(args: BenchArgs) -> int:
    """Print (and optionally write) the steps-per-second figures; returns 0."""
    import torch

    if args.out is not None:  # before the first measurement: an --out that cannot be written is refused now
        probe_out(args.out)
    torch.set_num_threads(1)
    t_start = time.perf_counter()
    figures: dict[str, Any] = {"args": asdict(replace(args, out=str(args.out) if args.out else None)),
                               "cpu_model": cpu_model(), "commit": commit(), "cores": os.cpu_count()}
    print(f"CPU: {figures['cpu_model']}, {figures['cores']} cores")
    figures["oracle_random_steps_per_s_per_core"] = bench_oracle(args.steps, "random", args.seed)
    print(f"oracle mode, random actions:  {figures['oracle_random_steps_per_s_per_core']:8.0f} "
          "env steps/s on one core (125-step episodes)")
    figures["oracle_striker_steps_per_s_per_core"] = bench_oracle(args.steps, "striker", args.seed)
    print(f"oracle mode, scripted striker: {figures['oracle_striker_steps_per_s_per_core']:8.0f} "
          "env steps/s on one core (short episodes, each with a phase 2 roll-out)")
    spec = args.detector if args.detector is not None else COLOUR
    figures["detector"] = spec
    what = ("the built-in colour-threshold stand-in (no --detector CKPT given, NOT the ResNet18-UNet)"
            if args.detector is None else f"detector {spec}")
    looks = args.appearance or "the detector's own"
    every = "every step" if args.detect_every == 1 else f"every {args.detect_every} steps and at resets"
    layouts = {"pool": f"in {min(args.n_envs, usable_cores())} workers (each detects its chunk in one batch)",
               "subproc": "one per process (SubprocVecEnv, a one-thread detector each)",
               "dummy": "in this process (one batch)"}
    if not args.backends:
        raise UserError("--backends: name at least one runtime (auto, torch, onnxruntime, openvino, openvino-int8, "
                        "onnxruntime-int8)")
    backends = args.backends if args.detector is not None else ("torch",)  # the stand-in has no network
    for backend in backends:
        resolved = _resolved(args, spec, backend, "detector")
        if resolved.is_checkpoint and resolved.backend != "torch":  # export once here, not in every worker
            make_perception(PerceptionConfig(source="detector"), SceneConfig(), PAPER_LAYOUT, replace(resolved, device="cpu"))
        for vec in args.vec:
            rate = bench_detector(args.detector_steps, args.n_envs, resolved, args.seed, args.detect_every,
                                  args.appearance, vec, backend, overrides=_detector_mode(args))
            key = f"detector_steps_per_s_{vec}" + ("" if backend == "torch" else f"_{backend}")
            figures[key] = rate
            if vec == args.vec[0] and backend == backends[0]:
                figures["detector_steps_per_s"] = rate
            figures.setdefault("runtimes", {})[f"detector_{backend}"] = _runtimes(resolved)
            print(f"detector mode, {args.n_envs} envs {layouts[vec]}: {rate:8.0f} env steps/s with {what} "
                  f"({_label(resolved)}) in the loop, detecting {every}; appearance {looks}")
    if args.window_detector is not None and args.detector is None:
        raise UserError("--window-detector replaces a checkpoint's network on the windows: give --detector CKPT too")
    if args.tracker:
        windows = [None] if args.window_detector is None else [None, args.window_detector]
        for backend in backends:
            for px, win in [(args.window_px, w) for w in windows] + [(0, None)]:
                resolved = _resolved(args, spec, backend, "tracker", px, win)
                rate, share = bench_tracker(args.n_envs, resolved, px, args.seed, args.vec[0], backend,
                                            window_detector=win, overrides=_native(args))
                key = (f"tracker_steps_per_s_window{px}" + ("" if backend == "torch" else f"_{backend}")
                       + ("" if win is None else "_window_detector"))
                figures[key], figures[key + "_windowed_share"] = rate, share
                how = f"a {px} px window once locked ({100 * share:.0f} % of steps)" if px else "the full frame"
                if args.sensor_px:
                    how += (f", read at {args.sensor_px} px native ({args.native_window_px} px windows, the "
                            "ball and bucket of full frames again)")
                net = "" if win is None else f", windows segmented by {win}"
                figures.setdefault("runtimes", {})[key] = _runtimes(resolved)
                print(f"tracker mode, {args.n_envs} envs, a rolling ball: {rate:8.0f} env steps/s with {what} "
                      f"({_label(resolved)}{net}) on {how}, every step")
            for win in windows:
                resolved = _resolved(args, spec, backend, "tracker", args.window_px, win)
                ms, share = bench_tracking_step(8, resolved, args.window_px, args.seed, backend, win,
                                                overrides=_native(args))
                key = "tracking_step_ms" + ("" if backend == "torch" else f"_{backend}") + (
                    "" if win is None else "_window_detector")
                figures[key] = ms
                net = "the detector" if win is None else win
                print(f"tracking step (render a {args.window_px} px window, detect with {net} ({_label(resolved)}), "
                      f"filter), 8 envs in one process, one core: {ms:.2f} ms per frame "
                      f"({100 * share:.0f} % of frames windowed)")
            if args.profile:
                figures["profile" + ("" if backend == "torch" else f"_{backend}")] = _profile(
                    args, spec, backend, windows[-1])
    print(f"cores available: {os.cpu_count()}")
    if args.out is not None and args.profile:
        print(f"wrote {args.out}/profile*.txt")
    figures["wall_time_s"] = time.perf_counter() - t_start
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        write_json(args.out / "bench.json", figures, indent=2)
        print(f"wrote {args.out}/bench.json")
    return 0
