"""The ball against the bucket's walls and rim: where it touches them and how it bounces.

The bucket is an open box: four walls ``wall_m`` thick from ``bottom_z`` up to the rim at
``rim_z``, their inner faces ``inner_half_m`` from its centre. A ball of radius ``R`` touches
a wall when its centre is within ``R`` of it; over the wall's top that is ``R`` above the rim,
at the rim's edges the rounded corner of the wall grown by ``R``. Many rendered strikes
touch the rim or a wall's upper part (val_s103: 17 of 40 episodes, the ball's velocity
jumping there), and then fly on, roll along the rim, or drop in; without the walls a tracker
flies the ball through them (and a partly seen ball at the image's border, whose radius is
not measured, falls through the rim into the bucket).

Near the walls a frame's flight is taken in sub-steps (at 1.5 m/s and 8 sub-steps, 3 mm
each), so a contact is found about where it happens and not a frame later past the rim's
edge (which would bounce the ball the wrong way). At a contact the centre is moved out to
touch the wall and bounced as Bullet does at low speed: the normal speed reversed times the
restitution, the tangential speed cut by the friction's impulse, but not below 5/7 of it
(where a sphere rolls).

Plain Python on one point (the tracker calls it every frame near the bucket).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BucketWalls", "bounce", "fly"]


@dataclass(frozen=True)
class BucketWalls:
    """The walls of a bucket, world metres.

    Attributes:
        centre_xy: the bucket's centre.
        inner_half_m: half its inner width (the walls' inner faces).
        wall_m: the walls' thickness.
        rim_z: the rim's height (the walls' top).
        bottom_z: the walls' bottom.
    """

    centre_xy: tuple[float, float]
    inner_half_m: float
    wall_m: float
    rim_z: float
    bottom_z: float

    def near(self, xyz: np.ndarray, reach_m: float) -> bool:
        """Whether a centre at ``xyz`` ``(3,)`` is within ``reach_m`` (per axis) of the walls."""
        dx, dy, z = abs(float(xyz[0]) - self.centre_xy[0]), abs(float(xyz[1]) - self.centre_xy[1]), float(xyz[2])
        a, b = self.inner_half_m, self.inner_half_m + self.wall_m
        return (self.bottom_z - reach_m <= z <= self.rim_z + reach_m and max(dx, dy) <= b + reach_m
                and max(dx, dy) >= a - reach_m)

    def contact(self, xyz: np.ndarray, radius_m: float) -> tuple[float, np.ndarray] | None:
        """Where a ball centred at ``xyz`` ``(3,)`` overlaps a wall: its depth (metres) and the
        outward unit normal ``(3,)`` at the nearest point of the walls; None if it does not."""
        hit = self._contact(float(xyz[0]), float(xyz[1]), float(xyz[2]), radius_m)
        return None if hit is None else (hit[0], np.array(hit[1]))

    def _contact(self, x: float, y: float, z: float,
                 R: float) -> tuple[float, tuple[float, float, float]] | None:
        dx, dy = x - self.centre_xy[0], y - self.centre_xy[1]
        a, b = self.inner_half_m, self.inner_half_m + self.wall_m
        if (z > self.rim_z + R or z < self.bottom_z - R or max(abs(dx), abs(dy)) > b + R
                or max(abs(dx), abs(dy)) < a - R):
            return None
        best: tuple[float, tuple[float, float, float]] | None = None
        for lo_x, hi_x, lo_y, hi_y in ((a, b, -b, b), (-b, -a, -b, b), (-b, b, a, b), (-b, b, -b, -a)):
            box = ((lo_x, hi_x), (lo_y, hi_y), (self.bottom_z, self.rim_z))
            d, n = _box_distance((dx, dy, z), box)
            if best is None or d < best[0]:
                best = d, n
        assert best is not None
        d, n = best
        return None if d >= R else (R - d, n)


def bounce(velocity: np.ndarray, normal: np.ndarray, restitution: float, friction: float) -> np.ndarray:
    """The velocity ``(3,)`` after an impact on a surface of outward unit ``normal`` ``(3,)``.

    A velocity leaving the surface is kept. Otherwise its normal part is reversed and scaled
    by ``restitution``; its tangential part loses ``friction`` times the normal impulse
    (``(1 + e) |v_n|``), at most 2/7 of itself.
    """
    v = _bounce(tuple(float(a) for a in velocity), tuple(float(a) for a in normal),  # type: ignore[arg-type]
                restitution, friction)
    return np.array(v)


def fly(xyz: np.ndarray, velocity: np.ndarray, gravity: np.ndarray, dt: float, radius_m: float,
        walls: BucketWalls, restitution: float, friction: float, substeps: int = 8
        ) -> tuple[np.ndarray, np.ndarray, bool]:
    """One ballistic step of ``dt`` seconds in ``substeps`` sub-steps, bouncing off the walls.

    Args:
        xyz, velocity: ``(3,)`` the centre (metres) and velocity (m/s) at the start.
        gravity: ``(3,)`` m/s^2.
        radius_m: the ball's radius.
        walls: the bucket's.
        restitution, friction: of the ball on the walls (:func:`bounce`).

    Returns:
        The centre and velocity at the end, and whether it touched a wall.
    """
    (x, y, z), (vx, vy, vz) = (float(a) for a in xyz), (float(a) for a in velocity)
    gx, gy, gz = (float(a) for a in gravity)
    h, touched = dt / substeps, False
    for _ in range(substeps):
        x, y, z = x + h * (vx + 0.5 * h * gx), y + h * (vy + 0.5 * h * gy), z + h * (vz + 0.5 * h * gz)
        vx, vy, vz = vx + h * gx, vy + h * gy, vz + h * gz
        hit = walls._contact(x, y, z, radius_m)
        if hit is not None:
            depth, n = hit
            x, y, z = x + depth * n[0], y + depth * n[1], z + depth * n[2]
            vx, vy, vz = _bounce((vx, vy, vz), n, restitution, friction)
            touched = True
    return np.array([x, y, z]), np.array([vx, vy, vz]), touched


def _bounce(v: tuple[float, float, float], n: tuple[float, float, float], restitution: float,
            friction: float) -> tuple[float, float, float]:
    vn = v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
    if vn >= 0:
        return v
    vt = (v[0] - vn * n[0], v[1] - vn * n[1], v[2] - vn * n[2])
    st = math.sqrt(vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2])
    keep = max(st - friction * (1 + restitution) * -vn, 5.0 / 7.0 * st) / st if st > 0 else 0.0
    e = -restitution * vn
    return keep * vt[0] + e * n[0], keep * vt[1] + e * n[1], keep * vt[2] + e * n[2]


def _box_distance(p: tuple[float, float, float],
                  box: tuple[tuple[float, float], ...]) -> tuple[float, tuple[float, float, float]]:
    """Signed distance from ``p`` to an axis-aligned box (negative inside) and the outward unit
    normal at its nearest point (inside: of the nearest face)."""
    (x, y, z), ((x0, x1), (y0, y1), (z0, z1)) = p, box
    dx = x - x0 if x < x0 else (x - x1 if x > x1 else 0.0)
    dy = y - y0 if y < y0 else (y - y1 if y > y1 else 0.0)
    dz = z - z0 if z < z0 else (z - z1 if z > z1 else 0.0)
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist > 0:
        return dist, (dx / dist, dy / dist, dz / dist)
    depth, n = min((x - x0, (-1.0, 0.0, 0.0)), (x1 - x, (1.0, 0.0, 0.0)), (y - y0, (0.0, -1.0, 0.0)),
                   (y1 - y, (0.0, 1.0, 0.0)), (z - z0, (0.0, 0.0, -1.0)), (z1 - z, (0.0, 0.0, 1.0)))
    return -depth, n
