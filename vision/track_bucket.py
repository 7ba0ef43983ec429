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
        dx, dy, z = float(xyz[0]) - self.centre_xy[0], float(xyz[1]) - self.centre_xy[1], float(xyz[2])
        a, b, R = self.inner_half_m, self.inner_half_m + self.wall_m, radius_m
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
        if d >= R:
            return None
        return R - d, np.array(n)


def bounce(velocity: np.ndarray, normal: np.ndarray, restitution: float, friction: float) -> np.ndarray:
    """The velocity ``(3,)`` after an impact on a surface of outward unit ``normal`` ``(3,)``.

    A velocity leaving the surface is kept. Otherwise its normal part is reversed and scaled
    by ``restitution``; its tangential part loses ``friction`` times the normal impulse
    (``(1 + e) |v_n|``), at most 2/7 of itself.
    """
    vn = float(velocity @ normal)
    if vn >= 0:
        return velocity.copy()
    vt = velocity - vn * normal
    st = math.sqrt(float(vt @ vt))
    keep = max(st - friction * (1 + restitution) * -vn, 5.0 / 7.0 * st) / st if st > 0 else 0.0
    return keep * vt - restitution * vn * normal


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
    p, v, h, touched = xyz.astype(float), velocity.astype(float), dt / substeps, False
    for _ in range(substeps):
        p = p + h * v + 0.5 * h * h * gravity
        v = v + h * gravity
        hit = walls.contact(p, radius_m)
        if hit is not None:
            depth, normal = hit
            p = p + depth * normal
            v = bounce(v, normal, restitution, friction)
            touched = True
    return p, v, touched


def _box_distance(p: tuple[float, float, float],
                  box: tuple[tuple[float, float], ...]) -> tuple[float, tuple[float, float, float]]:
    """Signed distance from ``p`` to an axis-aligned box (negative inside) and the outward unit
    normal at its nearest point (inside: of the nearest face)."""
    q = [min(max(c, lo), hi) for c, (lo, hi) in zip(p, box, strict=True)]
    d = [c - qc for c, qc in zip(p, q, strict=True)]
    dist = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if dist > 0:
        return dist, (d[0] / dist, d[1] / dist, d[2] / dist)
    faces = [(c - lo, i, -1.0) for i, (c, (lo, _)) in enumerate(zip(p, box, strict=True))]
    faces += [(hi - c, i, 1.0) for i, (c, (_, hi)) in enumerate(zip(p, box, strict=True))]
    depth, axis, sign = min(faces)
    n = [0.0, 0.0, 0.0]
    n[axis] = sign
    return -depth, (n[0], n[1], n[2])
