"""``python -m rl``: train PPO, evaluate with the paper's protocol, benchmark the envs."""

from __future__ import annotations

from collections.abc import Sequence

from armstrike import run_cli
from rl.evaluation.bench import BenchArgs, bench
from rl.evaluation.calibration_bench import CalibrationBenchArgs, calibration_benchmark
from rl.evaluation.demo_report import ReportArgs, report
from rl.evaluation.evaluate import EvaluateArgs, evaluate
from rl.evaluation.level_report import LevelReportArgs, level_report
from rl.evaluation.noise_fit import FitNoiseArgs, fit_noise
from rl.evaluation.results_page import BudgetArgs, ResultsArgs, budget, results
from rl.evaluation.scan import ScanArgs, scan
from rl.evaluation.scenes import ScenesArgs, scenes
from rl.training.config import TrainArgs
from rl.training.export import ExportArgs, export
from rl.training.recipe import train_defaults
from rl.training.train import train
from rl.training.tune import TuneArgs, tune

__all__ = ["COMMANDS", "main"]

COMMANDS = {
    "train": (TrainArgs, train),
    "tune": (TuneArgs, tune),
    "export": (ExportArgs, export),
    "evaluate": (EvaluateArgs, evaluate),
    "benchmark": (BenchArgs, bench),
    "report": (ReportArgs, report),
    "scan": (ScanArgs, scan),
    "level-report": (LevelReportArgs, level_report),
    "calibration-benchmark": (CalibrationBenchArgs, calibration_benchmark),
    "fit-noise": (FitNoiseArgs, fit_noise),
    "scenes": (ScenesArgs, scenes),
    "results": (ResultsArgs, results),
    "budget": (BudgetArgs, budget),
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m rl``; returns the exit status."""
    return run_cli(
        "python -m rl",
        "BucketStrike: tune and train PPO (or SAC, TQC), evaluate it with the paper's Fig. 9 protocol and the level reports, time the envs (benchmark).",
        COMMANDS,
        argv,
        defaults={"train": train_defaults},
        aliases={"bench": "benchmark"},
    )
