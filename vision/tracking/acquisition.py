"""Which detections may start or restart a track, and how :class:`vision.tracking.tracker.BallTracker`
(re)initialises from them.

Plausibility: a detection must be finite; its radius inside what the radius range and the
scene's depth range allow; its 3-D point inside the scene's region and not under the table
top; before lock, it must have enough probability mass and not be partial. A track starts
from ``confirm_frames`` consecutive mutually consistent detections (so one noise frame never
yields a ball), and restarts from ``maneuver_frames`` plausible detections that keep failing
the gate (the bat struck the ball); the filter is then replayed through them.

:class:`TrackInit` is a mixin of :class:`~vision.tracking.tracker.BallTracker`: it reads and resets
the filter's state (``_x``, ``_P``, ``_regime``, ...) and replays detections through the
tracker's ``_predict`` and ``_try_update``; it holds no state of its own but the pending
detections.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vision.tracking.types import BallObservation

__all__ = ["TrackInit"]


@dataclass
class Pending:
    """A plausible detection not (yet) in the track: frame index, ``(u, v, r)``, 3-D guess."""

    frame: int
    uvr: np.ndarray
    xyz: np.ndarray


class TrackInit:
    """Plausibility checks, pending detections and (re)initialisation (a mixin of
    :class:`~vision.tracking.tracker.BallTracker`; see the module docstring)."""

    def _radius_bounds(self) -> tuple[float, float]:
        """Smallest and largest plausible apparent radius over the scene's region, pixels."""
        c, view = self.config, self.view
        xs = np.linspace(*c.region_x_range_m, 7)
        ys = np.linspace(*c.table_y_range_m, 7)
        zs = np.linspace(c.region_z_min, c.table_top_z + c.max_height_m, 5)
        grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
        lo = view.measure(grid, c.radius_range_m[0])[:, 2]
        hi = view.measure(grid, c.radius_range_m[1])[:, 2]
        return float(np.nanmin(lo)) * (1 - c.radius_margin), float(np.nanmax(hi)) * (1 + c.radius_margin)


    def _plausible(self, z: np.ndarray, obs: BallObservation, tracking: bool) -> bool:
        c, view = self.config, self.view
        w, h = self._size
        r_lo, r_hi = self._r_bounds
        if w and not (-r_hi <= z[0] <= w - 1 + r_hi and -r_hi <= z[1] <= h - 1 + r_hi):
            return False
        if np.isnan(z[2]):
            if not tracking:
                return False  # a track never starts from a partial ball
            xyz = view.on_plane(z[:2], self._table_z(), self._radius)
        else:
            if not r_lo <= z[2] <= r_hi:
                return False
            xyz = view.from_uvr(z, self._radius)
            if not tracking and obs.mass_px is not None:
                r_table = view.measure_one(view.on_plane(z[:2], self._table_z(), self._radius), self._radius)[2]
                if obs.mass_px < c.min_mass_fraction * np.pi * r_table**2:
                    return False
        x0, x1 = c.region_x_range_m
        y0, y1 = c.table_y_range_m
        if not (x0 <= xyz[0] <= x1 and y0 - c.region_margin_m <= xyz[1] <= y1 + c.region_margin_m):
            return False
        if not np.isnan(z[2]):
            if not c.region_z_min - c.height_margin_m <= xyz[2] <= c.table_top_z + c.max_height_m + c.height_margin_m:
                return False
            margin = c.height_margin_m
            if not (self._moved or self._radius_fixed):
                # height from the prior radius: +-8 % of the depth for the radius range, and the
                # detector's bias on the table on top (val_s103 episode 29, val2_s104 episode 75:
                # resting balls seen 14-16 % small were under the table, never tracked)
                lo, hi = self._apparent_range()
                margin += self.view.fx * self._radius / z[2] * (hi - lo) / (2 * self._radius)
            if self._over_table(xyz[:2], -c.region_margin_m) and xyz[2] < self._table_z() - margin:
                return False  # under the table top
        return True

    def _add_pending(self, z: np.ndarray) -> None:
        c = self.config
        view = self.view
        xyz = view.on_plane(z[:2], self._table_z(), self._radius) if np.isnan(z[2]) else view.from_uvr(z, self._radius)
        self._pending = [p for p in self._pending if self._frame - p.frame <= c.pending_window_frames]
        self._pending.append(Pending(self._frame, z, xyz))

    def _pending_consistent(self) -> bool:
        """Whether the newest whole (not partial) pending detections are enough, and step by
        plausible speeds (a partial one in between is skipped, not a reason to wait)."""
        c = self.config
        need = c.maneuver_frames if (self._regime != "none" and not self._lost) else c.confirm_frames
        whole = [p for p in self._pending if not np.isnan(p.uvr[2])]
        if len(whole) < need:
            return False
        recent = whole[-need:]
        for a, b in zip(recent[:-1], recent[1:], strict=True):
            step = np.linalg.norm((b.xyz - a.xyz)[:2])
            if step > c.max_speed_mps * (b.frame - a.frame) / c.fps + c.init_step_margin_m:
                self._pending = self._pending[-1:]
                return False
        self._pending = recent
        return True

    def _initialise_from_pending(self) -> None:
        """Restart the filter from the pending detections (replayed through the EKF)."""
        c, pend = self.config, self._pending
        table_like = all(self._over_table(p.xyz[:2]) for p in pend) and self._on_plane_test(pend)
        first = pend[0]
        if self._regime != "none":
            self._moved = True
        if table_like:
            x0 = self.view.on_plane(first.uvr[:2], self._table_z(), self._radius)
            self._regime = "table"
        else:
            x0 = first.xyz
            self._regime = "bucket" if self._in_bucket(x0) else "air"  # counted in update()
            self._moved = True
        self._landed = False
        self._slide_s = None
        pos_sigma = c.init_position_sigma_m
        self._x = np.concatenate([x0, np.zeros(3), [self._radius]])
        self._P = np.diag([pos_sigma**2] * 2 + [max(pos_sigma, self._height_sigma(first.uvr)) ** 2]
                          + [c.init_speed_sigma_mps**2] * 3 + [0.0])
        if table_like:
            self._clamp_to_table()
        elif self._moved:  # placed from its (u, v, r): along the ray as far as R is off
            self._open_radius((x0 - self.view.origin_world) / self._radius)
        self._height_nis.clear()
        self._regime_transitions()
        last = first.frame
        for p in pend[1:]:
            self._predict(p.frame - last)
            last = p.frame
            misses, self._misses = self._misses, 0
            self._try_update(p.uvr)
            self._misses = misses
        self._predict(self._frame - last)
        self._pending.clear()

    def _on_plane_test(self, pend: list[Pending]) -> bool:
        """Whether the pending detections' radii agree with a ball on the table.

        Before the radius is known: some radius in the range puts them there; after: their
        heights from the radius are within the test's sigmas of the plane.
        """
        c, k = self.config, np.sqrt(len(pend))
        sig = c.height_threshold_sigma
        if not (self._moved or self._radius_fixed):
            radii = np.mean([self._plane_radius(p.uvr) for p in pend])
            s_R = self._radius * c.sigma_r_px / np.mean([p.uvr[2] for p in pend]) / k
            lo, hi = self._apparent_range()
            return bool(lo - sig * s_R <= radii <= hi + sig * s_R)
        zs = np.mean([p.xyz[2] for p in pend])
        s_z = np.mean([self._height_sigma(p.uvr) for p in pend]) / k
        return bool(abs(zs - self._table_z()) < sig * s_z)

    def _height_sigma(self, uvr: np.ndarray) -> float:
        """Standard deviation of a height from one frame's radius, metres."""
        depth = self.view.fx * self._radius / uvr[2]
        return depth * self.config.sigma_r_px / uvr[2]
