"""A sphere through a pinhole camera: its silhouette's centre and radius, and their inverses.

A sphere of radius ``R`` centred at ``(x, y, z)`` in the camera frame (OpenCV: z forward)
projects to an ellipse (the cone of rays tangent to it cut by the image plane). In
normalised image coordinates, with ``d = |(x, y, z)|``:

* its centre is ``(x, y) * z / (z^2 - R^2)``: a factor ``1 / (1 - R^2 / z^2)`` farther out
  than the centre's projection ``(x, y) / z`` (the offset :func:`vision.ball_fit.sphere_centre_uv`
  undoes, here in closed form);
* its semi-axes are ``a = R sqrt(d^2 - R^2) / (z^2 - R^2)`` (radial) and
  ``b = R / sqrt(z^2 - R^2)`` (tangential); equal on the optical axis.

The measured radius is modelled as the equal-area radius ``f sqrt(a b)`` (what a disc
fit to the silhouette, or its area, measures). At the aim level's frame corners
(``a / b`` up to 1.09) the difference from ``f R / depth`` is up to 0.2 px, 4 % of a
5.3 px ball, about 40 mm of height: too much to neglect.

Everything here is plain numpy on one point (the tracker calls it every frame).
"""

from __future__ import annotations

import math

import numpy as np

from kinematics.camera import PinholeCamera

__all__ = ["SphereView"]


class SphereView:
    """The silhouette model of a ball for one camera (matrices cached).

    Args:
        camera: the calibrated camera (``K`` with square pixels; ``fx`` is used for
            the radius, ``fx`` and ``fy`` for the centre).
    """

    def __init__(self, camera: PinholeCamera) -> None:
        self.camera = camera
        K = camera.K
        self.fx, self.fy, self.cx, self.cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
        self.R_cam_world = np.array(camera.T_cam_world[:3, :3])
        self.t_cam_world = np.array(camera.T_cam_world[:3, 3])
        self.origin_world = np.array(camera.position_world)
        self._rows = tuple(tuple(float(a) for a in row) for row in self.R_cam_world)
        self._t = tuple(float(a) for a in self.t_cam_world)

    def to_camera(self, xyz_world: np.ndarray) -> np.ndarray:
        """World point ``(3,)`` or points ``(N, 3)`` -> camera frame, metres."""
        return np.asarray(xyz_world, float) @ self.R_cam_world.T + self.t_cam_world

    def measure(self, xyz_world: np.ndarray, radius_m: float) -> np.ndarray:
        """Silhouette ``(u, v, r)`` (centre pixels, equal-area radius pixels) of the ball.

        Args:
            xyz_world: ``(3,)`` or ``(N, 3)`` ball centre(s), world metres.
            radius_m: ball radius, metres.

        Returns:
            ``(3,)`` or ``(N, 3)`` float64; NaN for a centre within ``R`` of the image plane.
        """
        p = self.to_camera(xyz_world)
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            q = z * z - radius_m * radius_m
            q = np.where(q > 0, q, np.nan)
            g = z / q
            d2 = x * x + y * y + z * z - radius_m * radius_m
            r = self.fx * radius_m * d2**0.25 * q**-0.75
        return np.stack([self.fx * x * g + self.cx, self.fy * y * g + self.cy, r], -1)

    def _cam(self, xyz_world: np.ndarray) -> tuple[float, float, float]:
        """One world point -> camera frame, as three floats (the scalar fast path)."""
        (a, b, c), (d, e, f), (g, h, i) = self._rows
        px, py, pz = float(xyz_world[0]), float(xyz_world[1]), float(xyz_world[2])
        tx, ty, tz = self._t
        return a * px + b * py + c * pz + tx, d * px + e * py + f * pz + ty, g * px + h * py + i * pz + tz

    def _world(self, x: float, y: float, z: float) -> np.ndarray:
        """One camera-frame point -> world ``(3,)``."""
        (a, b, c), (d, e, f), (g, h, i) = self._rows
        tx, ty, tz = self._t
        x, y, z = x - tx, y - ty, z - tz
        return np.array([a * x + d * y + g * z, b * x + e * y + h * z, c * x + f * y + i * z])

    def measure_one(self, xyz_world: np.ndarray, radius_m: float) -> tuple[float, float, float]:
        """:meth:`measure` of one point, as three floats (NaN within ``R`` of the image plane)."""
        x, y, z = self._cam(xyz_world)
        q = z * z - radius_m * radius_m
        if q <= 0:
            return math.nan, math.nan, math.nan
        g = z / q
        r = self.fx * radius_m * (x * x + y * y + q) ** 0.25 * q**-0.75
        return self.fx * x * g + self.cx, self.fy * y * g + self.cy, r

    def measure_jacobian(self, xyz_world: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`measure` of one point ``(3,)`` and its Jacobian ``(3, 3)`` w.r.t. the world point."""
        x, y, z = self._cam(xyz_world)
        R2 = radius_m * radius_m
        q = z * z - R2
        if q <= 0:
            raise ValueError(f"ball centre at depth {z:.3f} m is within its radius of the camera")
        g = z / q
        dg = -(z * z + R2) / (q * q)
        d2 = x * x + y * y + q
        r = self.fx * radius_m * d2**0.25 * q**-0.75
        k = r / (2 * d2)
        J_cam = np.array([
            [self.fx * g, 0.0, self.fx * x * dg],
            [0.0, self.fy * g, self.fy * y * dg],
            [k * x, k * y, k * z - 1.5 * r * z / q],
        ])
        h = np.array([self.fx * x * g + self.cx, self.fy * y * g + self.cy, r])
        return h, J_cam @ self.R_cam_world

    def _ray_cam(self, u: float, v: float, depth: float, radius_m: float) -> tuple[float, float, float]:
        k = 1.0 - radius_m * radius_m / (depth * depth)
        return (u - self.cx) / self.fx * k * depth, (v - self.cy) / self.fy * k * depth, depth

    def ray_world(self, uv_silhouette: np.ndarray, depth_m: float, radius_m: float) -> np.ndarray:
        """The ball centre ``(3,)`` world whose silhouette centre is ``uv`` at camera depth ``depth_m``."""
        return self._world(*self._ray_cam(float(uv_silhouette[0]), float(uv_silhouette[1]), depth_m, radius_m))

    def on_plane(self, uv_silhouette: np.ndarray, z_world: float, radius_m: float) -> np.ndarray:
        """The ball centre ``(3,)`` world on the plane ``z = z_world`` with silhouette centre ``uv``.

        The silhouette offset is undone by fixed-point steps on the depth (it is under 0.1 %
        of the off-axis distance: three steps converge to well under a micrometre).
        """
        (_, _, c), (_, _, f), (_, _, i) = self._rows
        u, v = float(uv_silhouette[0]), float(uv_silhouette[1])
        xn0, yn0 = (u - self.cx) / self.fx, (v - self.cy) / self.fy
        oz = float(self.origin_world[2])
        depth = 1.0
        for _ in range(3):
            k = 1.0 - radius_m * radius_m / (depth * depth)
            dz = c * xn0 * k + f * yn0 * k + i  # world z of the ray direction (camera z = 1)
            depth = (z_world - oz) / dz
        return self._world(*self._ray_cam(u, v, depth, radius_m))

    def from_uvr(self, uvr: np.ndarray, radius_m: float, iterations: int = 2) -> np.ndarray:
        """The ball centre ``(3,)`` world that :meth:`measure` maps to ``uvr`` (depth from the radius).

        Starts from ``depth = f R (1 + m^2)^(1/4) / r`` (``m`` the normalised off-axis distance;
        exact but for ``R^2 / depth^2`` terms), then fixed-point steps ``depth *= r_hat / r``.
        """
        u, v, r = float(uvr[0]), float(uvr[1]), float(uvr[2])
        xn, yn = (u - self.cx) / self.fx, (v - self.cy) / self.fy
        depth = self.fx * radius_m * (1.0 + xn * xn + yn * yn) ** 0.25 / r
        R2 = radius_m * radius_m
        for _ in range(iterations):
            x, y, z = self._ray_cam(u, v, depth, radius_m)
            q = z * z - R2
            depth *= self.fx * radius_m * (x * x + y * y + q) ** 0.25 * q**-0.75 / r
        return self._world(*self._ray_cam(u, v, depth, radius_m))

    def radius_on_plane(self, uvr: np.ndarray, plane_offset_z: float, radius_range: tuple[float, float],
                        iterations: int = 6) -> float:
        """Ball radius ``R`` that puts a ball seen as ``uvr`` on the plane ``z = plane_offset_z + R``.

        The ray-plane intersection and the apparent radius solved jointly (secant steps);
        clipped to ``radius_range`` widened by 50 %.
        """
        lo, hi = radius_range
        lo, hi = lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo)

        def residual(R: float) -> float:
            return self.measure_one(self.on_plane(uvr[:2], plane_offset_z + R, R), R)[2] - float(uvr[2])

        a, b = lo, hi
        fa, fb = residual(a), residual(b)
        for _ in range(iterations):
            if not math.isfinite(fa) or not math.isfinite(fb) or fb == fa:
                break
            c = b - fb * (b - a) / (fb - fa)
            a, fa, b = b, fb, c
            fb = residual(b)
        return float(np.clip(b, lo, hi))
