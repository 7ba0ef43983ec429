"""The ball's radius from its silhouettes on the table (for :class:`vision.tracking.tracker.BallTracker`).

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

__all__ = ["RadiusEstimate", "TrackRadius"]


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


class TrackRadius:
    """The tracker's radius tests and samples on the table (a mixin of
    :class:`~vision.tracking.tracker.BallTracker`, whose state ``_x``, ``_radius`` and
    ``_radius_estimate`` it reads and updates)."""

    def _plane_radius(self, z: np.ndarray) -> float:
        """The radius that puts a ball seen as ``z`` on the table (linearised about the current
        ``R``: r is R over a depth that changes by the 1-4 mm that R does, micrometres off)."""
        view, R = self.view, self._radius
        r_model = view.measure_one(view.on_plane(z[:2], self.config.table_top_z + R, R), R)[2]
        return float(R * z[2] / r_model)

    def _add_rolling_radius(self, z: np.ndarray) -> None:
        """A rolling frame's radius, if the ball is on other pixels than at the last sample and
        the radius agrees with a ball on the table (within 3 sigma)."""
        c, x = self.config, self._x
        if self._radius_fixed or math.hypot(x[0] - self._radius_sample_xy[0],
                                            x[1] - self._radius_sample_xy[1]) < c.radius_sample_step_m:
            return  # (NaN, before the first sample, compares False)
        if abs(z[2] - self._least_r(x[:3])) > 3 * c.sigma_r_px:
            return
        self._radius_sample_xy = x[:2].copy()
        self._radius = self._radius_estimate.add_rolling(self._plane_radius(z))

    def _table_r_scale(self) -> float:
        """The radius the ball shows on the table over its radius ``R`` (1 unless the silhouettes
        there say a radius outside the range: then the detector's bias, within
        ``radius_table_bias_max``)."""
        if self._radius_fixed:
            return 1.0
        m = self.config.radius_table_bias_max
        return min(max(self._radius_estimate.apparent / self._radius, 1 - m), 1 + m)

    def _least_r(self, xyz: np.ndarray) -> float:
        """The least radius a whole ball at ``xyz`` should show now, pixels: on the table as
        small as it has shown there (:meth:`_table_r_scale`, if under 1; a ball seen larger at
        rest, the arm's shadow joining it, may be seen smaller once struck: val2_s104 episode
        181, whose strike would read as the arm hiding it)."""
        r = self.view.measure_one(xyz, self._radius)[2]
        return r * min(self._table_r_scale(), 1.0) if self._regime == "table" else r

    def _apparent_range(self) -> tuple[float, float]:
        """Radii a ball's silhouettes on the table may show before its radius is known, metres."""
        (lo, hi), m = self.config.radius_range_m, self.config.radius_table_bias_max
        return lo * (1 - m), hi * (1 + m)
