"""The motion model of :class:`vision.tracking.tracker.BallTracker`: one frame's prediction in each
regime, the transitions between them, and the scene's geometry they test.

* ``table``: the centre held at ``table_top_z + R``, a random walk of the horizontal
  velocity (held at zero until the first strike, and for a resting ball under the arm:
  ``_hold_still``); a struck ball first slides (decelerating along its velocity until it is down to
  5/7 of its launch speed); off the table's edge it falls from where it crossed it.
* ``air``: ballistic; near the bucket in sub-steps that bounce off its rim and walls
  (:mod:`vision.tracking.bucket`). The ball's radius joins the state here (``_open_radius``)
  and leaves it on the table (``_clamp_to_table``).
* ``bucket``: the same inside the bucket, until it lands on the floor; then it rolls on the
  floor, the walls stopping it.

:class:`TrackMotion` is a mixin of :class:`~vision.tracking.tracker.BallTracker`: it moves the
filter's state and covariance (``_x``, ``_P``, ``_regime``, ...), which the tracker owns.
"""

from __future__ import annotations

import math

import numpy as np

from vision.tracking.bucket import bounce, fly

__all__ = ["TrackMotion", "inv_small", "white_accel_q"]

_Z_TINY = 1e-12  # variance of a clamped coordinate (keeps P positive semi-definite)


class TrackMotion:
    """Prediction, regime transitions and scene geometry (a mixin of
    :class:`~vision.tracking.tracker.BallTracker`; see the module docstring)."""

    def _predict(self, frames: int) -> None:
        for _ in range(frames):
            regime = self._regime
            if regime == "bucket" and self._landed:  # rolls on the floor; the walls stop it
                self._x = self._F @ self._x
                self._P = self._F @ self._P @ self._F.T + self._Q_table
                self._regime_transitions()
                continue
            F, x0 = self._F, self._x
            self._x = F @ x0
            touched = False
            if regime in ("air", "bucket"):
                dt = 1.0 / self.config.fps
                self._x[:3] += 0.5 * dt * dt * self._g
                self._x[3:6] += dt * self._g
                if self._walls.near(self._x[:3], self._radius + self.config.max_speed_mps * dt):
                    touched = self._fly_near_walls(x0)
            if regime == "table" and self._slide_s is not None:
                self._slide(self._slide_s)
            Q = self._Q_table if regime == "table" else self._Q_air
            self._P = F @ self._P @ F.T + (Q + self._Q_rim if touched else Q)
            self._regime_transitions()

    def _regime_transitions(self) -> None:
        c, x = self.config, self._x
        if self._regime == "table":
            if not self._over_table(x[:2]):
                self._set_air(vz_sigma=c.edge_vz_sigma_mps)
                t = self._time_off_table()  # falling since the centre crossed the edge
                x[2] -= 0.5 * c.gravity_mps2 * t * t
                x[5] = -c.gravity_mps2 * t
            else:
                self._clamp_to_table()
        elif self._regime == "air":
            if self._in_bucket(x, entering=True):
                self._regime = "bucket"
            elif x[2] <= self._table_z() and self._over_table(x[:2]) and x[5] <= 0:
                self._regime = "table"
                self._clamp_to_table()
        if self._regime == "bucket" and self._landed:
            self._keep_inside()
            self._hold_height(c.bucket_floor_z + self._radius)
        elif self._regime == "bucket" and self._on_rim(x):
            self._regime = "air"  # back up on the rim, as a ball that never went in
        elif self._regime == "bucket":  # falls in, its walls and rim bouncing it (it may ride the rim)
            floor = c.bucket_floor_z + self._radius
            if x[2] <= floor:  # on the floor: bounced (vz gone), it rolls on
                x[3:6] = bounce(x[3:6], np.array([0.0, 0.0, 1.0]), c.rim_restitution, c.rim_friction)
                self._landed = True
                self._hold_height(floor)

    def _on_rim(self, x: np.ndarray) -> bool:
        """Whether a centre is above the rim plane and over the wall's inner edge (closer to it
        than a ball that enters, :meth:`_in_bucket`): the ball is on the rim, and may roll
        off it either way (val2_s104 episode 171, true masks: flown onto the far wall's top
        and in below its plane, it rode the wall and fell outside, judged in the bucket)."""
        c = self.config
        half = c.bucket_inner_half_extent_m
        bx, by = self._bucket_xy
        edge = half - max(abs(x[0] - bx), abs(x[1] - by))
        return bool(x[2] > c.bucket_rim_z and edge < self._radius - c.rim_margin_m)

    def _keep_inside(self) -> None:
        """A ball in the bucket stays in its inner box, its speed into a wall stopped."""
        x, lim = self._x, self.config.bucket_inner_half_extent_m - self._radius
        for i, centre in enumerate(self._bucket_xy):
            if x[i] > centre + lim:
                x[i], x[i + 3] = centre + lim, min(x[i + 3], 0.0)
            elif x[i] < centre - lim:
                x[i], x[i + 3] = centre - lim, max(x[i + 3], 0.0)

    def _fly_near_walls(self, x0: np.ndarray) -> bool:
        """The frame's flight from ``x0`` redone in sub-steps that bounce off the bucket's rim and
        walls (:func:`vision.tracking.bucket.fly`); whether it touched them (the covariance then
        grows by the contact's uncertainty; its Jacobian is left to that)."""
        c = self.config
        p, v, touched = fly(x0[:3], x0[3:6], self._g, 1.0 / c.fps, self._radius, self._walls,
                            c.rim_restitution, c.rim_friction)
        if touched:
            self._x = np.concatenate([p, v, x0[6:]])
        return touched

    def _slide(self, t: float) -> None:
        """One frame of the slide's friction on the (already moved on) state.

        The launch speed is the current speed plus what the slide took so far, so the slide
        ends where the estimate says it does; within the frame it ends in, the deceleration
        acts for the rest of the slide only. (The deceleration's dependence on the direction
        of ``v`` is left out of the Jacobian: it is ``a dt / |v|``, under 0.05.)
        """
        c, dt, x = self.config, 1.0 / self.config.fps, self._x
        speed = math.hypot(x[3], x[4])
        a = c.slide_decel_mps2
        left = (speed - c.slide_speed_ratio * (speed + a * t)) / a if speed > 0 else 0.0
        if left <= 0:
            self._slide_s = None
            return
        tau = min(dt, left)
        ux, uy = x[3] / speed, x[4] / speed
        x[0] -= ux * a * tau * (dt - 0.5 * tau)  # F moved it on at the frame's start velocity
        x[1] -= uy * a * tau * (dt - 0.5 * tau)
        x[3] -= ux * a * tau
        x[4] -= uy * a * tau
        self._slide_s = t + dt if tau == dt else None

    def _time_off_table(self) -> float:
        """Seconds since the centre, moving at its velocity, crossed the table top's edge (at most a frame)."""
        c, x = self.config, self._x
        t = 0.0
        for i, (lo, hi) in ((0, c.table_x_range_m), (1, c.table_y_range_m)):
            over = x[i] - hi if x[i] > hi else lo - x[i]
            if over > 0 and abs(x[i + 3]) > 0:
                t = max(t, over / abs(x[i + 3]))
        return min(t, 1.0 / c.fps)

    def _set_air(self, vz_sigma: float, z_sigma: float = 0.0) -> None:
        self._regime = "air"
        self._moved = True
        self._slide_s = None
        self._P[5, 5] = max(self._P[5, 5], vz_sigma**2)
        self._P[2, 2] = max(self._P[2, 2], z_sigma**2)
        self._open_radius(np.array([0.0, 0.0, 1.0]))  # its height was the table top's plus R

    def _open_radius(self, dxyz_dR: np.ndarray) -> None:
        """The radius joins the state (off the table): its uncertainty ``radius_flight_sigma_m``
        (none if given; the radius range's spread if the table gave no sample: a track that
        starts in the air), the position's dependence on it ``dxyz_dR`` ``(3,)`` (a ball on the
        table: its height; one placed from its ``(u, v, r)``: along the viewing ray)."""
        c, est = self.config, self._radius_estimate
        sigma = c.radius_flight_sigma_m if est.resting or est.rolling else max(
            c.radius_flight_sigma_m, (c.radius_range_m[1] - c.radius_range_m[0]) / math.sqrt(12))
        s2 = 0.0 if self._radius_fixed else sigma**2
        self._radius_open = True
        x, P = self._x, self._P
        x[6] = self._radius
        P[6, :] = P[:, 6] = 0.0
        P[:3, :3] += s2 * np.outer(dxyz_dR, dxyz_dR)
        P[:3, 6] = P[6, :3] = s2 * dxyz_dR
        P[6, 6] = s2

    def _clamp_to_table(self) -> None:
        """On the table top, the radius out of the state (the table's estimate sets it)."""
        self._radius_open = False
        self._x[6] = self._radius
        self._P[6, :] = self._P[:, 6] = 0.0
        self._hold_height(self._table_z())

    def _radius_jacobian(self, J_xyz: np.ndarray) -> np.ndarray:
        """``(3,)`` d(u, v, r)/dR from the Jacobian ``(3, 3)`` w.r.t. the centre: a ball scaled
        about the camera, centre and radius alike, looks the same, so ``J_R R = -J (p - o)``."""
        return -J_xyz @ (self._x[:3] - self.view.origin_world) / self._radius

    def _hold_height(self, z: float) -> None:
        """The centre at height ``z`` with no vertical speed, both known (on the table, on the floor)."""
        self._x[2], self._x[5] = z, 0.0
        P = self._P
        P[2, :] = P[:, 2] = P[5, :] = P[:, 5] = 0.0
        P[2, 2] = P[5, 5] = _Z_TINY

    def _hold_still(self) -> None:
        """A zero-velocity update of the horizontal velocity (std ``rest_hold_sigma_mps``): a
        ball not yet struck, or a resting ball that only a sliver shows (the arm over it),
        stays where it is; without it the prediction would carry it on at whatever speed the
        last frames left (val2_s104 episodes 5, 55, 159: 4-6 mm/s, 15-23 mm off after 4 s
        under the arm)."""
        P, s2 = self._P, self.config.rest_hold_sigma_mps**2
        S = P[3:5, 3:5] + s2 * np.eye(2)
        K = P[:, 3:5] @ inv_small(S)
        self._x = self._x - K @ self._x[3:5]
        P = P - K @ P[3:5, :]
        self._P = 0.5 * (P + P.T)
        self._clamp_to_table()

    def _fly_out(self, x: np.ndarray) -> np.ndarray:
        """Fly ``x`` ballistically until it reaches the table top (over the table) or the rim plane."""
        dt, x = 1.0 / self.config.fps, x.copy()
        for _ in range(int(3 * self.config.fps)):
            if self._in_bucket(x, entering=True) or (x[2] <= self._table_z() and self._over_table(x[:2])):
                break
            if x[2] < self.config.bucket_rim_z:
                break
            x[:3] += dt * x[3:6] + 0.5 * dt * dt * self._g
            x[3:6] += dt * self._g
        return x
    # -- geometry -----------------------------------------------------------------------------

    def _table_z(self) -> float:
        return self.config.table_top_z + self._radius

    def _in_region(self, xyz: np.ndarray) -> bool:
        c = self.config
        return bool(c.region_x_range_m[0] <= xyz[0] <= c.region_x_range_m[1]
                    and c.table_y_range_m[0] - c.region_margin_m <= xyz[1] <= c.table_y_range_m[1] + c.region_margin_m
                    and xyz[2] >= c.region_z_min - c.height_margin_m)

    def _over_table(self, xy: np.ndarray, margin: float = 0.0) -> bool:
        c = self.config
        return bool(c.table_x_range_m[0] - margin <= xy[0] <= c.table_x_range_m[1] + margin
                    and c.table_y_range_m[0] - margin <= xy[1] <= c.table_y_range_m[1] + margin)

    def _in_bucket(self, x: np.ndarray, entering: bool = False) -> bool:
        """Inside the bucket's inner box, below the rim; ``entering``: having just crossed the
        rim plane (within one frame's fall), not coming in from under it."""
        c, half = self.config, self.config.bucket_inner_half_extent_m
        low = c.bucket_rim_z - abs(x[5]) / c.fps - 0.01 if entering else c.bucket_floor_z - 0.01
        if entering:  # a centre within a radius of the wall hits the rim instead
            half -= self._radius - c.rim_margin_m
        bx, by = self._bucket_xy
        return bool(abs(x[0] - bx) <= half and abs(x[1] - by) <= half and low < x[2] < c.bucket_rim_z)


def white_accel_q(dt: float, sigma: float, dims: int) -> np.ndarray:
    """Process noise ``(2 dims, 2 dims)`` of white acceleration of std ``sigma`` (m/s^2) per
    axis, for a state of ``dims`` positions then ``dims`` velocities."""
    q = sigma**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    return np.kron(q, np.eye(dims))


def inv_small(S: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive-definite ``(2, 2)`` or ``(3, 3)`` (adjugate; numpy's
    ``inv`` costs more in call overhead than this in arithmetic)."""
    if S.shape[0] == 2:
        a, b, d = S[0, 0], S[0, 1], S[1, 1]
        return np.array([[d, -b], [-b, a]]) / (a * d - b * b)
    (a, b, c), (_, e, f), (_, _, i) = S.tolist()
    m00, m01, m02 = e * i - f * f, c * f - b * i, b * f - c * e
    m11, m12, m22 = a * i - c * c, b * c - a * f, a * e - b * b
    return np.array([[m00, m01, m02], [m01, m11, m12], [m02, m12, m22]]) / (a * m00 + b * m01 + c * m02)
