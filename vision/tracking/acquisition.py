"""Which detections may start or restart a track, and how :class:`vision.tracking.tracker.BallTracker`
(re)initialises from them.

Plausibility: a detection must be finite; its radius inside what the radius range and the
scene's depth range allow; its 3-D point inside the scene's region and not under the table
top; before lock, it must have enough probability mass and not be partial. A track starts
from ``confirm_frames`` consecutive mutually consistent detections (so one noise frame never
yields a ball), and restarts from ``maneuver_frames`` plausible detections that keep failing
the gate (the bat struck the ball); the filter is then replayed through them. A first track on
the table starts at rest, or, with ``TrackerConfig.rolling_start``, at the pending detections'
velocity when they step faster than the rest speed (a ball that already rolls).

:class:`Acquisition` is a part of :class:`~vision.tracking.tracker.BallTracker`: it owns the
pending detections and says where a track starts (:class:`TrackStart`); the tracker sets its
filter there and replays the detections through it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vision.tracking.projection import SphereView
from vision.tracking.radius import BallRadius
from vision.tracking.scene import SceneGeometry
from vision.tracking.state import FilterState, Regime
from vision.tracking.types import BallObservation, TrackerConfig

__all__ = ["Acquisition", "Pending", "TrackStart"]


@dataclass
class Pending:
    """A plausible detection not (yet) in the track: frame index, ``(u, v, r)``, 3-D guess."""

    frame: int
    uvr: np.ndarray
    xyz: np.ndarray


@dataclass(frozen=True)
class TrackStart:
    """Where a new track starts, from the pending detections (:meth:`Acquisition.start`).

    Attributes:
        xyz: ``(3,)`` the first detection's centre, world metres.
        regime: ``"table"``, ``"air"`` or ``"bucket"``.
        table_like: the detections agree with a ball on the table (then ``xyz`` is on it).
        moved: the ball is taken as moving (a restart, or a track that starts off the table).
        P: ``(7, 7)`` the initial covariance.
        pending: the detections, oldest first; the filter is replayed through all but the first.
        velocity_xyz: ``(3,)`` the starting velocity, m/s (zero but for a rolling start).
    """

    xyz: np.ndarray
    regime: Regime
    table_like: bool
    moved: bool
    P: np.ndarray
    pending: tuple[Pending, ...]
    velocity_xyz: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Acquisition:
    """Plausibility checks, pending detections and where a track (re)starts (a part of
    :class:`~vision.tracking.tracker.BallTracker`; see the module docstring).

    Args:
        config: the region, the gates' and the confirmation's numbers.
        view: the episode's sphere model.
        size: the image's ``(width, height)``, pixels (0: unknown).
        scene: the table and the bucket.
        radius: the ball's radius in use.

    Attributes:
        pending: plausible detections not in the track, oldest first.
        radius_bounds_px: smallest and largest plausible apparent radius over the region, pixels.
    """

    def __init__(self, config: TrackerConfig, view: SphereView, size: tuple[int, int], scene: SceneGeometry,
                 radius: BallRadius) -> None:
        self.config, self.view, self.size, self.scene, self.radius = config, view, size, scene, radius
        self.pending: list[Pending] = []
        self.radius_bounds_px = self._radius_bounds()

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

    def plausible(self, z: np.ndarray, obs: BallObservation, tracking: bool, moved: bool) -> bool:
        """Whether a measurement ``z`` ``(u, v, r)`` (``r`` NaN: partial) may be the ball
        (``tracking``: a track is live; ``moved``: the ball has been struck)."""
        c, view, scene, R = self.config, self.view, self.scene, self.radius.value
        w, h = self.size
        r_lo, r_hi = self.radius_bounds_px
        if w and not (-r_hi <= z[0] <= w - 1 + r_hi and -r_hi <= z[1] <= h - 1 + r_hi):
            return False
        if np.isnan(z[2]):
            if not tracking:
                return False  # a track never starts from a partial ball
            xyz = view.on_plane(z[:2], scene.table_z(R), R)
        else:
            if not r_lo <= z[2] <= r_hi:
                return False
            xyz = view.from_uvr(z, R)
            if not tracking and obs.mass_px is not None:
                r_table = view.measure_one(view.on_plane(z[:2], scene.table_z(R), R), R)[2]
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
            if not (moved or self.radius.fixed):
                # height from the prior radius: +-8 % of the depth for the radius range, and the
                # detector's bias on the table on top (val_s103 episode 29, val2_s104 episode 75:
                # resting balls seen 14-16 % small were under the table, never tracked)
                lo, hi = self.radius.apparent_range()
                margin += self.view.fx * R / z[2] * (hi - lo) / (2 * R)
            if scene.over_table(xyz[:2], -c.region_margin_m) and xyz[2] < scene.table_z(R) - margin:
                return False  # under the table top
        return True

    def add(self, z: np.ndarray, frame: int) -> None:
        """A plausible detection ``z`` of frame ``frame`` not in the track: pending (those older
        than ``pending_window_frames`` dropped)."""
        c, view, R = self.config, self.view, self.radius.value
        xyz = view.on_plane(z[:2], self.scene.table_z(R), R) if np.isnan(z[2]) else view.from_uvr(z, R)
        self.pending = [p for p in self.pending if frame - p.frame <= c.pending_window_frames]
        self.pending.append(Pending(frame, z, xyz))

    def consistent(self, tracking: bool) -> bool:
        """Whether the newest whole (not partial) pending detections are enough (to start a
        track, or with ``tracking`` to restart it), and step by plausible speeds (a partial one
        in between is skipped, not a reason to wait)."""
        c = self.config
        need = c.maneuver_frames if tracking else c.confirm_frames
        whole = [p for p in self.pending if not np.isnan(p.uvr[2])]
        if len(whole) < need:
            return False
        recent = whole[-need:]
        for a, b in zip(recent[:-1], recent[1:], strict=True):
            step = np.linalg.norm((b.xyz - a.xyz)[:2])
            if step > c.max_speed_mps * (b.frame - a.frame) / c.fps + c.init_step_margin_m:
                self.pending = self.pending[-1:]
                return False
        self.pending = recent
        return True

    def clear(self) -> None:
        """No detection pending."""
        self.pending.clear()

    def start(self, s: FilterState) -> TrackStart:
        """Where a track starts from the pending detections, for a filter now in ``s`` (its
        regime and whether the ball has moved); the filter itself is left as it is."""
        c, pend, scene, R = self.config, self.pending, self.scene, self.radius.value
        table_like = all(scene.over_table(p.xyz[:2]) for p in pend) and self._on_plane_test(pend, s.moved)
        first = pend[0]
        moved = s.moved or s.regime != "none"
        regime: Regime
        if table_like:
            x0 = self.view.on_plane(first.uvr[:2], scene.table_z(R), R)
            regime = "table"
        else:
            x0 = first.xyz
            regime = "bucket" if scene.in_bucket(x0, R) else "air"  # counted in update()
            moved = True
        velocity = np.zeros(3)
        if table_like and s.regime == "none" and c.rolling_start:  # a first track: is the ball rolling?
            last = self.view.on_plane(pend[-1].uvr[:2], scene.table_z(R), R)
            velocity[:2] = (last - x0)[:2] * c.fps / max(pend[-1].frame - first.frame, 1)
            if float(np.hypot(*velocity[:2])) > c.rest_speed_mps:
                moved = True
            else:
                velocity[:] = 0.0
        pos_sigma = c.init_position_sigma_m
        P = np.diag([pos_sigma**2] * 2 + [max(pos_sigma, self._height_sigma(first.uvr)) ** 2]
                    + [c.init_speed_sigma_mps**2] * 3 + [0.0])
        return TrackStart(x0, regime, table_like, moved, P, tuple(pend), velocity)

    def _on_plane_test(self, pend: list[Pending], moved: bool) -> bool:
        """Whether the pending detections' radii agree with a ball on the table.

        Before the radius is known: some radius in the range puts them there; after: their
        heights from the radius are within the test's sigmas of the plane.
        """
        c, k = self.config, np.sqrt(len(pend))
        sig = c.height_threshold_sigma
        if not (moved or self.radius.fixed):
            radii = np.mean([self.radius.plane_radius(p.uvr) for p in pend])
            s_R = self.radius.value * c.sigma_r_px / np.mean([p.uvr[2] for p in pend]) / k
            lo, hi = self.radius.apparent_range()
            return bool(lo - sig * s_R <= radii <= hi + sig * s_R)
        zs = np.mean([p.xyz[2] for p in pend])
        s_z = np.mean([self._height_sigma(p.uvr) for p in pend]) / k
        return bool(abs(zs - self.scene.table_z(self.radius.value)) < sig * s_z)

    def _height_sigma(self, uvr: np.ndarray) -> float:
        """Standard deviation of a height from one frame's radius, metres."""
        depth = self.view.fx * self.radius.value / uvr[2]
        return depth * self.config.sigma_r_px / uvr[2]
