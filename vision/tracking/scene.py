"""The scene as the tracker sees it: the table top, the plausible region and the bucket.

:class:`SceneGeometry` answers where a ball centre is (over the table, in the scene's
region, inside the bucket or on its rim) for a ball of the radius given; the bucket's centre
may be found only after the episode starts (:meth:`SceneGeometry.set_bucket_centre`).
"""

from __future__ import annotations

import numpy as np

from vision.tracking.bucket import BucketWalls
from vision.tracking.types import TrackerConfig

__all__ = ["SceneGeometry"]


class SceneGeometry:
    """The table and the bucket of :class:`~vision.tracking.types.TrackerConfig`, world metres.

    Args:
        config: the table's and the bucket's geometry, the region's extents.
        bucket_centre_xy: the bucket's centre, world metres.

    Attributes:
        bucket_xy: the bucket's centre.
        walls: its walls (:class:`~vision.tracking.bucket.BucketWalls`).
    """

    def __init__(self, config: TrackerConfig, bucket_centre_xy: tuple[float, float]) -> None:
        self.config = config
        self.set_bucket_centre(bucket_centre_xy)

    def set_bucket_centre(self, bucket_centre_xy: tuple[float, float]) -> None:
        """Move the bucket to ``bucket_centre_xy``, world metres."""
        c = self.config
        self.bucket_xy = (float(bucket_centre_xy[0]), float(bucket_centre_xy[1]))
        self.walls = BucketWalls(self.bucket_xy, c.bucket_inner_half_extent_m, c.bucket_wall_thickness_m,
                                 c.bucket_rim_z, c.bucket_floor_z - c.bucket_wall_thickness_m)

    def table_z(self, radius_m: float) -> float:
        """Height of the centre of a ball of radius ``radius_m`` on the table top, metres."""
        return self.config.table_top_z + radius_m

    def in_region(self, xyz: np.ndarray) -> bool:
        """Whether a centre ``(3,)`` is in the scene's plausible region."""
        c = self.config
        return bool(c.region_x_range_m[0] <= xyz[0] <= c.region_x_range_m[1]
                    and c.table_y_range_m[0] - c.region_margin_m <= xyz[1] <= c.table_y_range_m[1] + c.region_margin_m
                    and xyz[2] >= c.region_z_min - c.height_margin_m)

    def over_table(self, xy: np.ndarray, margin: float = 0.0) -> bool:
        """Whether ``xy`` ``(2,)`` is over the table top grown by ``margin`` metres."""
        c = self.config
        return bool(c.table_x_range_m[0] - margin <= xy[0] <= c.table_x_range_m[1] + margin
                    and c.table_y_range_m[0] - margin <= xy[1] <= c.table_y_range_m[1] + margin)

    def in_bucket(self, x: np.ndarray, radius_m: float, entering: bool = False) -> bool:
        """Whether a state ``x`` (its centre, and with ``entering`` its ``vz`` at index 5) is
        inside the bucket's inner box, below the rim; ``entering``: having just crossed the
        rim plane (within one frame's fall), not coming in from under it."""
        c, half = self.config, self.config.bucket_inner_half_extent_m
        low = c.bucket_rim_z - abs(x[5]) / c.fps - 0.01 if entering else c.bucket_floor_z - 0.01
        if entering:  # a centre within a radius of the wall hits the rim instead
            half -= radius_m - c.rim_margin_m
        bx, by = self.bucket_xy
        return bool(abs(x[0] - bx) <= half and abs(x[1] - by) <= half and low < x[2] < c.bucket_rim_z)

    def on_rim(self, x: np.ndarray, radius_m: float) -> bool:
        """Whether a centre is above the rim plane and over the wall's inner edge (closer to it
        than a ball that enters, :meth:`in_bucket`): the ball is on the rim, and may roll
        off it either way (val2_s104 episode 171, true masks: flown onto the far wall's top
        and in below its plane, it rode the wall and fell outside, judged in the bucket)."""
        c = self.config
        half = c.bucket_inner_half_extent_m
        bx, by = self.bucket_xy
        edge = half - max(abs(x[0] - bx), abs(x[1] - by))
        return bool(x[2] > c.bucket_rim_z and edge < radius_m - c.rim_margin_m)

    def keep_inside(self, x: np.ndarray, radius_m: float) -> None:
        """A ball in the bucket stays in its inner box: ``x`` (a state) moved in place, its
        speed into a wall stopped."""
        lim = self.config.bucket_inner_half_extent_m - radius_m
        for i, centre in enumerate(self.bucket_xy):
            if x[i] > centre + lim:
                x[i], x[i + 3] = centre + lim, min(x[i + 3], 0.0)
            elif x[i] < centre - lim:
                x[i], x[i + 3] = centre - lim, max(x[i + 3], 0.0)
