"""Perception: what an env sees turned into ball and bucket estimates, as wrappers.

:mod:`~rl.perception.core` (views, estimates, sources, filters, the batched estimator),
:mod:`~rl.perception.tracking` (the tracker filter, vision's BallTracker per env),
:mod:`~rl.perception.colour_detector` (the colour-threshold stand-in).
"""
