"""The tracker's radius estimate: resting frames count as one sample, rolling frames each as one."""

from __future__ import annotations

import numpy as np
import pytest

from vision.tracking.radius import RadiusEstimate


def estimate() -> RadiusEstimate:
    return RadiusEstimate(0.025, (0.023, 0.027), 60, rest_sigma_m=0.0003, rolling_sigma_m=0.00025)


def test_the_prior_stands_until_a_sample_and_estimates_stay_in_the_range() -> None:
    est = estimate()
    assert est.value == 0.025
    assert est.add_resting(0.030) == 0.027
    assert est.apparent == pytest.approx(0.030)  # what the silhouettes show, unclipped


def test_many_resting_frames_weigh_as_one_against_rolling_frames() -> None:
    est = estimate()
    for _ in range(50):
        est.add_resting(0.0255)  # one mask, repeated
    assert est.value == pytest.approx(0.0255)
    rng = np.random.default_rng(0)
    for r in 0.0250 + rng.normal(0.0, 0.00025, 10):
        est.add_rolling(r)
    w_rest, w_roll = 1 / 0.0003**2, 10 / 0.00025**2
    expected = (w_rest * 0.0255 + w_roll * np.mean(est.rolling)) / (w_rest + w_roll)
    assert est.value == pytest.approx(expected, abs=1e-9)
    assert abs(est.value - 0.025) < 0.0001


def test_an_outlying_rolling_frame_is_left_out() -> None:
    est = estimate()
    for r in [0.0250, 0.0251, 0.0249, 0.0250, 0.0251, 0.0249, 0.0265]:  # the last: a hop off the table
        est.add_rolling(r)
    assert est.value == pytest.approx(0.0250, abs=2e-6)
