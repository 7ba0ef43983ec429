"""``python -m vision``: ``train`` the segmentation network, ``benchmark`` a checkpoint,
``track-benchmark`` the 3-D ball tracker on strike episodes, ``fit-tracker`` its noise to a detector,
``quantize`` a checkpoint's network to int8 behind an accuracy gate, ``pareto`` detectors' error
against their cost in the loop per runtime."""

from __future__ import annotations

import os
from collections.abc import Sequence

from armstrike import run_cli, write_json
from vision.config import (
    BenchmarkArgs,
    DetectorTrainArgs,
    FitTrackerArgs,
    ParetoArgs,
    QuantizeArgs,
    TrackBenchmarkArgs,
)
from vision.report import precision_line

__all__ = ["main"]


def _train(args: DetectorTrainArgs) -> int:
    from vision.train import train

    train(args)
    out = args.resume or args.out
    print(f"wrote {out}/ (best/ is the checkpoint to load; last/ resumes; tb/ for TensorBoard)")
    return 0


def _benchmark(args: BenchmarkArgs) -> int:
    from vision.benchmark import benchmark

    metrics = benchmark(args)
    print(precision_line(metrics))
    if args.runtimes:
        from vision.quantize import compare_runtimes

        doc = compare_runtimes(args.checkpoint, args.data, args.runtimes, args.max_frames, args.batch_size,
                               args.threads)
        write_json(args.out / "runtimes.json", doc, indent=1)
    print(f"wrote {args.out}/report.md, metrics.json" + (", runtimes.json" if args.runtimes else "") + " and plots")
    return 0


def _quantize(args: QuantizeArgs) -> int:
    from vision.quantize import quantize

    quantize(args)
    return 0


def _pareto(args: ParetoArgs) -> int:
    from vision.pareto import pareto

    pareto(args)
    print(f"wrote {args.out}/pareto.md and pareto.json" + (f", and the table into {args.doc}" if args.doc else ""))
    return 0


def _track_benchmark(args: TrackBenchmarkArgs) -> int:
    from vision.tracking.benchmark import track_benchmark

    track_benchmark(args)
    print(f"wrote {args.out}/report.md, metrics.json, episodes.jsonl, frames.jsonl and plots")
    return 0


def _fit_tracker(args: FitTrackerArgs) -> int:
    from vision.tracking.fit import fit_tracker

    doc = fit_tracker(args)
    res = doc["residuals"]
    print("fitted: " + ", ".join(f"{k} {v:.4g}" for k, v in doc["fields"].items()) +
          f" ({res['frames_whole']} whole and {res['frames_partial']} partly hidden balls; the detector missed "
          f"{res['detector_missed']} of {res['frames_with_true_ball']})")
    print(f"wrote {doc['path']} (Detector.load reads it: track-benchmark and rl's tracker mode use it)")
    return 0


COMMANDS = {"train": (DetectorTrainArgs, _train), "benchmark": (BenchmarkArgs, _benchmark),
            "track-benchmark": (TrackBenchmarkArgs, _track_benchmark),
            "fit-tracker": (FitTrackerArgs, _fit_tracker), "quantize": (QuantizeArgs, _quantize),
            "pareto": (ParetoArgs, _pareto)}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m vision``; returns the exit status."""
    os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    return run_cli("python -m vision", "Train and benchmark the ResNet18-UNet ball/bucket detector and the 3-D ball tracker.",
                   COMMANDS, argv)
