"""The 3-D ball tracker: a stream of silhouettes -> the ball's position, velocity and radius.

The core (numpy and :mod:`kinematics` only; never torch, :mod:`vision.detector`, sim,
datagen or rl, an import-linter contract in ``pyproject.toml`` keeps it so):

* :mod:`~vision.tracking.tracker`: :class:`BallTracker`, the extended Kalman filter, made of
  the parts below;
* :mod:`~vision.tracking.types`: its config, per-frame input and per-frame output;
* :mod:`~vision.tracking.state`: the filter's state, which the tracker hands its parts;
* :mod:`~vision.tracking.scene`: the table, the plausible region and the bucket;
* :mod:`~vision.tracking.projection`: a sphere seen through the pinhole camera;
* :mod:`~vision.tracking.motion`: the regimes' motion model;
* :mod:`~vision.tracking.acquisition`: plausibility, confirmation of a new track, restarts;
* :mod:`~vision.tracking.radius`: the ball's radius from its silhouettes on the table;
* :mod:`~vision.tracking.bucket`: flight against the bucket's rim and walls;
* :mod:`~vision.tracking.window`: the fast path's window around the predicted ball.

The tools beside it (imported by name, not from here): :mod:`~vision.tracking.manifest`
(a sequence dataset's scene), :mod:`~vision.tracking.noise` (a checkpoint's
``tracker.json``) and :mod:`~vision.tracking.fit` (``python -m vision fit-tracker``),
:mod:`~vision.tracking.episode`, :mod:`~vision.tracking.benchmark`,
:mod:`~vision.tracking.metrics` and :mod:`~vision.tracking.report` (``python -m vision
track-benchmark``).
"""

from __future__ import annotations

from vision.tracking.projection import SphereView
from vision.tracking.state import FilterState, Regime
from vision.tracking.tracker import BallTracker, Outcome
from vision.tracking.types import (
    BallObservation,
    TrackerConfig,
    TrackState,
    tracker_config_for_scene,
)
from vision.tracking.window import next_window

__all__ = [
    "BallObservation", "BallTracker", "FilterState", "Outcome", "Regime", "SphereView", "TrackState", "TrackerConfig",
    "next_window", "tracker_config_for_scene",
]
