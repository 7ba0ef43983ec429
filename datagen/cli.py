"""``python -m datagen``: render, validate, preview and benchmark datasets.

Every option is checked as it is parsed (each config's ``__post_init__``, with
:mod:`armstrike.checks`): a value out of range is one line and exit status 2, before any
folder is created.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, TypeVar

from tyro.conf import Positional

from armstrike import (
    UserError,
    check_at_least,
    check_choice,
    check_range,
    commit,
    cpu_model,
    probe_out,
    progress,
    renamed,
    run_cli,
    write_json,
)
from datagen.bench import bench_render
from datagen.config import PRESETS, RandomizationConfig, load_randomization
from datagen.frames import RenderJob, render_dataset
from datagen.preview import contact_sheet
from datagen.sequence import SequenceJob, render_sequences
from datagen.validate import validate_dataset
from sim.levels import LEVELS, bucket_range

__all__ = ["RenderBenchArgs", "PreviewArgs", "RenderArgs", "SequenceArgs", "ValidateArgs", "main"]

log = logging.getLogger(__name__)
R = TypeVar("R")


@dataclass(frozen=True)
class _RenderCommon:
    """What both renders take."""

    out: Path
    """Dataset folder. Rerunning the same command resumes an interrupted render."""
    seed: int = 0
    """Dataset seed; the same seed gives byte-identical files whatever --workers is."""
    resolution: int = 128
    """Square image size in pixels, 32 to 1024."""
    workers: int = 2
    """Local worker processes (each keeps its own PyBullet worlds)."""
    preset: Annotated[str, renamed("looks", "--preset")] = "full"
    """Randomisation preset: full, light or none."""
    config: Path | None = None
    """JSON file of RandomizationConfig fields (sim/randomization.py) overriding the preset's,
    e.g. {"max_distractors": 0, "ball_radii": [0.025]}."""
    backend: str = "local"
    """local (worker processes) or ray (the same shard function as Ray tasks)."""
    ray_address: str | None = None
    """Ray cluster address for --backend ray; default starts a local Ray."""
    overwrite: bool = False
    """Replace a dataset in --out that was made with another config or seed."""

    def _check_common(self, level: str, shard_size: int, levels: tuple[str, ...]) -> None:
        """The options both renders take (and their level, one of ``levels``, and shard size)."""
        check_at_least("--seed", self.seed, 0)
        check_range("--resolution", self.resolution, 32, 1024)
        check_at_least("--workers", self.workers)
        check_at_least("--shard-size", shard_size)
        check_choice("--looks", self.preset, sorted(PRESETS))
        check_choice("--backend", self.backend, ("local", "ray"))
        check_choice("--level", level, levels,
                     "the rolling level's frames are aim's" + ("" if "obstacles" in levels else
                                                               "; render-seq's strikes do not go round posts"))


MAX_FRAMES = 10_000_000
"""The most frames one dataset holds (``--frames``, also ``bench``'s): far more than any figure
needs, and a bound on what a typo sets rendering (10^12 frames spun silently)."""
MAX_EPISODES = 1_000_000
"""The most episodes one sequence dataset holds (``--episodes``): some 10^8 frames."""


_SECOND = "render more as a second dataset (vision train --extra-data reads both)"


def _check_count(option: str, value: int, high: int, bound: str, fix: str = _SECOND) -> None:
    """A count of at least 1 and at most ``high`` (``bound``: the constant's name, for the message)."""
    check_at_least(option, value)
    check_at_least(option, value, high=high, hint=f"{bound} (datagen/cli.py); {fix}")


DATAGEN_LEVELS = ("paper", "aim", "obstacles")
"""The levels ``render`` draws frames of (the rolling level's frames are aim's)."""
SEQUENCE_LEVELS = ("paper", "aim")
"""The levels ``render-seq`` plays strikes on: the ones its planner knows (a ball at rest,
nothing on the table but distractors)."""


@dataclass(frozen=True)
class RenderArgs(_RenderCommon):
    """Render a labelled, randomised dataset of top-down frames (resumable, deterministic)."""

    frames: int = 1000
    """Number of frames."""
    level: str = "paper"
    """Scene of an rl level (sim/levels.py): paper (the paper's camera and bucket, jittered
    by the preset's bucket_jitter_xy), aim (its wider camera, bucket and per-frame bucket
    range) or obstacles (aim's, with one or two posts a frame, labelled obstacle)."""
    shard_size: int = 256
    """Frames per shard (the unit of work and of resuming)."""
    depth: bool = False
    """Also write depth PNGs (uint16, 0.1 mm units)."""

    def __post_init__(self) -> None:
        _check_count("--frames", self.frames, MAX_FRAMES, "MAX_FRAMES")
        self._check_common(self.level, self.shard_size, DATAGEN_LEVELS)


@dataclass(frozen=True)
class SequenceArgs(_RenderCommon):
    """Render strike episodes at the control rate (60 frames/s), with per-frame ground truth and phases."""

    episodes: int = 100
    """Number of episodes (each one scripted strike, from the reset until the ball settles;
    the looks are drawn once per episode)."""
    level: str = "aim"
    """Level (sim/levels.py): aim (the default; solid distractors) or paper. The strike's speed
    estimate is calibrated on aim."""
    exposure_s: float = 0.0
    """Motion blur: average the RGB over this many seconds before each frame, 0 to one control
    step (1/60 s); the mask and ground truth stay the frame's own."""
    shard_size: int = 16
    """Episodes per shard (the unit of work and of resuming)."""

    def __post_init__(self) -> None:
        _check_count("--episodes", self.episodes, MAX_EPISODES, "MAX_EPISODES")
        self._check_common(self.level, self.shard_size, SEQUENCE_LEVELS)
        control_dt = LEVELS[self.level].world.physics.control_dt_s
        check_range("--exposure-s", self.exposure_s, 0.0, control_dt + 1e-12,
                    hint=f"use 0 to one control step ({control_dt:.6f} s)")


@dataclass(frozen=True)
class ValidateArgs:
    """Check a dataset: manifest, every file's presence and hash, sizes, mask values, metadata."""

    path: Positional[Path]
    """Dataset folder."""


@dataclass(frozen=True)
class PreviewArgs:
    """Write a contact sheet of frames with masks overlaid and the true centres marked."""

    path: Positional[Path]
    """Dataset folder."""
    out: Path = Path("sheet.png")
    """Output PNG."""
    count: int = 16
    """Frames to show."""
    columns: int = 4
    """Frames per row."""

    def __post_init__(self) -> None:
        check_at_least("--count", self.count)
        check_at_least("--columns", self.columns)


@dataclass(frozen=True)
class RenderBenchArgs:
    """Measure frames/s and the workers' resident memory over a long render."""

    frames: int = 5000
    """Frames to render (50000 for the memory-flatness figure in the README)."""
    workers: int = 2
    """Worker processes."""
    resolution: int = 128
    """Image size in pixels."""
    out: Path | None = None
    """Render here instead of a temporary folder (kept afterwards): a new or empty folder; the
    figures also go to OUT/bench.json, with the CPU, the commit and the wall time."""

    def __post_init__(self) -> None:
        _check_count("--frames", self.frames, MAX_FRAMES, "MAX_FRAMES", "a bench needs a few thousand")
        check_at_least("--workers", self.workers)
        check_range("--resolution", self.resolution, 32, 1024)


def _randomization(args: RenderArgs | SequenceArgs) -> RandomizationConfig:
    """The preset, with the --config file's overrides (sim.randomization.load_randomization)."""
    if args.config is None:
        return load_randomization(args.preset)
    try:
        return load_randomization(args.config, base=args.preset)
    except UserError as exc:
        raise UserError(f"--config {exc}") from None


class _Bar:
    """A progress bar drawn from the first ``progress(done, total)`` call on, so that a render
    refused before it starts (a folder another render holds) prints its one line alone.

    ``update`` (not ``refresh``) so that the bar redraws only as often as it is allowed
    to: in a log file, once a minute (:func:`armstrike.progress`).
    """

    def __init__(self, **kwargs: Any) -> None:
        self.kwargs = kwargs
        self.bar: Any = None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            self.bar = progress(**self.kwargs)
        if done > self.bar.n:
            self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _run(render_fn: Callable[..., R], job: RenderJob | SequenceJob, args: RenderArgs | SequenceArgs,
         unit: str, desc: str) -> R:
    """``render_fn(job, args.out, ...)`` with the run options of ``args`` and a progress bar
    counting the job's items (``unit``: frame, episode)."""
    bar = _Bar(total=job.n_items, unit=unit, desc=desc, smoothing=0.1)
    try:
        return render_fn(job, args.out, workers=args.workers, backend=args.backend,
                         ray_address=args.ray_address, overwrite=args.overwrite, progress=bar)
    finally:
        bar.close()


def render(args: RenderArgs) -> int:
    """Render (or resume) a dataset and print where it went."""
    level = LEVELS[args.level]
    job = RenderJob(frames=args.frames, seed=args.seed, resolution=args.resolution,
                    shard_size=args.shard_size, depth=args.depth, preset=args.preset,
                    randomization=_randomization(args), scene=level.world,
                    bucket_xy_range_m=bucket_range(level.scene))
    result = _run(render_dataset, job, args, unit="frame", desc="render")
    balance = ", ".join(f"{k} {v:.2%}" for k, v in result.class_fraction.items())
    print(f"dataset: {result.path} ({result.frames} frames, {result.rendered_frames} rendered now "
          f"at {result.frames_per_second:.0f} frames/s)")
    print(f"class balance (pixels): {balance}")
    return 0


def render_seq(args: SequenceArgs) -> int:
    """Render (or resume) a sequence dataset and print where it went."""
    level = LEVELS[args.level]
    job = SequenceJob(episodes=args.episodes, seed=args.seed, resolution=args.resolution,
                      shard_size=args.shard_size, preset=args.preset, randomization=_randomization(args),
                      level=args.level, scene=level.world, level_scene=level.scene, robot=level.robot,
                      solid_distractors=level.solid_distractors, exposure_s=args.exposure_s)
    result = _run(render_sequences, job, args, unit="episode", desc="render-seq")
    print(f"dataset: {result.path} ({result.episodes} episodes, {result.frames} frames; "
          f"{result.rendered_episodes} episodes, {result.rendered_frames} frames rendered now "
          f"at {result.frames_per_second:.0f} frames/s)")
    print("outcomes: " + ", ".join(f"{k} {v}" for k, v in result.outcomes.items()))
    return 0


def validate(args: ValidateArgs) -> int:
    """Print every problem of a dataset; exit 1 if there is any."""
    problems = validate_dataset(args.path)
    for p in problems:
        print(p)
    if problems:
        print(f"{args.path}: {len(problems)} problem(s)")
        return 1
    print(f"{args.path}: valid")
    return 0


def preview(args: PreviewArgs) -> int:
    """Write a contact sheet."""
    if not (args.path / "dataset.json").exists():
        raise UserError(f"{args.path} is not a dataset (no dataset.json): render one with python -m datagen render")
    probe_out(args.out, file=True)  # before the first frame is read: an --out that cannot be written is refused now
    out = contact_sheet(args.path, args.out, count=args.count, columns=args.columns)
    print(f"contact sheet: {out}")
    return 0


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def bench(args: RenderBenchArgs) -> int:
    """Render a benchmark dataset and print throughput and memory figures."""
    bar = _Bar(total=args.frames, unit="frame", desc="benchmark")
    try:
        result = bench_render(args.frames, args.workers, args.resolution, out=args.out, progress=bar)
    finally:
        bar.close()
    rss = [s[2] for s in result.samples]
    print(f"frames: {result.frames} at {result.resolution}x{result.resolution}, workers: {result.workers}")
    print(f"throughput: {result.frames_per_second:.1f} frames/s ({result.seconds:.1f} s, process start included)")
    if rss:
        print(f"resident memory (main + workers): start {rss[0]:.0f} MiB, peak {max(rss):.0f} MiB, "
              f"last {rss[-1]:.0f} MiB, growth after the first 10% {result.rss_growth_mb():+.1f} MiB")
    if args.out is not None:
        write_json(args.out / "bench.json", {
            "frames": result.frames, "workers": result.workers, "resolution": result.resolution,
            "seconds": result.seconds, "frames_per_s": result.frames_per_second,
            "rss_mib": {"start": rss[0], "peak": max(rss), "last": rss[-1],
                        "growth_after_first_10pct": _finite(result.rss_growth_mb())} if rss else None,
            "cpu_model": cpu_model(), "commit": commit(), "cores": os.cpu_count()}, indent=1)
    return 0


COMMANDS = {
    "render": (RenderArgs, render),
    "render-seq": (SequenceArgs, render_seq),
    "validate": (ValidateArgs, validate),
    "preview": (PreviewArgs, preview),
    "benchmark": (RenderBenchArgs, bench),
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m datagen``; returns the exit status."""
    return run_cli("python -m datagen", "Render and check labelled top-down datasets.", COMMANDS, argv,
                   aliases={"bench": "benchmark"})
