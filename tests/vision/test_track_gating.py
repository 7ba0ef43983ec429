"""The tracker's gates against the detector's errors (synthetic episodes; see test_tracker)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tests.vision.test_tracker import CONFIG, observe, track, trajectory
from vision.tracker import BallObservation

FITTED = replace(CONFIG, sigma_uv_px=0.13, sigma_r_px=0.12)
"""Noise as fit-tracker fits it to a detector (runs/aim/vision_seq: 0.133 and 0.116 px)."""
AWAY = (1.05, -0.25)
"""A bucket out of the flights' way."""


def test_a_ball_the_detector_sees_larger_on_the_table_stays_on_it() -> None:
    """The detector sees the ball on the table 12 % larger than it is (its shadow with it):
    its radius, 28 mm, is outside the range, so the ball is the largest one there is (27 mm),
    on the table, not 100 mm above it; rolling, it does not read as a lift (val2_s104 episode
    2, where the track started in the air)."""
    radius = 0.025
    xyz = trajectory(radius, (0.70, 0.05), (0.6, 0.0), rest=20, frames=15, bucket_xy=AWAY)
    obs = [BallObservation(o.u_px, o.v_px, 1.12 * o.radius_px, mass_px=o.mass_px)
           for o in observe(xyz, radius, np.random.default_rng(22), sigma=0.05)]
    tracker, states = track(obs, bucket_xy=AWAY, config=FITTED)
    assert tracker.radius_m == 0.027
    assert all(s.regime == "table" and s.found for s in states[2:])
    assert max(np.linalg.norm(s.xyz - p) for s, p in zip(states[2:], xyz[2:], strict=True)) < 0.01
    assert tracker.judged_outcome() == "table"
