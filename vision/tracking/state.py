"""The filter's state in one episode: the estimate and the flags of its regime.

:class:`FilterState` is the one mutable record that :class:`~vision.tracking.tracker.BallTracker`
owns and hands to its parts: the motion model (:class:`~vision.tracking.motion.MotionModel`)
moves it, the acquisition (:class:`~vision.tracking.acquisition.Acquisition`) reads it to
start a track, the tracker's measurement update corrects it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

__all__ = ["FilterState", "Regime"]

Regime = Literal["none", "table", "air", "bucket"]
"""Where the ball is as the filter models it (``"none"``: no track yet)."""


@dataclass
class FilterState:
    """The extended Kalman filter's estimate and its regime's flags.

    Attributes:
        x: ``(7,)`` ``(x, y, z, vx, vy, vz, R)``, world metres, m/s, metres (``R``, the ball's
            radius, a state in flight only: see ``radius_open``).
        P: ``(7, 7)`` covariance of ``x``.
        regime: the motion regime.
        moved: the ball has been struck (or was first seen moving); until then it is held at rest.
        landed: in the bucket, the ball is down on its floor.
        slide_s: seconds since the strike while a struck ball slides on the table (None: rolling).
        radius_open: ``R`` is a state of the filter (in flight), not the table's estimate.
    """

    x: np.ndarray
    P: np.ndarray
    regime: Regime = "none"
    moved: bool = False
    landed: bool = False
    slide_s: float | None = None
    radius_open: bool = False

    @classmethod
    def empty(cls) -> FilterState:
        """No estimate yet (NaN), regime ``"none"``."""
        return cls(np.full(7, np.nan), np.full((7, 7), np.nan))
