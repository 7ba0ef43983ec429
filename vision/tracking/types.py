"""The tracker's config, its per-frame input and its per-frame output (see :mod:`vision.tracking.tracker`).

The config's geometry defaults restate the ``aim`` level (``sim/levels.py`` ``AIM_SCENE``,
``sim/config.py``) as plain floats: :mod:`vision` never imports :mod:`sim`. A caller that
knows the scene builds the config from its numbers with :func:`tracker_config_for_scene`
(rl from its level's world, :mod:`vision.tracking.manifest` from a sequence dataset's manifest).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from vision.types import all_finite

if TYPE_CHECKING:
    from vision.ball_fit import BallEstimate
    from vision.types import Detection

__all__ = ["BallObservation", "TrackState", "TrackerConfig", "tracker_config_for_scene"]


@dataclass(frozen=True)
class TrackerConfig:
    """Geometry, noise and gating of :class:`vision.tracking.tracker.BallTracker` (aim level defaults)."""

    fps: float = 60.0
    """Frame rate, Hz (the control rate: 4 x 1/240 s)."""
    gravity_mps2: float = 9.81
    """Gravity's magnitude, m/s^2 (along -z)."""
    table_top_z: float = -0.025
    """Height of the table top, world metres."""
    table_x_range_m: tuple[float, float] = (-0.20, 0.89)
    """Table top's x extent (near edge, far edge), metres."""
    table_y_range_m: tuple[float, float] = (-0.40, 0.40)
    """Table top's y extent, metres."""
    bucket_centre_xy: tuple[float, float] = (1.05, 0.0)
    """Bucket centre, world metres (the aim level draws x in 1.00-1.10, y in +-0.25 per
    episode: pass the episode's to ``reset``)."""
    bucket_inner_half_extent_m: float = 0.05
    """Half of the bucket's inner width, metres."""
    bucket_rim_z: float = -0.08
    """Height of the bucket's rim, metres."""
    bucket_floor_z: float = -0.174
    """Height of the inside of the bucket's floor, metres."""
    bucket_wall_thickness_m: float = 0.006
    """Thickness of the bucket's walls and floor, metres."""
    rim_restitution: float = 0.089
    """Coefficient of restitution of the ball on the bucket (Bullet multiplies the ball's 0.89
    and the bucket's 0.1)."""
    rim_friction: float = 0.48
    """Friction coefficient of the ball on the bucket (0.6 x 0.8)."""
    rim_position_sigma_m: float = 0.003
    """Position uncertainty added at a contact with the rim or a wall, per axis, metres."""
    rim_velocity_sigma_mps: float = 0.3
    """Velocity uncertainty added at a contact with the rim or a wall, per axis, m/s."""
    radius_range_m: tuple[float, float] = (0.023, 0.027)
    """Range of ball radii, metres (the randomisation's ``ball_radii``)."""
    radius_prior_m: float = 0.025
    """Ball radius used until frames on the table estimate it, metres."""
    radius_max_samples: int = 60
    """Resting frames, and rolling frames, kept for the radius estimate."""
    radius_table_bias_max: float = 0.12
    """How far, relative, the radius a detector sees on the table may be off the ball's (the
    silhouette with its shadow, or against the table's colour; runs/aim/vision_seq on
    val2_s104: 0.83-1.12 of the true radius, off the table 0.92-1.02): before the radius is
    known, a ball whose radius is within this of the range's is on the table (every episode
    starts with the ball at rest on it), and on the table the radius it shows, clipped to
    this, is the one it is expected to show (so that its radius does not read as a lift)."""
    radius_rest_sigma_m: float = 0.0003
    """Error of the resting frames' radius, metres: one mask's pixel quantisation, which a
    resting ball repeats in every frame (val_s103's true masks: 0.23 mm median, 0.50 p95)."""
    radius_flight_sigma_m: float = 0.0003
    """Error of the table's radius estimate when the ball leaves the table, metres: in flight
    the radius is a state of the filter from there, refined by the silhouettes with gravity
    (and the table, the bucket) as the scale. fit-tracker fits it to a detector."""
    radius_rolling_sigma_m: float = 0.00025
    """Error of one rolling frame's radius, metres (on other pixels in each frame)."""
    radius_sample_step_m: float = 0.005
    """A rolling frame adds a radius sample once the ball is this far from the last one's, metres."""
    max_height_m: float = 0.40
    """Highest plausible ball centre above the table top, metres."""
    region_x_range_m: tuple[float, float] = (-0.20, 1.25)
    """x extent of the plausible region (table, then the bucket's farthest far wall), metres."""
    region_z_min: float = -0.30
    """Lowest plausible ball centre, metres (below the bucket's floor)."""
    region_margin_m: float = 0.03
    """Margin of the region's y extent and of the under-the-table test, metres."""
    height_margin_m: float = 0.06
    """Margin of the plausible heights (about 4 sigma of one frame's height from the radius), metres."""
    radius_margin: float = 0.10
    """Relative margin on the plausible apparent radii."""
    sigma_uv_px: float = 0.10
    """Silhouette centre noise per axis, pixels (ground-truth masks at 128 px: median error 0.094 px)."""
    sigma_uv_partial_px: float = 1.5
    """Centre noise of a partly hidden ball, pixels (edge fit on ground-truth masks: p95 3.5 px)."""
    sigma_r_px: float = 0.08
    """Equal-area radius noise, pixels (ground-truth masks at 128 px: std 0.081 px)."""
    border_margin_px: float = 1.5
    """A ball whose silhouette comes within this of the image's (or the fast path's window's)
    border is taken as cut by it (its radius unused), pixels."""
    partial_radius_ratio: float = 0.95
    """A ball the detector flags partial counts as whole while tracking if its radius is at
    least this fraction of the predicted one (whole balls: 1.00 +- 0.02)."""
    rim_margin_m: float = 0.005
    """A ball enters the bucket if its centre is inside the inner box shrunk by its radius
    less this margin, metres (closer to the wall it strikes the rim)."""
    radius_px_scale: float = 0.956
    """Measured over model radius (the rendered mesh and the mask opening shrink the
    silhouette 4.4 %, ground-truth masks); measured radii are divided by it."""
    accel_noise_table_mps2: float = 0.3
    """White acceleration noise on the table, m/s^2."""
    accel_noise_air_mps2: float = 0.5
    """White acceleration noise in the air, m/s^2."""
    slide_decel_mps2: float = 3.53
    """Deceleration of a ball sliding on the table after a strike, m/s^2: Coulomb friction
    (Bullet multiplies the ball's and the table's 0.6) times g; 3.53 on true episodes."""
    slide_speed_ratio: float = 5.0 / 7.0
    """A ball struck without spin slides until its speed is this fraction of the launch
    speed, then rolls (a solid sphere: 5/7)."""
    exposure_lag_s: float = 0.0
    """How long before the frame's time its measurement is, seconds: a blurred frame's
    silhouette is the mean of the ball over the exposure (``datagen render-seq --exposure-s``
    renders it at the physics steps up to the frame's time: the mean lags by half the
    span). The filter runs that far behind; its states are moved forward by it."""
    edge_vz_sigma_mps: float = 0.05
    """Vertical velocity uncertainty added when the ball rolls off the table's edge, m/s."""
    lift_vz_sigma_mps: float = 1.0
    """Vertical velocity uncertainty when the radius says the ball left the table, m/s."""
    lift_z_sigma_m: float = 0.03
    """Height uncertainty then, metres."""
    height_window: int = 5
    """Frames of radius innovations in the left-the-table test."""
    height_threshold_sigma: float = 4.0
    """That test's threshold on the window's normalised sum (also the table-or-not test at start)."""
    rest_speed_mps: float = 0.05
    """Speed above which the ball has moved (radius estimation stops), m/s."""
    rest_hold_sigma_mps: float = 0.002
    """Std of the zero-velocity update that holds a ball where it is, m/s: every frame until
    its first strike (an impulse or a restart; a ball already rolling when the track starts
    is held until one of those frees it, a few frames: ``tests/vision/tracking/test_tracker.py``), and
    after it a resting ball seen only as a sliver (the arm over it)."""
    gate_chi2: tuple[float, float] = (13.82, 16.27)
    """Chi-square gates for 2 (partial: centre only) and 3 measured values (p = 0.999)."""
    gap_frames: int = 3
    """Frames without a measurement after which the gate widens."""
    reacquire_gate_scale: float = 4.0
    """Gate factor after a gap (4: twice the sigmas)."""
    lost_after_frames: int = 30
    """Frames without a measurement after which the track is lost (0.5 s)."""
    confirm_frames: int = 2
    """Consecutive consistent detections that start a track."""
    rolling_start: bool = False
    """A new track on the table may start on a rolling ball: when its confirming detections
    step faster than ``rest_speed_mps``, the track starts moving at their velocity (the
    ``rolling`` level, whose ball rolls at reset). Off (a ball that rests until it is struck),
    every new track on the table starts at rest and is held there until a strike restarts it."""
    maneuver_frames: int = 3
    """Consecutive plausible detections outside the gate that restart a track (a strike)."""
    pending_window_frames: int = 4
    """Oldest frame, back from now, a pending detection may come from."""
    max_speed_mps: float = 4.0
    """Fastest plausible ball, m/s (strikes launch at 0.5-2.5 m/s)."""
    strike_min_speed_mps: float = 0.25
    """Least speed a strike's first frame gives a resting ball, m/s: half the slowest launch
    (0.5 m/s), the bat carrying the ball into the frame half-way on average. Slower is the
    arm's silhouette nudging the ball's (val_s103 episode 33: 0.13 m/s, then 32 mm off under
    the arm)."""
    init_step_margin_m: float = 0.02
    """Slack on a step between pending detections, metres."""
    init_position_sigma_m: float = 0.005
    """Position uncertainty of a new track, metres."""
    init_speed_sigma_mps: float = 3.0
    """Speed uncertainty of a new track per axis, m/s."""
    bucket_confirm_frames: int = 3
    """Frames measured in the bucket regime after which the ball is in the bucket for good (one
    is a track dipping below the rim it rides: val2_s104's fast path, episodes 139, 142, 169,
    judged in; balls that fell in: 10 or more)."""
    min_mass_fraction: float = 0.3
    """Before lock: least probability mass, as a fraction of a whole disc on the table."""


def tracker_config_for_scene(
        *, fps: float, gravity_mps2: float, table_top_z: float, table_x_range_m: tuple[float, float],
        table_half_width_m: float, table_friction: float, bucket_inner_half_extent_m: float, bucket_rim_z: float,
        bucket_floor_z: float, bucket_wall_thickness_m: float, bucket_friction: float, bucket_restitution: float,
        ball_friction: float, ball_restitution: float, radius_range_m: tuple[float, float], radius_prior_m: float,
        bucket_centre_xy: tuple[float, float] | None = None, exposure_lag_s: float | None = None,
        base: TrackerConfig | None = None) -> TrackerConfig:
    """``base`` (default :class:`TrackerConfig`) with a scene's geometry: the one mapping from
    a level's nominal facts to the tracker's fields (rl passes its level's world,
    :func:`vision.tracking.manifest.tracker_config_from_manifest` a sequence dataset's).

    Args:
        fps: frame rate, Hz (the control rate).
        gravity_mps2: gravity's magnitude, m/s^2.
        table_top_z: height of the table top, world metres.
        table_x_range_m: the table top's ``(near, far)`` x edges, metres.
        table_half_width_m: half the table top's y extent (centred on y = 0), metres.
        table_friction: the table's lateral friction coefficient.
        bucket_inner_half_extent_m: half the bucket's inner width, metres.
        bucket_rim_z: height of the rim, world metres.
        bucket_floor_z: height of the inside of the floor, world metres.
        bucket_wall_thickness_m: thickness of the walls and floor, metres.
        bucket_friction: the bucket's lateral friction coefficient.
        bucket_restitution: the bucket's coefficient of restitution.
        ball_friction: the ball's lateral friction coefficient.
        ball_restitution: the ball's coefficient of restitution.
        radius_range_m: ``(min, max)`` ball radii the looks draw, metres.
        radius_prior_m: the radius assumed until the table frames estimate it, metres.
        bucket_centre_xy: the bucket's nominal centre, world metres (None: ``base``'s).
        exposure_lag_s: a blurred frame's lag (None: ``base``'s;
            :func:`vision.tracking.manifest.exposure_lag_s`).
        base: the noise and gating to keep.

    Returns:
        The config. Bullet multiplies two bodies' coefficients at a contact, so the sliding
        deceleration is ``ball_friction * table_friction * g`` and the rim's friction and
        restitution are the ball's times the bucket's.
    """
    extra: dict[str, Any] = {}
    if bucket_centre_xy is not None:
        extra["bucket_centre_xy"] = (bucket_centre_xy[0], bucket_centre_xy[1])
    if exposure_lag_s is not None:
        extra["exposure_lag_s"] = exposure_lag_s
    return dataclasses.replace(
        base or TrackerConfig(), fps=fps, gravity_mps2=gravity_mps2, table_top_z=table_top_z,
        table_x_range_m=(table_x_range_m[0], table_x_range_m[1]), table_y_range_m=(-table_half_width_m, table_half_width_m),
        bucket_inner_half_extent_m=bucket_inner_half_extent_m, bucket_rim_z=bucket_rim_z, bucket_floor_z=bucket_floor_z,
        bucket_wall_thickness_m=bucket_wall_thickness_m, slide_decel_mps2=ball_friction * table_friction * gravity_mps2,
        rim_restitution=ball_restitution * bucket_restitution, rim_friction=ball_friction * bucket_friction,
        radius_range_m=(radius_range_m[0], radius_range_m[1]), radius_prior_m=radius_prior_m, **extra)


class _Analysis(Protocol):
    """What :meth:`BallObservation.from_analysis` reads of a frame's analysis
    (:class:`vision.detector.FrameAnalysis`)."""

    @property
    def ball(self) -> BallEstimate: ...


@dataclass(frozen=True)
class BallObservation:
    """The ball in one frame, as the tracker reads it.

    Attributes:
        u_px: silhouette centre, column, pixels (not corrected for the off-axis offset).
        v_px: silhouette centre, row, pixels.
        radius_px: apparent (equal-area) radius, pixels; NaN if unknown.
        found: whether a ball was found at all.
        partial: much of the ball is hidden: the radius is not used, the centre is trusted less.
        mass_px: the blob's probability mass (or area), pixels; None if unknown.
        window: ``(u0, v0, w, h)`` of the full frame the ball was seen through (the fast
            path's window; ``u_px, v_px`` already in the full frame's pixels), None: the full
            frame. A ball cut by its edge shows too small a radius.
    """

    u_px: float
    v_px: float
    radius_px: float
    found: bool = True
    partial: bool = False
    mass_px: float | None = None
    window: tuple[int, int, int, int] | None = None

    @classmethod
    def missing(cls) -> BallObservation:
        """A frame without a ball."""
        return cls(float("nan"), float("nan"), float("nan"), found=False)

    @classmethod
    def from_estimate(cls, ball: BallEstimate, radius: str = "area") -> BallObservation:
        """From :class:`vision.ball_fit.BallEstimate`.

        Args:
            ball: the estimate.
            radius: ``"area"`` (``sqrt(area_px / pi)``: std 0.08 px on ground-truth masks) or
                ``"hough"`` (``radius_hough``: std 0.52 px, biased -0.67 px there).
        """
        if not ball.found:
            return cls.missing()
        uv = ball.uv_refined if np.all(np.isfinite(ball.uv_refined)) else ball.uv_hough
        if radius == "area":
            r = float(np.sqrt(ball.area_px / np.pi)) if ball.area_px > 0 else float("nan")
        elif radius == "hough":
            r = float(ball.radius_hough)
        else:
            raise ValueError(f"radius must be 'area' or 'hough', got {radius!r}")
        return cls(float(uv[0]), float(uv[1]), r, True, bool(ball.partial), float(ball.area_px))

    @classmethod
    def from_detection(cls, det: Detection) -> BallObservation:
        """From a :class:`vision.types.Detection` (any detector's: its silhouette centre and
        area; a detection without them reads as not found)."""
        uv = np.asarray(det.ball_uv_silhouette_px, float)
        if not det.ball_found or not all_finite(uv) or not math.isfinite(det.ball_area_px):
            return cls.missing()
        area = float(det.ball_area_px)
        r = float(np.sqrt(area / np.pi)) if area > 0 else float("nan")
        return cls(float(uv[0]), float(uv[1]), r, True, bool(det.ball_partial), area)

    @classmethod
    def from_analysis(cls, analysis: _Analysis, radius: str = "area") -> BallObservation:
        """From :class:`vision.detector.FrameAnalysis` (its ``ball``; see :meth:`from_estimate`)."""
        return cls.from_estimate(analysis.ball, radius)


@dataclass(frozen=True)
class TrackState:
    """The tracker's estimate after one frame.

    Attributes:
        t: time since the episode's first frame, seconds.
        xyz: ``(3,)`` ball centre, world metres (NaN before the first lock; the last
            estimate while lost).
        velocity: ``(3,)`` its velocity, world m/s.
        covariance: ``(6, 6)`` of ``(x, y, z, vx, vy, vz)``.
        found: a measurement was used this frame.
        predicted: the track is live but this frame had no usable measurement.
        regime: ``"table"``, ``"air"``, ``"bucket"``, or ``"none"`` before the first lock.
        radius_m: the ball radius in use, metres.
        lost: no measurement for ``lost_after_frames`` frames; waiting to re-initialise.
    """

    t: float
    xyz: np.ndarray
    velocity: np.ndarray
    covariance: np.ndarray
    found: bool
    predicted: bool
    regime: str
    radius_m: float
    lost: bool = False

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON form (lists and floats)."""
        return {"t": self.t, "xyz": self.xyz.tolist(), "velocity": self.velocity.tolist(),
                "found": self.found, "predicted": self.predicted, "regime": self.regime,
                "radius_m": self.radius_m, "lost": self.lost}
