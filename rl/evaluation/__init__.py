"""Evaluation and reports: seeded episodes, the paper's protocols, the level report, plots, benchmarks."""
