"""The ball's radius from its silhouettes on the table (:class:`BallRadius`, a part of
:class:`vision.tracking.tracker.BallTracker`).

Each whole silhouette of a ball on the table gives a radius: the one that puts a ball of that
apparent radius on the plane ``z = table_top_z + R``. Resting frames and rolling frames are
not worth the same. A resting ball covers the same pixels frame after frame, so its frames
repeat one mask's pixel quantisation (val_s103's true masks: identical radii in 30 of 40
episodes, their mean off by 0.23 mm median, 0.50 mm p95, which is 10-20 mm of height in the
air); they count as one sample of std ``rest_sigma_m``. A rolling ball is on other pixels in
each frame, so each rolling frame is a sample of its own (std ``rolling_sigma_m``; there:
0.25 mm, their mean off by 0.07 mm median).

Each kind's robust mean (median +- 3 MAD), then the two weighted by their variances. That
mean is the radius the silhouettes on the table show (``apparent``); the ball's (``value``)
is it clipped to the radius range. They part where a detector sees the ball on the table a
few per cent larger or smaller than it is (its shadow, the table's colour: runs/aim/vision_seq
on val2_s104, per episode 1.00 +- 0.03 of the true radius, 0.83-1.12 at worst), which off
the table it does not (there 0.92-1.02 in those episodes).
"""

from __future__ import annotations

import math

import numpy as np

from vision.tracking.projection import SphereView
from vision.tracking.types import TrackerConfig

__all__ = ["BallRadius", "RadiusEstimate"]


class RadiusEstimate:
    """Resting and rolling samples of the ball's radius and their combined estimate, metres
    (``value``, in the range; ``apparent``: the samples' own, unclipped).

    Args:
        prior_m: the radius until there is a sample.
        range_m: ``(min, max)`` plausible radii; the estimate is clipped to it.
        max_samples: samples kept of each kind (the newest).
        rest_sigma_m: error of the resting frames' mean (one mask's quantisation).
        rolling_sigma_m: error of one rolling frame's radius.
    """

    def __init__(self, prior_m: float, range_m: tuple[float, float], max_samples: int,
                 rest_sigma_m: float, rolling_sigma_m: float) -> None:
        self.prior_m, self.range_m, self.max_samples = prior_m, range_m, max_samples
        self.rest_sigma_m, self.rolling_sigma_m = rest_sigma_m, rolling_sigma_m
        self.resting: list[float] = []
        self.rolling: list[float] = []
        self.value = prior_m
        self.apparent = prior_m

    def add_resting(self, radius_m: float) -> float:
        """One resting frame's radius; returns the new estimate."""
        return self._add(self.resting, radius_m)

    def add_rolling(self, radius_m: float) -> float:
        """One rolling frame's radius (on other pixels than the last one's); returns the new estimate."""
        return self._add(self.rolling, radius_m)

    def _add(self, samples: list[float], radius_m: float) -> float:
        samples.append(float(radius_m))
        del samples[:-self.max_samples]
        weight = total = 0.0
        if self.resting:
            w = 1.0 / self.rest_sigma_m**2
            weight, total = w, w * _robust_mean(self.resting)
        if self.rolling:
            w = len(self.rolling) / self.rolling_sigma_m**2
            weight, total = weight + w, total + w * _robust_mean(self.rolling)
        lo, hi = self.range_m
        self.apparent = total / weight
        self.value = min(max(self.apparent, lo), hi)
        return self.value


def _robust_mean(values: list[float]) -> float:
    """Mean of the values within 3 MAD of their median (at most ``max_samples``: plain Python
    beats numpy here)."""
    med = _median(values)
    mad = 1.4826 * _median([abs(a - med) for a in values]) + 1e-5
    inliers = [a for a in values if abs(a - med) <= 3 * mad]
    return sum(inliers) / len(inliers)


def _median(values: list[float]) -> float:
    s, n = sorted(values), len(values)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


class BallRadius:
    """The ball's radius in an episode (``value``, metres) and the tests the tracker makes with
    it on the table: a part of :class:`~vision.tracking.tracker.BallTracker`.

    Args:
        config: the radius range, the samples' errors and the table's height.
        view: the episode's sphere model.
        radius_m: the ball's radius if known (then not estimated), metres; None: estimated from
            the silhouettes on the table, from ``config.radius_prior_m``.

    Attributes:
        value: the radius in use, metres.
        fixed: the radius was given (never estimated).
        estimate: the resting and rolling samples (:class:`RadiusEstimate`).
    """

    def __init__(self, config: TrackerConfig, view: SphereView, radius_m: float | None = None) -> None:
        c = self.config = config
        self.view = view
        self.fixed = radius_m is not None
        self.value = float(radius_m) if radius_m is not None else c.radius_prior_m
        self.estimate = RadiusEstimate(self.value, c.radius_range_m, c.radius_max_samples, c.radius_rest_sigma_m,
                                       c.radius_rolling_sigma_m)
        self._sample_xy = np.full(2, np.nan)  # where the last rolling sample was taken

    def plane_radius(self, z: np.ndarray) -> float:
        """The radius that puts a ball seen as ``z`` ``(u, v, r)`` on the table, metres (linearised
        about the current ``R``: r is R over a depth that changes by the 1-4 mm that R does,
        micrometres off)."""
        view, R = self.view, self.value
        r_model = view.measure_one(view.on_plane(z[:2], self.config.table_top_z + R, R), R)[2]
        return float(R * z[2] / r_model)

    def add_resting(self, z: np.ndarray) -> None:
        """A resting frame's whole silhouette ``z`` ``(u, v, r)``: a sample; the radius re-estimated."""
        self.value = self.estimate.add_resting(self.plane_radius(z))

    def add_rolling(self, z: np.ndarray, xyz: np.ndarray) -> None:
        """A rolling frame's whole silhouette ``z`` of a ball on the table at ``xyz`` ``(3,)``: a
        sample if the ball is on other pixels than at the last sample and the radius agrees with
        a ball on the table (within 3 sigma)."""
        c = self.config
        if self.fixed or math.hypot(xyz[0] - self._sample_xy[0], xyz[1] - self._sample_xy[1]) < c.radius_sample_step_m:
            return  # (NaN, before the first sample, compares False)
        if abs(z[2] - self.least_r(xyz, on_table=True)) > 3 * c.sigma_r_px:
            return
        self._sample_xy = xyz[:2].copy()
        self.value = self.estimate.add_rolling(self.plane_radius(z))

    def from_state(self, x: np.ndarray) -> None:
        """In flight, the radius is the filter's: ``x[6]`` clipped to the range (in place), then used."""
        lo, hi = self.config.radius_range_m
        x[6] = min(max(x[6], lo), hi)
        self.value = float(x[6])

    def flight_variance(self) -> float:
        """The radius's variance when it joins the filter's state, metres^2:
        ``radius_flight_sigma_m`` squared (the range's spread if the table gave no sample: a
        track that starts in the air), 0 if the radius was given."""
        c, est = self.config, self.estimate
        sigma = c.radius_flight_sigma_m if est.resting or est.rolling else max(
            c.radius_flight_sigma_m, (c.radius_range_m[1] - c.radius_range_m[0]) / math.sqrt(12))
        return 0.0 if self.fixed else sigma**2

    def table_scale(self) -> float:
        """The radius the ball shows on the table over its radius ``R`` (1 unless the silhouettes
        there say a radius outside the range: then the detector's bias, within
        ``radius_table_bias_max``)."""
        if self.fixed:
            return 1.0
        m = self.config.radius_table_bias_max
        return min(max(self.estimate.apparent / self.value, 1 - m), 1 + m)

    def least_r(self, xyz: np.ndarray, on_table: bool) -> float:
        """The least radius a whole ball at ``xyz`` should show now, pixels: on the table as
        small as it has shown there (:meth:`table_scale`, if under 1; a ball seen larger at
        rest, the arm's shadow joining it, may be seen smaller once struck: val2_s104 episode
        181, whose strike would read as the arm hiding it)."""
        r = self.view.measure_one(xyz, self.value)[2]
        return r * min(self.table_scale(), 1.0) if on_table else r

    def apparent_range(self) -> tuple[float, float]:
        """Radii a ball's silhouettes on the table may show before its radius is known, metres."""
        (lo, hi), m = self.config.radius_range_m, self.config.radius_table_bias_max
        return lo * (1 - m), hi * (1 + m)
