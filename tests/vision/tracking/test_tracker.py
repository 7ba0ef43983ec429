"""The 3-D ball tracker on synthetic episodes: the aim level's camera at 128 px, no rendering.

Ground truth: a ball resting on the table, then struck (sliding, then rolling), then off
the far edge under gravity, onto the bucket's floor (or past it). Observations: the sphere model's silhouette
centre and radius plus Gaussian pixel noise.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from kinematics.camera import CameraConfig, PinholeCamera
from vision.ball_fit import ball_from_mask
from vision.tracking import BallObservation, BallTracker, TrackerConfig, TrackState
from vision.tracking.projection import SphereView

CAMERA = CameraConfig(eye_xyz=(0.85, 0.0, 1.0), target_xyz=(0.85, 0.0, 0.0), fov_deg=34.0).camera
TOP, EDGE, FLOOR, RIM = -0.025, 0.89, -0.174, -0.08
SLIDE = 3.53  # a struck ball's sliding deceleration, m/s^2 (Coulomb 0.6 x 0.6 times g)
SIGMA = 0.15  # pixel noise of the centre (per axis) and of the radius
CONFIG = TrackerConfig(sigma_uv_px=SIGMA, sigma_r_px=SIGMA, radius_px_scale=1.0)


def simulate(radius: float, start_xy: tuple[float, float], velocity_xy: tuple[float, float],
             rest: int, frames: int, bucket_xy: tuple[float, float] = (1.05, 0.0),
             slide_mps2: float = SLIDE) -> tuple[np.ndarray, np.ndarray]:
    """Ball centres and velocities ``(rest + frames, 3)`` at 60 Hz: at rest, then struck
    half-way to frame ``rest`` (as the rendered strikes are on average: the bat carries the
    ball to the frame), sliding from there at ``slide_mps2`` until it is down to 5/7 of the
    launch speed, then rolling without friction; falling once past the table's far edge,
    stopping on the bucket's floor."""
    p = np.array([*start_xy, TOP + radius])
    v = np.zeros(3)
    out, vel, h, bucket, caught = [], [], 1 / 600, np.asarray(bucket_xy), False
    roll_speed = 5 / 7 * np.hypot(*velocity_xy)
    for k in range(rest + frames):
        if k == rest:
            p[:2] += 0.5 / 60 * np.asarray(velocity_xy)
            v = np.array([*velocity_xy, 0.0])
        out.append(p.copy())
        vel.append(v.copy())
        for _ in range(10):
            if p[0] <= EDGE and p[2] >= TOP + radius - 1e-9:
                speed = np.hypot(v[0], v[1])
                if speed > roll_speed:
                    v[:2] *= max(speed - h * slide_mps2, roll_speed) / speed
                p = p + h * v
                continue
            z_before = p[2]
            v = v + h * np.array([0.0, 0.0, -9.81])
            p = p + h * v
            inside = bool(np.all(np.abs(p[:2] - bucket) < 0.05 - radius))
            caught |= inside and z_before >= RIM > p[2]
            if caught and p[2] <= FLOOR + radius:
                p[2], v = FLOOR + radius, np.zeros(3)
    return np.array(out), np.array(vel)


def trajectory(*args, **kwargs) -> np.ndarray:
    """:func:`simulate`'s centres only."""
    return simulate(*args, **kwargs)[0]


def observe(xyz: np.ndarray, radius: float, rng: np.random.Generator, sigma: float = SIGMA) -> list[BallObservation]:
    """Noisy silhouettes of ``xyz`` ``(N, 3)``; a ball off the image is not found."""
    uvr = SphereView(CAMERA).measure(xyz, radius) + rng.normal(0.0, sigma, (len(xyz), 3))
    return [BallObservation(u, v, r, mass_px=float(np.pi * r * r)) if -2 < u < 129 and -2 < v < 129
            else BallObservation.missing() for u, v, r in uvr]


def track(observations: list[BallObservation | None], bucket_xy: tuple[float, float] = (1.05, 0.0),
          config: TrackerConfig = CONFIG) -> tuple[BallTracker, list[TrackState]]:
    tracker = BallTracker(config)
    tracker.reset(CAMERA, bucket_centre_xy=bucket_xy)
    return tracker, [tracker.update(o) for o in observations]


def test_the_sphere_model_inverts_and_its_jacobian_matches_finite_differences() -> None:
    view, rng = SphereView(CAMERA), np.random.default_rng(0)
    for _ in range(20):
        p, R = rng.uniform([0.55, -0.3, -0.15], [1.15, 0.3, 0.2]), rng.uniform(0.023, 0.027)
        h, J = view.measure_jacobian(p, R)
        J_num = np.stack([(view.measure(p + e, R) - view.measure(p - e, R)) / 2e-6
                          for e in 1e-6 * np.eye(3)], 1)
        np.testing.assert_allclose(J, J_num, rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(view.from_uvr(h, R), p, atol=1e-7)
        np.testing.assert_allclose(view.on_plane(h[:2], p[2], R), p, atol=1e-9)
    # off axis the silhouette is larger than f R / depth: at the frame's corner by over 4 %
    corner = np.array([0.54, -0.31, 0.0])
    assert view.measure(corner, 0.025)[2] > 1.04 * CAMERA.K[0, 0] * 0.025 / CAMERA.depth(corner)


@pytest.mark.parametrize("radius, xy", [(0.023, (0.72, -0.08)), (0.027, (0.72, -0.08)),
                                        (0.025, (0.58, 0.27))])  # the last near the frame's corner
def test_a_resting_ball_gives_its_radius_and_position(radius: float, xy: tuple[float, float]) -> None:
    xyz = trajectory(radius, xy, (0.0, 0.0), rest=21, frames=0)
    tracker, states = track(observe(xyz, radius, np.random.default_rng(1)))
    assert abs(tracker.radius_m - radius) < 0.0005
    last = states[-1]
    assert last.regime == "table" and last.found
    assert np.linalg.norm(last.xyz - xyz[-1]) < 0.002
    assert not states[0].found  # one frame never starts a track
    assert tracker.judged_outcome() == "table"


def test_the_radius_is_refined_while_the_ball_rolls() -> None:
    """At rest every frame is the same mask, so its quantisation (here +0.1 px of radius, 0.5 mm
    of R) does not average out; the rolling frames, each on other pixels, do average out."""
    radius = 0.025
    xyz = trajectory(radius, (0.60, 0.0), (1.2, 0.1), rest=20, frames=15)
    obs = observe(xyz, radius, np.random.default_rng(10), sigma=0.05)
    still = SphereView(CAMERA).measure(xyz[0], radius) + [0.03, -0.02, 0.1]
    obs[:20] = [BallObservation(*still, mass_px=80.0)] * 20
    tracker, states = track(obs)
    assert states[19].radius_m - radius > 0.0004  # the resting frames' estimate
    assert states[-1].regime == "table"
    assert abs(tracker.radius_m - radius) < 0.00012


@pytest.mark.parametrize("shrink, starts", [(0.97, True), (0.80, False)])
def test_before_lock_a_flagged_ball_counts_if_its_radius_is_a_whole_balls(shrink: float, starts: bool) -> None:
    """The detector flags a blob partial against a nominal ball; a small ball (here 23 mm,
    seen 3 % small) is flagged though whole and starts a track; one cut by a fifth does not."""
    xyz = trajectory(0.023, (0.62, 0.2), (0.0, 0.0), rest=10, frames=0)
    uvr = SphereView(CAMERA).measure(xyz, 0.023) * [1.0, 1.0, shrink]
    _, states = track([BallObservation(u, v, r, partial=True, mass_px=float(np.pi * r * r)) for u, v, r in uvr])
    assert all(s.found for s in states[1:]) if starts else not any(s.found for s in states)


def test_a_resting_ball_the_arm_comes_down_over_is_not_struck() -> None:
    """The arm covers part of a resting ball: its silhouette shrinks (12 % of radius) and its
    centre moves a pixel, though the detector does not flag it partial. On the table a ball
    cannot look smaller, so it is partly hidden, not struck: it stays where it was."""
    radius = 0.025
    xyz = trajectory(radius, (0.70, 0.05), (0.0, 0.0), rest=40, frames=0)
    obs = observe(xyz, radius, np.random.default_rng(13), sigma=0.05)
    for k in range(20, 40):
        u, v, r = SphereView(CAMERA).measure(xyz[k], radius) + [1.0, -0.3, 0.0]
        obs[k] = BallObservation(u, v, 0.88 * r, mass_px=float(np.pi * (0.88 * r) ** 2))
    _, states = track(obs)
    assert all(s.found and s.regime == "table" for s in states[20:])
    assert max(np.linalg.norm(s.xyz - xyz[0]) for s in states[20:]) < 0.002
    assert max(np.linalg.norm(s.velocity) for s in states[20:]) < 0.05


def test_a_rolling_ball_gives_its_velocity() -> None:
    xyz, v_true = simulate(0.025, (0.60, 0.10), (1.0, -0.2), rest=20, frames=15)
    errors = []
    for seed in range(5):
        _, states = track(observe(xyz, 0.025, np.random.default_rng(seed)))
        errors += [np.linalg.norm(s.velocity - v) for s, v in zip(states[28:], v_true[28:], strict=True) if s.found]
    assert len(errors) >= 30
    assert np.median(errors) < 0.020
    assert max(errors) < 0.2


def test_a_struck_ball_slides_to_five_sevenths_of_its_launch_speed() -> None:
    """From the strike the ball slows at the friction's rate until it rolls (from 1.22 m/s: 6
    frames, down to 0.87 m/s); the tracker's velocity follows it, a tracker without the slide
    lags it by up to 0.14 m/s."""
    xyz, v_true = simulate(0.025, (0.58, -0.05), (1.2, 0.2), rest=20, frames=14)
    assert np.hypot(*v_true[-1, :2]) == pytest.approx(np.hypot(1.2, 0.2) * 5 / 7, abs=1e-3)
    median = {}
    for slide in (SLIDE, 0.0):
        errors = []
        for seed in range(5):
            _, states = track(observe(xyz, 0.025, np.random.default_rng(seed)),
                              config=replace(CONFIG, slide_decel_mps2=slide))
            errors += [np.linalg.norm(s.velocity - v) for s, v in zip(states[23:], v_true[23:], strict=True)]
        median[slide] = np.median(errors)
    assert median[SLIDE] < 0.012 and median[0.0] > 0.025, median


def test_a_ball_off_the_edge_flies_into_the_bucket() -> None:
    radius = 0.026
    bucket = (1.0095, 0.03)  # the centre crosses the rim plane at x = 0.993, clear of the rim, lands at 1.030
    xyz = trajectory(radius, (0.70, 0.02), (1.12, 0.0), rest=25, frames=60, bucket_xy=bucket)  # 0.8 m/s at the edge
    assert xyz[-1, 2] == pytest.approx(FLOOR + radius)
    tracker, states = track(observe(xyz, radius, np.random.default_rng(2)), bucket_xy=bucket)
    airborne = [k for k, s in enumerate(states) if s.regime == "air"]
    assert airborne and xyz[airborne[0], 0] > EDGE - 0.02
    flight = [k for k in range(len(xyz)) if xyz[k, 0] > EDGE]
    errors = np.array([np.linalg.norm(states[k].xyz - xyz[k]) for k in flight])
    assert errors.max() < 0.015, errors.round(4)
    assert states[-1].regime == "bucket" and np.linalg.norm(states[-1].xyz - xyz[-1]) < 0.005
    assert tracker.judged_outcome() == "bucket"


def test_a_ball_rolling_along_the_rim_seen_only_in_part_stays_on_it() -> None:
    """Along the far wall's top (at the image's border a ball is seen in part: its centre, not
    its radius); the rim holds it up, where the ballistic model alone would let it fall
    through into the bucket."""
    n, radius = 40, 0.025
    xyz = np.column_stack([np.full(n, 1.103), -0.03 + 0.1 * np.arange(n) / 60, np.full(n, RIM + radius)])
    uvr = SphereView(CAMERA).measure(xyz, radius) + np.random.default_rng(11).normal(0.0, SIGMA, (n, 3))
    obs = [BallObservation(u, v, r if k < 10 else float("nan"), partial=k >= 10, mass_px=60.0)
           for k, (u, v, r) in enumerate(uvr)]
    tracker = BallTracker(CONFIG)
    tracker.reset(CAMERA, bucket_centre_xy=(1.05, 0.0), radius_m=radius)
    states = [tracker.update(o) for o in obs]
    assert all(s.found for s in states[2:])
    errors = [np.linalg.norm(s.xyz - p) for s, p in zip(states[10:], xyz[10:], strict=True)]
    assert max(errors) < 0.01, np.round(errors, 4)
    assert tracker.judged_outcome() == "off_table"


def test_a_ball_in_the_bucket_may_rise_above_its_rim() -> None:
    """Bounced up off the rim's inner edge, a ball in the bucket rises 23 mm above the rim
    before it falls back; the bucket's regime follows it up."""
    t, radius = np.arange(13) / 60, 0.025
    xyz = np.column_stack([np.full(13, 1.05), np.zeros(13), -0.09 + 0.8 * t - 4.905 * t**2])
    tracker, states = track(observe(xyz, radius, np.random.default_rng(15), sigma=0.05))
    assert xyz[:, 2].max() > RIM + 0.02
    assert all(s.regime == "bucket" and s.found for s in states[1:])
    errors = [np.linalg.norm(s.xyz - p) for s, p in zip(states[3:], xyz[3:], strict=True)]
    assert max(errors) < 0.012, np.round(errors, 4)  # clamped to the rim plane: 23 mm
    assert tracker.judged_outcome() == "bucket"


def test_a_ball_rolling_on_the_bucket_floor_is_followed() -> None:
    """Landed in the bucket, a ball rolls on (here at 0.15 m/s): every frame is measured."""
    n, radius = 20, 0.025
    xyz = np.column_stack([1.025 + 0.15 * np.arange(n) / 60, np.full(n, 0.01), np.full(n, FLOOR + radius)])
    tracker, states = track(observe(xyz, radius, np.random.default_rng(12), sigma=0.05))
    assert all(s.regime == "bucket" and s.found for s in states[2:])
    errors = [np.linalg.norm(s.xyz - p) for s, p in zip(states[5:], xyz[5:], strict=True)]
    assert max(errors) < 0.004, np.round(errors, 4)
    assert np.linalg.norm(states[-1].velocity - [0.15, 0.0, 0.0]) < 0.05
    assert tracker.judged_outcome() == "bucket"


def test_a_ball_off_the_edge_falls_from_where_it_crossed_it() -> None:
    """The centre passes the table's edge within a frame; from there it is in free fall
    (1/60 s late, its height would lag by up to 1.4 mm, its vertical speed by 0.16 m/s)."""
    xyz = trajectory(0.025, (0.70, 0.0), (1.4, 0.1), rest=20, frames=30)
    off = [k for k in range(len(xyz)) if xyz[k, 0] > EDGE][:6]  # (then the rim)
    errors = []
    for seed in range(3):
        _, states = track(observe(xyz, 0.025, np.random.default_rng(seed), sigma=0.05))
        errors += [np.linalg.norm(states[k].xyz - xyz[k]) for k in off]
    assert np.median(errors) < 0.0005 and max(errors) < 0.0015, np.round(errors, 4)


def test_a_slow_ball_falls_off_the_table_beside_the_bucket() -> None:
    xyz = trajectory(0.025, (0.80, 0.0), (0.3, 0.0), rest=20, frames=80)
    tracker, states = track(observe(xyz, 0.025, np.random.default_rng(3)))
    assert any(s.regime == "air" for s in states)
    assert not any(s.regime == "bucket" for s in states)
    assert tracker.judged_outcome() == "off_table"


def test_a_ball_that_stops_short_of_the_edge_stays_on_the_table() -> None:
    xyz = trajectory(0.025, (0.62, 0.0), (0.5, 0.1), rest=20, frames=20)
    xyz = np.concatenate([xyz, np.repeat(xyz[-1:], 30, 0)])  # then it stops
    tracker, states = track(observe(xyz, 0.025, np.random.default_rng(4)))
    assert tracker.judged_outcome() == "table"
    assert np.linalg.norm(states[-1].xyz - xyz[-1]) < 0.003


def test_a_ball_that_rolls_out_of_view_on_the_table_is_off_the_table() -> None:
    """The episode ends as the centre leaves the image, the ball still rolling on the table
    (|y| <= 0.40 m; the camera sees |y| <= 0.31): off the table as far as anyone knows."""
    xyz = trajectory(0.025, (0.70, 0.15), (0.1, 1.0), rest=20, frames=40)
    uv = SphereView(CAMERA).measure(xyz, 0.025)[:, :2]
    end = int(np.argmax(~np.all((uv >= 0) & (uv <= 127), axis=1)))
    assert 20 < end and abs(xyz[end, 1]) < 0.40
    tracker, states = track(observe(xyz[:end + 1], 0.025, np.random.default_rng(14)))
    assert states[-1].regime == "table"
    assert tracker.judged_outcome() == "off_table"


def test_a_gap_of_missing_frames_is_bridged_and_reacquired() -> None:
    xyz = trajectory(0.025, (0.60, 0.0), (0.8, 0.1), rest=20, frames=30)
    obs: list[BallObservation | None] = list(observe(xyz, 0.025, np.random.default_rng(5)))
    obs[30:38] = [None] * 8  # the arm hides the ball for 8 frames
    _, states = track(obs)
    assert all(s.predicted and not s.lost for s in states[30:38])
    assert states[38].found  # re-acquired at once, not re-initialised
    trace = [np.trace(s.covariance[:2, :2]) for s in states[29:38]]
    assert all(b > a for a, b in zip(trace[:-1], trace[1:], strict=True))  # uncertainty grows
    assert np.linalg.norm(states[37].xyz - xyz[37]) < 0.01


def test_the_track_is_lost_after_a_long_gap_and_restarts() -> None:
    xyz = trajectory(0.025, (0.70, 0.0), (0.0, 0.0), rest=80, frames=0)
    obs: list[BallObservation | None] = list(observe(xyz, 0.025, np.random.default_rng(6)))
    obs[20:60] = [None] * 40
    _, states = track(obs)
    assert states[55].lost and not states[55].found
    assert states[61].found and not states[61].lost


def test_an_outlier_100_mm_off_is_gated_out() -> None:
    xyz = trajectory(0.025, (0.65, 0.05), (0.6, 0.0), rest=20, frames=20)
    obs = observe(xyz, 0.025, np.random.default_rng(7))
    off = SphereView(CAMERA).measure(xyz[30] + [0.0, 0.1, 0.0], 0.025)
    obs[30] = BallObservation(*off, mass_px=60.0)
    _, states = track(obs)
    assert states[30].predicted and not states[30].found
    assert np.linalg.norm(states[30].xyz - xyz[30]) < 0.005
    assert all(s.found for s in states[31:])


@pytest.mark.parametrize("radius_px", [1.5, 12.0, float("nan")])
def test_an_implausible_radius_is_rejected(radius_px: float) -> None:
    xyz = trajectory(0.025, (0.70, 0.0), (0.0, 0.0), rest=10, frames=0)
    uv = SphereView(CAMERA).measure(xyz[0], 0.025)[:2]
    _, states = track([BallObservation(uv[0], uv[1], radius_px, mass_px=80.0)] * 10)
    assert not any(s.found for s in states)


def test_before_lock_a_blob_of_little_mass_is_rejected() -> None:
    uvr = SphereView(CAMERA).measure(np.array([0.7, 0.0, 0.0]), 0.025)
    _, states = track([BallObservation(*uvr, mass_px=10.0)] * 5)
    assert not any(s.found for s in states)


def test_frames_of_uniform_noise_yield_no_ball() -> None:
    rng = np.random.default_rng(8)
    obs = []
    for _ in range(10):
        labels = rng.integers(0, 5, (128, 128))
        obs.append(BallObservation.from_estimate(ball_from_mask(labels == 3, None, 5.2, labels == 2)))
    _, states = track(obs)
    assert not any(s.found for s in states)


def test_reset_is_required_and_restarts_the_episode() -> None:
    tracker = BallTracker(CONFIG)
    with pytest.raises(RuntimeError, match="reset"):
        tracker.update(None)
    tracker.reset(CAMERA)
    xyz = trajectory(0.025, (0.70, 0.0), (0.0, 0.0), rest=5, frames=0)
    for o in observe(xyz, 0.025, np.random.default_rng(9)):
        tracker.update(o)
    tracker.reset(PinholeCamera(CAMERA.K, CAMERA.T_cam_world, 128, 128))
    state = tracker.update(None)
    assert state.regime == "none" and state.t == 0.0 and not state.found


@pytest.mark.parametrize("speed", [0.15, 0.3])
def test_a_ball_already_rolling_when_the_track_starts_is_not_held_at_rest(speed: float) -> None:
    """The track may start on a moving ball (rl's tracker mode: the policy pushes it, or a rolling
    level); then it is not a resting ball waiting for its strike, and is followed from the start."""
    xyz, v_true = simulate(0.025, (0.60, -0.05), (speed, 0.05), rest=0, frames=40, slide_mps2=0.0)
    errors, speed_errors = [], []
    for seed in range(4):
        _, states = track(observe(xyz, 0.025, np.random.default_rng(seed)))
        errors += [1e3 * np.linalg.norm(s.xyz - p) for s, p in zip(states[8:], xyz[8:], strict=True)]
        speed_errors += [np.linalg.norm(s.velocity - v) for s, v in zip(states[8:], v_true[8:], strict=True)]
    assert np.median(errors) < 1.5 and max(errors) < 5.0  # mm
    assert np.median(speed_errors) < 0.03  # m/s


@pytest.mark.parametrize("velocity_xy", [(0.0, 0.2), (-0.25, 0.05), (0.08, -0.06)])
def test_a_rolling_start_tracks_a_ball_that_already_rolls_and_the_default_holds_it(velocity_xy) -> None:  # noqa: ANN001
    radius, rng = 0.025, np.random.default_rng(11)
    v = np.array([*velocity_xy, 0.0])
    truth = np.array([0.72, -0.05, TOP + radius]) + np.arange(30)[:, None] / 60 * v  # rolling from frame 0
    observations = observe(truth, radius, rng)
    _, rolling = track(observations, config=replace(CONFIG, rolling_start=True))
    _, held = track(observations)
    assert rolling[1].regime == "table"  # a track from the second frame on, moving at once
    for k in range(1, 30):
        assert np.linalg.norm(rolling[k].velocity[:2] - v[:2]) < (0.08 if k < 4 else 0.03), k
        assert np.linalg.norm(rolling[k].xyz[:2] - truth[k, :2]) < 0.002, k
    assert np.linalg.norm(held[1].velocity[:2]) < 0.01  # the default: a new track is a ball at rest


def test_a_rolling_start_leaves_a_ball_at_rest_at_rest() -> None:
    radius, rng = 0.025, np.random.default_rng(12)
    truth = np.tile([0.7, 0.02, TOP + radius], (40, 1))
    _, states = track(observe(truth, radius, rng), config=replace(CONFIG, rolling_start=True))
    assert all(np.linalg.norm(s.velocity[:2]) < 0.02 for s in states[1:])
    assert all(np.linalg.norm(s.xyz[:2] - truth[0, :2]) < 0.002 for s in states[1:])
