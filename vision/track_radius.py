"""The ball's radius from its silhouettes on the table (for :class:`vision.tracker.BallTracker`).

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

__all__ = ["RadiusEstimate"]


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
