"""The motion model of :class:`vision.tracking.tracker.BallTracker`: one frame's prediction in each
regime and the transitions between them:

* ``table``: on the table top, the centre's height held at ``table_top_z + R``, ``vz = 0``,
  horizontal velocity as a random walk (white acceleration noise; Bullet's rolling
  friction of 1e-4 is far below what 60 Hz frames can see, so no rolling deceleration);
  until its first strike (an impulse or a restart) the ball is held at rest, its velocity
  zero (:meth:`MotionModel.hold_still`).
  A struck ball first slides: from the strike (an impulse on the table) it decelerates
  along its velocity at ``slide_decel_mps2`` until its speed is ``slide_speed_ratio`` (5/7)
  of the launch speed, then rolls (about 7 frames after a 1.5 m/s strike);
* ``air``: gravity, small white acceleration noise. Entered when the centre leaves the
  table top's extents or the radius says, over several frames, that the ball is clearly
  above the plane; left for ``table`` when it comes down on the table. Near the bucket
  the frame's flight is sub-stepped against the rim and the walls, off which it bounces
  (:mod:`vision.tracking.bucket`). The ball's radius joins the state here
  (:meth:`MotionModel.open_radius`) and leaves it on the table (:meth:`MotionModel.clamp_to_table`);
* ``bucket``: entered when the centre crosses the rim plane inside the bucket's inner box:
  ballistic against the walls until it reaches the floor, then rolling on it as on the
  table, the walls stopping it (absorbing: restitution 0.09, a ball seldom bounces out).

:class:`MotionModel` is a part of :class:`~vision.tracking.tracker.BallTracker`: it moves the
:class:`~vision.tracking.state.FilterState` handed to it, in the scene
(:class:`~vision.tracking.scene.SceneGeometry`) with the ball's radius
(:class:`~vision.tracking.radius.BallRadius`) it was built with.
"""

from __future__ import annotations

import math

import numpy as np

from vision.tracking.bucket import bounce, fly
from vision.tracking.radius import BallRadius
from vision.tracking.scene import SceneGeometry
from vision.tracking.state import FilterState
from vision.tracking.types import TrackerConfig

__all__ = ["MotionModel", "inv_small", "white_accel_q"]

_Z_TINY = 1e-12  # variance of a clamped coordinate (keeps P positive semi-definite)


class MotionModel:
    """Prediction and regime transitions of a :class:`FilterState` (see the module docstring).

    Args:
        config: frame rate, gravity, process noise, the contacts' coefficients.
        scene: the table and the bucket.
        radius: the ball's radius in use (read at each call).

    Attributes:
        F: ``(7, 7)`` one frame's constant-velocity transition.
        g: ``(3,)`` gravity, m/s^2.
    """

    def __init__(self, config: TrackerConfig, scene: SceneGeometry, radius: BallRadius) -> None:
        c = self.config = config
        self.scene, self.radius = scene, radius
        dt = 1.0 / c.fps
        self.F = np.eye(7)
        self.F[:3, 3:6] = dt * np.eye(3)
        # no process noise on the 7th state, the radius (a constant)
        self._Q_air = np.pad(white_accel_q(dt, c.accel_noise_air_mps2, 3), (0, 1))
        self._Q_table = np.pad(white_accel_q(dt, c.accel_noise_table_mps2, 3), (0, 1))
        self._Q_table[[2, 5], :] = 0.0
        self._Q_table[:, [2, 5]] = 0.0
        self._Q_rim = np.diag([c.rim_position_sigma_m**2] * 3 + [c.rim_velocity_sigma_mps**2] * 3 + [0.0])
        self.g = np.array([0.0, 0.0, -c.gravity_mps2])

    def predict(self, s: FilterState, frames: int) -> None:
        """Move ``s`` on by ``frames`` frames (``1 / fps`` s each), its regime's transitions after each."""
        for _ in range(frames):
            regime = s.regime
            if regime == "bucket" and s.landed:  # rolls on the floor; the walls stop it
                s.x = self.F @ s.x
                s.P = self.F @ s.P @ self.F.T + self._Q_table
                self.transitions(s)
                continue
            F, x0 = self.F, s.x
            s.x = F @ x0
            touched = False
            if regime in ("air", "bucket"):
                dt = 1.0 / self.config.fps
                s.x[:3] += 0.5 * dt * dt * self.g
                s.x[3:6] += dt * self.g
                if self.scene.walls.near(s.x[:3], self.radius.value + self.config.max_speed_mps * dt):
                    touched = self._fly_near_walls(s, x0)
            if regime == "table" and s.slide_s is not None:
                self._slide(s, s.slide_s)
            Q = self._Q_table if regime == "table" else self._Q_air
            s.P = F @ s.P @ F.T + (Q + self._Q_rim if touched else Q)
            self.transitions(s)

    def transitions(self, s: FilterState) -> None:
        """The regime ``s`` is in now: off the table's edge, into the bucket, down on the table,
        on the bucket's floor or back up on its rim."""
        c, x, scene, R = self.config, s.x, self.scene, self.radius.value
        if s.regime == "table":
            if not scene.over_table(x[:2]):
                self.set_air(s, vz_sigma=c.edge_vz_sigma_mps)
                t = self._time_off_table(s)  # falling since the centre crossed the edge
                x[2] -= 0.5 * c.gravity_mps2 * t * t
                x[5] = -c.gravity_mps2 * t
            else:
                self.clamp_to_table(s)
        elif s.regime == "air":
            if scene.in_bucket(x, R, entering=True):
                s.regime = "bucket"
            elif x[2] <= scene.table_z(R) and scene.over_table(x[:2]) and x[5] <= 0:
                s.regime = "table"
                self.clamp_to_table(s)
        if s.regime == "bucket" and s.landed:
            scene.keep_inside(s.x, R)
            self.hold_height(s, c.bucket_floor_z + R)
        elif s.regime == "bucket" and scene.on_rim(x, R):
            s.regime = "air"  # back up on the rim, as a ball that never went in
        elif s.regime == "bucket":  # falls in, its walls and rim bouncing it (it may ride the rim)
            floor = c.bucket_floor_z + R
            if x[2] <= floor:  # on the floor: bounced (vz gone), it rolls on
                x[3:6] = bounce(x[3:6], np.array([0.0, 0.0, 1.0]), c.rim_restitution, c.rim_friction)
                s.landed = True
                self.hold_height(s, floor)

    def _fly_near_walls(self, s: FilterState, x0: np.ndarray) -> bool:
        """The frame's flight from ``x0`` redone in sub-steps that bounce off the bucket's rim and
        walls (:func:`vision.tracking.bucket.fly`); whether it touched them (the covariance then
        grows by the contact's uncertainty; its Jacobian is left to that)."""
        c = self.config
        p, v, touched = fly(x0[:3], x0[3:6], self.g, 1.0 / c.fps, self.radius.value, self.scene.walls,
                            c.rim_restitution, c.rim_friction)
        if touched:
            s.x = np.concatenate([p, v, x0[6:]])
        return touched

    def _slide(self, s: FilterState, t: float) -> None:
        """One frame of the slide's friction on the (already moved on) state.

        The launch speed is the current speed plus what the slide took so far, so the slide
        ends where the estimate says it does; within the frame it ends in, the deceleration
        acts for the rest of the slide only. (The deceleration's dependence on the direction
        of ``v`` is left out of the Jacobian: it is ``a dt / |v|``, under 0.05.)
        """
        c, dt, x = self.config, 1.0 / self.config.fps, s.x
        speed = math.hypot(x[3], x[4])
        a = c.slide_decel_mps2
        left = (speed - c.slide_speed_ratio * (speed + a * t)) / a if speed > 0 else 0.0
        if left <= 0:
            s.slide_s = None
            return
        tau = min(dt, left)
        ux, uy = x[3] / speed, x[4] / speed
        x[0] -= ux * a * tau * (dt - 0.5 * tau)  # F moved it on at the frame's start velocity
        x[1] -= uy * a * tau * (dt - 0.5 * tau)
        x[3] -= ux * a * tau
        x[4] -= uy * a * tau
        s.slide_s = t + dt if tau == dt else None

    def _time_off_table(self, s: FilterState) -> float:
        """Seconds since the centre, moving at its velocity, crossed the table top's edge (at most a frame)."""
        c, x = self.config, s.x
        t = 0.0
        for i, (lo, hi) in ((0, c.table_x_range_m), (1, c.table_y_range_m)):
            over = x[i] - hi if x[i] > hi else lo - x[i]
            if over > 0 and abs(x[i + 3]) > 0:
                t = max(t, over / abs(x[i + 3]))
        return min(t, 1.0 / c.fps)

    def set_air(self, s: FilterState, vz_sigma: float, z_sigma: float = 0.0) -> None:
        """The ball leaves the table: regime ``air``, its height and vertical speed at least this
        uncertain (metres, m/s), the radius a state."""
        s.regime = "air"
        s.moved = True
        s.slide_s = None
        s.P[5, 5] = max(s.P[5, 5], vz_sigma**2)
        s.P[2, 2] = max(s.P[2, 2], z_sigma**2)
        self.open_radius(s, np.array([0.0, 0.0, 1.0]))  # its height was the table top's plus R

    def open_radius(self, s: FilterState, dxyz_dR: np.ndarray) -> None:
        """The radius joins the state (off the table) with its variance
        (:meth:`~vision.tracking.radius.BallRadius.flight_variance`) and the position's
        dependence on it ``dxyz_dR`` ``(3,)`` (a ball on the table: its height; one placed from
        its ``(u, v, r)``: along the viewing ray)."""
        s2 = self.radius.flight_variance()
        s.radius_open = True
        x, P = s.x, s.P
        x[6] = self.radius.value
        P[6, :] = P[:, 6] = 0.0
        P[:3, :3] += s2 * np.outer(dxyz_dR, dxyz_dR)
        P[:3, 6] = P[6, :3] = s2 * dxyz_dR
        P[6, 6] = s2

    def clamp_to_table(self, s: FilterState) -> None:
        """On the table top, the radius out of the state (the table's estimate sets it)."""
        s.radius_open = False
        s.x[6] = self.radius.value
        s.P[6, :] = s.P[:, 6] = 0.0
        self.hold_height(s, self.scene.table_z(self.radius.value))

    def hold_height(self, s: FilterState, z: float) -> None:
        """The centre at height ``z`` with no vertical speed, both known (on the table, on the floor)."""
        s.x[2], s.x[5] = z, 0.0
        P = s.P
        P[2, :] = P[:, 2] = P[5, :] = P[:, 5] = 0.0
        P[2, 2] = P[5, 5] = _Z_TINY

    def hold_still(self, s: FilterState) -> None:
        """A zero-velocity update of the horizontal velocity (std ``rest_hold_sigma_mps``): a
        ball not yet struck, or a resting ball that only a sliver shows (the arm over it),
        stays where it is; without it the prediction would carry it on at whatever speed the
        last frames left (val2_s104 episodes 5, 55, 159: 4-6 mm/s, 15-23 mm off after 4 s
        under the arm)."""
        P, s2 = s.P, self.config.rest_hold_sigma_mps**2
        S = P[3:5, 3:5] + s2 * np.eye(2)
        K = P[:, 3:5] @ inv_small(S)
        s.x = s.x - K @ s.x[3:5]
        P = P - K @ P[3:5, :]
        s.P = 0.5 * (P + P.T)
        self.clamp_to_table(s)

    def fly_out(self, x: np.ndarray) -> np.ndarray:
        """A copy of the state ``x`` flown ballistically until it reaches the table top (over the
        table) or the rim plane."""
        dt, x = 1.0 / self.config.fps, x.copy()
        scene, R = self.scene, self.radius.value
        for _ in range(int(3 * self.config.fps)):
            if scene.in_bucket(x, R, entering=True) or (x[2] <= scene.table_z(R) and scene.over_table(x[:2])):
                break
            if x[2] < self.config.bucket_rim_z:
                break
            x[:3] += dt * x[3:6] + 0.5 * dt * dt * self.g
            x[3:6] += dt * self.g
        return x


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
