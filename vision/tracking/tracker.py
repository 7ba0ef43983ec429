"""The 3-D ball tracker: per-frame silhouettes -> the ball's position and velocity over time.

An extended Kalman filter on ``(x, y, z, vx, vy, vz, R)`` (world metres, m/s; the ball's
radius a state in flight only, see below). It measures
``(u, v, r)``: the silhouette centre and equal-area radius of a sphere through the pinhole
camera (:class:`vision.tracking.projection.SphereView`), so the height of a ball in the air or
in the bucket comes from its apparent radius and the ballistic model, not from the table
plane. Motion has three regimes, ``table``, ``air`` and ``bucket`` (:mod:`vision.tracking.motion`).

The ball's radius ``R`` (23-27 mm; assuming 25 mm would cost up to +-80 mm of height at
1 m) is estimated while the ball is on the table: each frame's radius with the ray-plane
intersection on ``z = table_top_z + R`` solved jointly, from the resting frames before it
first moves and then from the rolling frames (which, unlike the resting ones, are not one
mask over and over; :mod:`vision.tracking.radius`). Once it leaves the table ``R`` joins the
filter's state, with the table estimate's error (``radius_flight_sigma_m``) and the
position's dependence on it (the height it had on the table top; a ball placed from its
``(u, v, r)`` along the ray), and is refined by the silhouettes: a ball scaled about the
camera looks the same, but gravity and the table top it left do not scale. A
detector may see the ball on the table a few per cent larger or smaller than it is (and not
so off it): ``R`` is clipped to the radius range, and on the table the ball is expected to
show the radius it has shown there (``radius_table_bias_max``), so that bias reads neither
as a lift nor as the arm hiding the ball.

Gating: a detection must be plausible and pass a chi-square gate on the innovation (wider
after a gap); plausibility, the confirmation of a new track and the restart after a strike
are :mod:`vision.tracking.acquisition`'s. After ``lost_after_frames`` frames without a measurement the
track is lost.

The parts, each with its own state or handed the filter's (:class:`~vision.tracking.state.FilterState`):
:class:`~vision.tracking.scene.SceneGeometry` (table, region, bucket),
:class:`~vision.tracking.radius.BallRadius` (the radius and its tests),
:class:`~vision.tracking.motion.MotionModel` (prediction, regimes) and
:class:`~vision.tracking.acquisition.Acquisition` (plausibility, pending detections, starts).
The tracker owns the filter's state and its measurement update.

Why not filterpy: it is unmaintained (last release 2018) and a 7-state EKF with one
nonlinear measurement is a hundred lines of numpy; the regimes, the clamp to the table
plane and the re-initialisation need the filter's internals anyway.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from kinematics.camera import PinholeCamera
from vision.tracking.acquisition import Acquisition
from vision.tracking.motion import MotionModel, inv_small
from vision.tracking.projection import SphereView
from vision.tracking.radius import BallRadius
from vision.tracking.scene import SceneGeometry
from vision.tracking.state import FilterState
from vision.tracking.types import BallObservation, TrackerConfig, TrackState

__all__ = ["BallTracker", "Outcome"]

Outcome = Literal["bucket", "off_table", "table"]


class BallTracker:
    """Track one ball through an episode; see the module docstring.

    Usage::

        tracker = BallTracker(TrackerConfig())
        tracker.reset(camera, bucket_centre_xy=(1.05, 0.0))
        for obs in observations:           # one BallObservation (or None) per frame
            state = tracker.update(obs)
        tracker.judged_outcome()

    Attributes (after :meth:`reset`):
        state: the filter's estimate and regime (:class:`~vision.tracking.state.FilterState`).
        scene: the table and the bucket (:class:`~vision.tracking.scene.SceneGeometry`).
        radius: the ball's radius (:class:`~vision.tracking.radius.BallRadius`).
        motion: the motion model (:class:`~vision.tracking.motion.MotionModel`).
        acquisition: plausibility and track starts (:class:`~vision.tracking.acquisition.Acquisition`).
    """

    state: FilterState
    scene: SceneGeometry
    radius: BallRadius
    motion: MotionModel
    acquisition: Acquisition

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._view: SphereView | None = None

    # -- episode -----------------------------------------------------------------------------

    def reset(self, camera: PinholeCamera, bucket_centre_xy: tuple[float, float] | None = None,
              radius_m: float | None = None) -> None:
        """Start an episode.

        Args:
            camera: the episode's camera (fixed for the episode).
            bucket_centre_xy: the bucket's centre, world metres (None: the config's).
            radius_m: the ball radius if known (then not estimated), metres.
        """
        c = self.config
        self._view = SphereView(camera)
        self._size = (camera.width or 0, camera.height or 0)
        self.scene = SceneGeometry(c, bucket_centre_xy if bucket_centre_xy is not None else c.bucket_centre_xy)
        self.radius = BallRadius(c, self._view, radius_m)
        self.motion = MotionModel(c, self.scene, self.radius)
        self.acquisition = Acquisition(c, self._view, self._size, self.scene, self.radius)
        self.state = FilterState.empty()
        self._frame = -1
        self._misses = 0
        self._lost = False
        self._ever_bucket = False
        self._bucket_frames = 0  # frames measured in the bucket regime
        self._height_nis: list[float] = []
        # measurement noise by case: 2 partial (centre only, trusted less), 3 whole ball; the
        # table regime uses the whole ball's centre only (its first two rows)
        self._R_meas = {2: np.diag([c.sigma_uv_partial_px**2] * 2),
                        3: np.diag([c.sigma_uv_px**2] * 2 + [c.sigma_r_px**2])}

    def set_bucket_centre(self, bucket_centre_xy: tuple[float, float]) -> None:
        """The bucket's centre, world metres, when it is found only after :meth:`reset`."""
        self.view  # noqa: B018 - raises before reset
        self.scene.set_bucket_centre(bucket_centre_xy)

    @property
    def radius_m(self) -> float:
        """The ball radius in use, metres (the prior until frames on the table estimate it)."""
        return self.radius.value

    @property
    def view(self) -> SphereView:
        """The episode's sphere model (after :meth:`reset`)."""
        if self._view is None:
            raise RuntimeError("BallTracker.reset(camera) must be called before tracking")
        return self._view

    # -- the per-frame step ----------------------------------------------------------------

    def update(self, obs: BallObservation | None) -> TrackState:
        """Advance one frame (``1 / fps`` s) with this frame's observation (None: no detection)."""
        self.view  # noqa: B018 - raises before reset
        s, motion = self.state, self.motion
        self._frame += 1
        tracking = s.regime != "none" and not self._lost
        if tracking:
            motion.predict(s, 1)
            if not self.scene.in_region(s.x[:3]):  # fell out of the scene (off the table)
                self._lost, tracking = True, False
        z = self._measurement(obs)
        used = False
        if z is not None and self.acquisition.plausible(z, obs, tracking, s.moved):  # type: ignore[arg-type]
            if tracking and (self._try_update(z) or self._try_impulse(z, obs)):
                used = True
                self.acquisition.clear()
            else:
                self.acquisition.add(z, self._frame)
                if self.acquisition.consistent(s.regime != "none" and not self._lost):
                    self._start()
                    used = True
        if tracking and not used:
            self._misses += 1
            if self._misses >= self.config.lost_after_frames:
                self._lost = True
        elif used:
            self._misses = 0
            self._lost = False
        if s.regime == "table" and not s.moved and not self._lost:
            motion.hold_still(s)  # never struck: at rest
        if used and s.regime == "table" and s.moved and not np.isnan(z[2]):
            self.radius.add_rolling(z, s.x[:3])
        if used and s.regime == "bucket":  # measurements inside the bucket, not only predictions
            self._bucket_frames += 1
            self._ever_bucket |= self._bucket_frames >= self.config.bucket_confirm_frames
        return self._state(used)

    def judged_outcome(self) -> Outcome:
        """``"bucket"``, ``"off_table"`` or ``"table"``: where the ball ended, from the last estimate.

        A ball measured in the bucket (``bucket_confirm_frames`` frames) is in it. A ball still
        in the air (or lost in the air) is flown on ballistically to the table plane or the rim
        plane. A ball rolling on the table that leaves the camera's view (its centre out of the
        image by the next frame) is off the table as far as anyone knows (the rendered
        episodes' rule). A ball on (or lost over) the table's extents is on the table; anywhere
        else it is off the table.
        """
        s, scene, R = self.state, self.scene, self.radius.value
        if self._ever_bucket or (s.regime == "bucket" and scene.in_bucket(s.x, R)):
            return "bucket"
        if s.regime == "none":
            return "table"
        x = s.x.copy()
        if s.regime == "table" and math.hypot(x[3], x[4]) > self.config.rest_speed_mps:
            u, v = self.view.measure_one(x[:3] + x[3:6] / self.config.fps, R)[:2]
            w, h = self._size
            if w and not (0 <= u <= w - 1 and 0 <= v <= h - 1):
                return "off_table"
        if s.regime == "air":
            x = self.motion.fly_out(x)
            if scene.in_bucket(x, R):
                return "bucket"
        return "table" if scene.over_table(x[:2]) else "off_table"

    # -- a new track -------------------------------------------------------------------------

    def _start(self) -> None:
        """Restart the filter where the acquisition says (:meth:`Acquisition.start`), replayed
        through the pending detections."""
        s, motion, start = self.state, self.motion, self.acquisition.start(self.state)
        R = self.radius.value
        s.regime, s.moved, s.landed, s.slide_s = start.regime, start.moved, False, None
        s.x = np.concatenate([start.xyz, start.velocity_xyz, [R]])
        s.P = start.P
        if start.table_like:
            motion.clamp_to_table(s)
        elif s.moved:  # placed from its (u, v, r): along the ray as far as R is off
            motion.open_radius(s, (start.xyz - self.view.origin_world) / R)
        self._height_nis.clear()
        motion.transitions(s)
        last = start.pending[0].frame
        for p in start.pending[1:]:
            motion.predict(s, p.frame - last)
            last = p.frame
            misses, self._misses = self._misses, 0
            self._try_update(p.uvr)
            self._misses = misses
        motion.predict(s, self._frame - last)
        self.acquisition.clear()

    # -- measurement -----------------------------------------------------------------------

    def _measurement(self, obs: BallObservation | None) -> np.ndarray | None:
        """``(u, v, r)`` (``r`` NaN for a partial ball), radius corrected; None if not found."""
        if obs is None or not obs.found or not (math.isfinite(obs.u_px) and math.isfinite(obs.v_px)):
            return None
        s, radius = self.state, self.radius
        r = obs.radius_px / self.config.radius_px_scale
        tracking = s.regime != "none" and not self._lost
        if math.isfinite(r) and tracking and (obs.partial or s.regime == "table"):
            # the detector's flag compares the area with a nominal ball on the table plane; a
            # ball lower down (over the bucket) or smaller is flagged though whole: judge it
            # against the radius the track predicts instead. On the table, where the height is
            # known, a ball that looks smaller than that is partly hidden even if not flagged
            # (the arm coming down over it: its centre shifts by a pixel, no strike)
            if r < self.config.partial_radius_ratio * radius.least_r(s.x[:3], s.regime == "table"):
                r = math.nan
        elif obs.partial and math.isfinite(r) and not tracking:
            # before lock the flag stands unless the radius is that of a whole ball on the
            # table there, within 3 sigma and the detector's bias there (a small ball away
            # from the frame's centre is flagged against the nominal one; val_s103 episode 29:
            # a 23 mm ball seen 10 % small at rest, flagged in every frame, was never tracked)
            (lo, hi), tol = radius.apparent_range(), 3 * radius.value * self.config.sigma_r_px / r
            if not lo - tol <= radius.plane_radius(np.array([obs.u_px, obs.v_px, r])) <= hi + tol:
                r = math.nan
        elif obs.partial or not math.isfinite(r):
            r = math.nan
        u0, v0, w, h = obs.window if obs.window is not None else (0, 0, *self._size)
        rp, du, dv = obs.radius_px + self.config.border_margin_px, obs.u_px - u0, obs.v_px - v0
        if w and math.isfinite(r) and not (rp < du < w - 1 - rp and rp < dv < h - 1 - rp):
            r = math.nan  # cut by the image's (or the window's) border: its area (hence radius) is too small
        return np.array([obs.u_px, obs.v_px, r])

    def _try_update(self, z: np.ndarray, struck: bool = False) -> bool:
        """One EKF update with ``z`` if it passes the gate; whether it was used (``struck``: as
        :meth:`_try_impulse`'s, the ball no longer at rest whatever its velocity says).

        On the table only the centre updates the state (its height is known); the radius
        feeds the radius estimate while the ball rests, then the left-the-table test.
        """
        c, s, radius = self.config, self.state, self.radius
        partial = bool(np.isnan(z[2]))
        n = 2 if partial or s.regime == "table" else 3
        h, J = self.view.measure_jacobian(s.x[:3], radius.value)
        if s.regime == "table":
            scale = radius.table_scale()
            h[2], J[2] = scale * h[2], scale * J[2]
        H = np.zeros((n, 7))
        H[:, :3] = J[:n]
        # d(u, v, r)/dR: a ball scaled about the camera, centre and radius alike, looks the
        # same, so J_R R = -J (p - o); zero weight where R is not a state (P's row 6 zero)
        H[:, 6] = (-J @ (s.x[:3] - self.view.origin_world) / radius.value)[:n]
        P = s.P
        PHt = P @ H.T
        S = H @ PHt + (self._R_meas[2] if partial else self._R_meas[3][:n, :n])
        S_inv = inv_small(S)
        y = (z - h)[:n]
        d2 = float(y @ S_inv @ y)
        gate = c.gate_chi2[n - 2] * (c.reacquire_gate_scale if self._misses >= c.gap_frames else 1.0)
        if d2 > gate:
            return False
        if partial and s.regime == "table" and not struck and np.hypot(s.x[3], s.x[4]) < c.rest_speed_mps:
            # a resting ball mostly under the arm: the sliver's centre leans towards its
            # visible side by millimetres; it confirms the ball is there, the state stays
            if s.moved:  # (a ball never struck is held in update())
                self.motion.hold_still(s)
            return True
        if s.regime == "table" and not partial:
            if not (s.moved or radius.fixed):
                radius.add_resting(z)
            else:
                s_rr = float(J[2] @ P[:3, :3] @ J[2]) + c.sigma_r_px**2
                if self._height_check((z[2] - h[2]) / np.sqrt(s_rr)):
                    return self._try_update(z)  # now in the air: the radius measures the height
        K = PHt @ S_inv
        if partial and s.regime != "table":
            # a partly hidden ball's centre says nothing reliable about its depth: without the
            # radius the state would slide along the viewing ray (the bucket's wall hides the
            # ball at the bottom), so the height and vertical speed are left to the motion
            # model (a suboptimal gain: Joseph form keeps P consistent)
            K[[2, 5, 6], :] = 0.0
            A = np.eye(7) - K @ H
            P = A @ P @ A.T + K @ self._R_meas[2] @ K.T
        else:
            P = P - K @ S @ K.T
        s.x = s.x + K @ y
        s.P = 0.5 * (P + P.T)
        if s.radius_open:  # in flight: the radius refined with the position
            radius.from_state(s.x)
        if s.regime == "table":
            self.motion.clamp_to_table(s)
            speed_sigma = np.sqrt(s.P[3, 3] + s.P[4, 4])
            if np.hypot(s.x[3], s.x[4]) > c.rest_speed_mps + 3 * speed_sigma:
                s.moved = True
        self.motion.transitions(s)
        return True

    def _try_impulse(self, z: np.ndarray, obs: BallObservation | None) -> bool:
        """A whole detection that failed the gate, tried as a sudden change of velocity (the bat
        struck the ball, or it hit the bucket's wall) between the last frame and this one.

        The velocity covariance grows by ``init_speed_sigma_mps`` per axis as if the change
        happened one frame ago (position by ``dt`` times that), and the detection must pass the
        ordinary gate under it, lie within a frame's reach at ``max_speed_mps``, and have the
        mass a new track needs. Then it updates the track at once instead of waiting for
        ``maneuver_frames`` detections; otherwise the state is left as it was.
        """
        c, s, R = self.config, self.state, self.radius.value
        on_table = s.regime == "table"
        if (np.isnan(z[2]) and not on_table) or self._misses >= c.gap_frames:
            return False
        # on the table the centre alone places the ball (its height is known): a struck ball
        # the detector sees smaller than it is, read as partly hidden, is struck all the same
        guess = self.view.on_plane(z[:2], self.scene.table_z(R), R) if on_table else self.view.from_uvr(z, R)
        if np.linalg.norm(guess[:2] - s.x[:2]) > c.max_speed_mps / c.fps + c.init_step_margin_m:
            return False
        r = self.view.measure_one(guess, R)[2] if np.isnan(z[2]) else z[2]
        if obs is not None and obs.mass_px is not None and obs.mass_px < c.min_mass_fraction * np.pi * r**2:
            return False
        saved = (s.x.copy(), s.P.copy(), s.regime, s.moved, list(self._height_nis),
                 s.landed, s.slide_s, R)  # all that a trial update may change but radius_open
        dt, s2 = 1.0 / c.fps, c.init_speed_sigma_mps**2
        # vertically only where something can push the ball up or down: the bucket's rim and
        # walls (in free flight a radius a few per cent off, which the detector gives now and
        # then, would pass as one and lift the track off its parabola)
        near = self.scene.walls.near(s.x[:3], R + float(np.linalg.norm(s.x[3:6])) / c.fps
                                     + c.init_step_margin_m)  # within the frame's reach, and some
        dims = [0, 1, 2] if s.regime in ("air", "bucket") and not s.landed and near else [0, 1]
        for i in dims:
            s.P[i, i] += dt * dt * s2
            s.P[i, i + 3] += dt * s2
            s.P[i + 3, i] += dt * s2
            s.P[i + 3, i + 3] += s2
        at_rest = on_table and math.hypot(s.x[3], s.x[4]) < c.rest_speed_mps
        s.moved = True
        speed = np.linalg.norm(s.x[3:6]) if self._try_update(z, struck=True) else math.inf
        if speed <= c.max_speed_mps and not (at_rest and speed < c.strike_min_speed_mps):
            if s.regime == "table" and s.slide_s is None and c.slide_decel_mps2 > 0:
                s.slide_s = 0.0  # struck: it slides from here
            return True
        (s.x, s.P, s.regime, s.moved, self._height_nis, s.landed, s.slide_s, self.radius.value) = saved
        return False

    def _height_check(self, nis_r: float) -> bool:
        """Windowed test of the radius innovation on the table; True when it switched to ``air``."""
        c = self.config
        self._height_nis.append(nis_r)
        del self._height_nis[:-c.height_window]
        if len(self._height_nis) == c.height_window and (
                sum(self._height_nis) / np.sqrt(c.height_window) > c.height_threshold_sigma):
            self._height_nis.clear()
            self.motion.set_air(self.state, vz_sigma=c.lift_vz_sigma_mps, z_sigma=c.lift_z_sigma_m)
            return True
        return False

    def _state(self, used: bool) -> TrackState:
        s = self.state
        active = s.regime != "none" and not self._lost
        xyz, velocity = s.x[:3].copy(), s.x[3:6].copy()
        lag = self.config.exposure_lag_s
        if lag and active:  # the measurements are of the mid-exposure: forward to the frame's time
            xyz += lag * velocity
            if s.regime == "air" or (s.regime == "bucket" and not s.landed):
                xyz += 0.5 * lag * lag * self.motion.g
                velocity += lag * self.motion.g
        return TrackState(
            t=self._frame / self.config.fps, xyz=xyz, velocity=velocity,
            covariance=s.P[:6, :6].copy(), found=used, predicted=active and not used,
            regime=s.regime, radius_m=self.radius.value, lost=self._lost)
