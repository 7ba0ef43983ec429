"""``python -m vision``: ``train`` the segmentation network, ``benchmark`` a checkpoint."""

from __future__ import annotations

import os
from collections.abc import Sequence

from armstrike import run_cli
from vision.config import BenchmarkArgs, TrainArgs

__all__ = ["main"]


def _train(args: TrainArgs) -> int:
    from vision.train import train

    train(args)
    out = args.resume or args.out
    print(f"wrote {out}/ (best/ is the checkpoint to load; last/ resumes; tb/ for TensorBoard)")
    return 0


def _benchmark(args: BenchmarkArgs) -> int:
    from vision.benchmark import benchmark

    benchmark(args)
    print(f"wrote {args.out}/report.md, metrics.json and plots")
    return 0


COMMANDS = {"train": (TrainArgs, _train), "benchmark": (BenchmarkArgs, _benchmark)}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m vision``; returns the exit status."""
    os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    return run_cli("python -m vision", "Train and benchmark the ResNet18-UNet ball/bucket detector.",
                   COMMANDS, argv)
