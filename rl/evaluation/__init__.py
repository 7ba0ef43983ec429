"""Evaluation and reports: seeded paired episodes (:mod:`~rl.evaluation.rollouts`), the paper's
protocol (``evaluate``), the level report (``level_report``, its text in ``level_text``), the
demo report, plots, the landing scan, and the benchmarks (``bench``, ``timing``, ``bench_profile``)."""
