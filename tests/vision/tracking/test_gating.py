"""The tracker on the failures found on validation episodes (the detector's errors, the rim): synthetic episodes, see test_tracker."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tests.vision.tracking.test_tracker import CAMERA, CONFIG, EDGE, RIM, observe, track, trajectory
from vision.tracking import BallObservation, BallTracker, TrackerConfig
from vision.tracking.projection import SphereView

FITTED = replace(CONFIG, sigma_uv_px=0.13, sigma_r_px=0.12)
"""Noise as fit-tracker fits it to a detector (runs/aim/vision_seq: 0.133 and 0.116 px)."""
AWAY = (1.05, -0.25)
"""A bucket out of the flights' way."""


@pytest.mark.parametrize("bucket", [AWAY, (1.105, 0.02)])  # the second's wall 8 cm off then
def test_a_ball_seen_off_in_free_flight_is_not_struck_up_off_its_parabola(bucket: tuple[float, float]) -> None:
    """For a frame the detector sees a falling ball 6 % larger and a pixel off: the gate
    rejects it, and it must not pass as a vertical strike (nothing strikes a ball in free
    flight, nor beyond a frame's reach of the bucket's walls at its speed): that flies the
    track up and off its parabola by 30-50 mm (val_s103 episode 22; train_s101 episode 75,
    8 cm short of the bucket)."""
    radius = 0.025
    xyz = trajectory(radius, (0.70, 0.0), (1.4, 0.1), rest=20, frames=30, bucket_xy=bucket)
    off = [k for k in range(len(xyz)) if xyz[k, 0] > EDGE]
    obs = observe(xyz, radius, np.random.default_rng(21), sigma=0.05)
    k = off[3]
    obs[k] = BallObservation(obs[k].u_px, obs[k].v_px + 1.0, 1.06 * obs[k].radius_px, mass_px=obs[k].mass_px)
    _, states = track(obs, bucket_xy=bucket, config=FITTED)
    errors = [np.linalg.norm(states[i].xyz - xyz[i]) for i in off[:6]]
    assert max(errors) < 0.01, np.round(errors, 4)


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


def test_a_ball_in_the_bucket_back_up_on_its_rim_may_roll_off_outside() -> None:
    """Flown onto the far wall's top, a ball dipped under the rim plane inside the inner box
    (the bucket's regime) and is measured back up on the wall's inner edge, 20 mm above the
    rim: it is on the rim, not in the bucket, and rolls off it outside (val2_s104 episode
    171, true masks: judged in the bucket)."""
    radius, bucket = 0.025, (1.05, 0.0)
    n = 30
    t = np.arange(n) / 60
    x = 1.088 + 0.4 * t  # over the inner edge (1.100), then off the wall's outer face (1.106)
    z = np.where(x < 1.106 + radius, RIM + 0.02, RIM + 0.02 - 4.905 * np.maximum(t - (1.106 + radius - 1.088) / 0.4, 0) ** 2)
    xyz = np.column_stack([x, np.zeros(n), z])
    obs = observe(xyz, radius, np.random.default_rng(23), sigma=0.05)
    tracker = BallTracker(FITTED)
    tracker.reset(CAMERA, bucket_centre_xy=bucket, radius_m=radius)
    tracker.update(obs[0])
    tracker.update(obs[1])  # a track in the air at the rim
    tracker.state.regime = "bucket"  # as if its flight had dipped under the rim plane inside
    states = [tracker.update(o) for o in obs[2:]]
    assert states[0].regime == "air"
    assert tracker.judged_outcome() == "off_table"


def test_a_struck_ball_the_detector_sees_smaller_is_followed() -> None:
    """From the strike on, the detector sees the rolling ball 12 % smaller than at rest: on the
    table that reads as partly hidden (no radius), and the strike must still be taken from
    its centre, which places a ball on the table (val2_s104 episode 172: 12 frames unmeasured,
    the estimate left behind by 200 mm)."""
    radius = 0.025
    xyz = trajectory(radius, (0.62, 0.05), (1.2, 0.3), rest=20, frames=15, bucket_xy=AWAY)
    obs = observe(xyz, radius, np.random.default_rng(24), sigma=0.05)
    obs[20:] = [BallObservation(o.u_px, o.v_px, 0.88 * o.radius_px, mass_px=0.77 * o.mass_px) for o in obs[20:]]
    _, states = track(obs, bucket_xy=AWAY, config=FITTED)
    assert all(s.found and s.regime == "table" for s in states[2:])
    assert max(np.linalg.norm(s.xyz - p) for s, p in zip(states[22:], xyz[22:], strict=True)) < 0.01


@pytest.mark.parametrize("cut", [True, False])
def test_a_ball_cut_by_the_fast_paths_window_keeps_its_radius(cut: bool) -> None:
    """The fast path sees the ball through a window; a ball its edge cuts shows too small a
    radius (here 4 %, not flagged partial, far from the full frame's border), which must not
    feed the radius estimate. The same radius through a window that does not cut it does."""
    radius = 0.025
    xyz = trajectory(radius, (0.70, 0.05), (0.0, 0.0), rest=40, frames=0)
    obs = observe(xyz, radius, np.random.default_rng(21), sigma=0.02)
    for k in range(10, 40):
        u, v, r = SphereView(CAMERA).measure(xyz[k], radius)
        u0 = int(u) - 2 if cut else int(u) - 16  # cut: the window starts 2-3 px left of the centre
        obs[k] = BallObservation(u, v, 0.96 * r, mass_px=float(np.pi * (0.96 * r) ** 2),
                                 window=(u0, int(v) - 16, 32, 32))
    tracker, states = track(obs)
    assert all(s.found and s.regime == "table" for s in states[10:])
    if cut:
        assert abs(tracker.radius_m - radius) < 0.0002
    else:
        assert tracker.radius_m < radius - 0.0005


def test_a_resting_ball_seen_as_a_sliver_under_the_arm_stays_put() -> None:
    """The arm creeps over a resting ball (its centre seems to move a few tenths of a pixel:
    the track takes a few mm/s), then hides all but a sliver for 4 s. The sliver confirms
    the ball; it must not carry the track on at that speed (val2_s104: 15-23 mm off)."""
    radius = 0.025
    xyz = trajectory(radius, (0.70, 0.05), (0.0, 0.0), rest=260, frames=0)
    obs = observe(xyz, radius, np.random.default_rng(22), sigma=0.02)
    u, v, r = SphereView(CAMERA).measure(xyz[0], radius)
    for k in range(20, 26):  # creeping: the silhouette's centre leans towards the visible side
        obs[k] = replace(obs[k], u_px=u - 0.08 * (k - 19))
    for k in range(26, 260):
        obs[k] = BallObservation(u - 1.5, v, 0.6 * r, partial=True, mass_px=float(np.pi * (0.6 * r) ** 2))
    _, states = track(obs)
    assert all(s.found and s.regime == "table" for s in states[26:])
    assert np.linalg.norm(states[-1].xyz - xyz[0]) < 0.002
    assert np.linalg.norm(states[-1].velocity) < 0.001


def test_the_radius_is_refined_in_flight_where_the_table_misjudged_it() -> None:
    """The detector sees a 27 mm ball 8 % small on the table (its shadow, the table's colour)
    and whole in the air. With the radius fixed at the table's estimate (about 25 mm) the
    flight's heights would be 8 % of its depth off; as a state in flight it is refined,
    gravity and the table edge giving the scale."""
    radius = 0.027
    xyz = trajectory(radius, (0.72, -0.05), (1.4, 0.0), rest=25, frames=45, bucket_xy=AWAY)
    obs = observe(xyz, radius, np.random.default_rng(23), sigma=0.05)
    table = [k for k in range(len(xyz)) if xyz[k, 0] <= EDGE]
    for k in table:
        obs[k] = replace(obs[k], radius_px=0.92 * obs[k].radius_px)
    flight = [k for k in range(len(xyz)) if xyz[k, 0] > EDGE + 0.03 and xyz[k, 2] > -0.25 and obs[k].found]
    errors = {}
    for sigma in (0.0, 0.002):
        config = replace(CONFIG, sigma_r_px=0.05, sigma_uv_px=0.05, radius_flight_sigma_m=sigma)
        tracker, states = track(obs, bucket_xy=AWAY, config=config)
        errors[sigma] = np.array([np.linalg.norm(states[k].xyz - xyz[k]) for k in flight])
        assert tracker.judged_outcome() == "off_table"
    assert len(flight) > 8
    assert errors[0.0].max() > 0.05  # the radius fixed (the tracker before): 75-100 mm
    assert errors[0.002].max() < 0.005, errors[0.002].round(4)
    assert abs(states[flight[-1]].radius_m - radius) < 0.001


def test_a_ball_scaled_about_the_camera_looks_the_same() -> None:
    """The radius Jacobian's identity (``J_R R = -J (p - o)``) against finite differences."""
    view, p, R = SphereView(CAMERA), np.array([0.95, 0.12, 0.05]), 0.025
    _, J = view.measure_jacobian(p, R)
    numeric = (np.array(view.measure_one(p, R + 1e-7)) - np.array(view.measure_one(p, R - 1e-7))) / 2e-7
    np.testing.assert_allclose(-J @ (p - view.origin_world) / R, numeric, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("margin_px", [0.0, TrackerConfig().border_margin_px])
def test_a_ball_a_pixel_from_the_border_is_taken_as_cut(margin_px: float) -> None:
    """Within a pixel or so of the image's (here the window's) border the detector's mask
    shrinks (val2_s104: radius 0.83-0.85 of the true one at p10 there, 0.97 from 1.5 px on)
    though the ball is whole: by default its radius is not used."""
    radius = 0.025
    xyz = trajectory(radius, (0.70, 0.05), (0.0, 0.0), rest=40, frames=0)
    obs = observe(xyz, radius, np.random.default_rng(24), sigma=0.02)
    for k in range(10, 40):
        u, v, r = SphereView(CAMERA).measure(xyz[k], radius)
        u0 = int(np.floor(u - 0.96 * r - 1.0))  # the silhouette's left edge 1-2 px into the window
        assert 1.0 <= u - 0.96 * r - u0 < 1.5  # (this ball's: 1.0-1.5 px)
        obs[k] = BallObservation(u, v, 0.96 * r, mass_px=float(np.pi * (0.96 * r) ** 2),
                                 window=(u0, int(v) - 16, 32, 32))
    tracker, _ = track(obs, config=replace(CONFIG, border_margin_px=margin_px))
    if margin_px:
        assert abs(tracker.radius_m - radius) < 0.0002
    else:
        assert tracker.radius_m < radius - 0.0005


@pytest.mark.parametrize("confirm, judged", [(1, "bucket"), (TrackerConfig().bucket_confirm_frames, "off_table")])
def test_one_frame_dipping_below_the_rim_does_not_put_the_ball_in_the_bucket(confirm: int, judged: str) -> None:
    """A ball flies over the bucket and past it; one frame's detection puts it 4 mm below the
    rim inside (the fast path's window on a ball riding the rim: val2_s104 episodes 139, 142,
    169). The track enters the bucket for a frame and comes back out: not in the bucket."""
    radius, bucket = 0.025, (1.05, 0.0)
    xyz = trajectory(radius, (0.70, 0.0), (2.2, 0.0), rest=20, frames=40, bucket_xy=bucket)
    obs = observe(xyz, radius, np.random.default_rng(3))
    k = next(k for k in range(len(xyz)) if abs(xyz[k, 0] - bucket[0]) < 0.045 - radius and xyz[k, 2] > RIM)
    dip = np.array([*xyz[k, :2], RIM - 0.004])
    u, v, r = SphereView(CAMERA).measure_one(dip, radius)
    obs[k] = BallObservation(u, v, r, mass_px=float(np.pi * r * r))
    tracker, states = track(obs, bucket_xy=bucket, config=replace(CONFIG, bucket_confirm_frames=confirm))
    assert any(s.regime == "bucket" and s.found for s in states) and states[-1].regime != "bucket"
    assert tracker.judged_outcome() == judged


@pytest.mark.parametrize("shrink", [0.87, 0.90])
def test_before_lock_a_resting_ball_seen_much_smaller_starts_a_track(shrink: float) -> None:
    """A 23 mm ball the detector sees 10-13 % small at rest (its mask missing the shadowed
    part; val_s103 episode 29, val2_s104 episode 75): from the prior radius it seems far
    below the table top, but within the detector's bias on the table: it starts a track."""
    xyz = trajectory(0.023, (0.62, 0.05), (0.0, 0.0), rest=10, frames=0)
    uvr = SphereView(CAMERA).measure(xyz, 0.023) * [1.0, 1.0, shrink]
    _, states = track([BallObservation(u, v, r, mass_px=float(np.pi * r * r)) for u, v, r in uvr], config=FITTED)
    assert all(s.found and s.regime == "table" for s in states[1:])


@pytest.mark.parametrize("min_speed", [0.0, TrackerConfig().strike_min_speed_mps])
def test_the_arm_nudging_a_resting_balls_silhouette_is_not_a_strike(min_speed: float) -> None:
    """As the arm comes down its silhouette joins the ball's for a frame: the centre jumps
    0.75 px (outside the gate; 0.2 m/s as an impulse), then the arm hides the ball
    for a quarter of a second. No strike is that slow: the ball stays where it was."""
    radius = 0.025
    xyz = trajectory(radius, (0.70, 0.05), (0.0, 0.0), rest=40, frames=0)
    obs = observe(xyz, radius, np.random.default_rng(25), sigma=0.02)
    obs[20] = replace(obs[20], u_px=obs[20].u_px - 0.75)
    obs[21:36] = [BallObservation.missing()] * 15
    _, states = track(obs, config=replace(FITTED, strike_min_speed_mps=min_speed))
    worst = max(np.linalg.norm(s.xyz - xyz[0]) for s in states[20:36])
    assert (worst < 0.003) == bool(min_speed), worst


def test_a_ball_never_struck_does_not_drift_through_a_gap() -> None:
    """Before its first strike a ball is at rest: a frame whose centre is 0.4 px off (inside
    the gate) gives it no speed to carry through the quarter second the arm then hides it."""
    radius = 0.025
    xyz = trajectory(radius, (0.70, 0.05), (0.0, 0.0), rest=40, frames=0)
    obs = observe(xyz, radius, np.random.default_rng(25), sigma=0.02)
    obs[20] = replace(obs[20], u_px=obs[20].u_px - 0.4)
    obs[21:36] = [BallObservation.missing()] * 15
    _, states = track(obs, config=FITTED)
    assert max(np.linalg.norm(s.xyz - xyz[0]) for s in states[20:36]) < 0.0015
    assert all(np.linalg.norm(s.velocity) < 0.002 for s in states[20:36])
