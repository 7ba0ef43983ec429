"""What the detector hands to its users (the contract between vision and rl).

Kept free of torch so that importing it is cheap; :class:`vision.Detector`
implements :class:`DetectorProtocol`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Detection", "DetectorProtocol", "all_finite"]


def all_finite(values: np.ndarray) -> bool:
    """Whether every element of a short vector (a ``(2,)`` pixel, a ``(3,)`` point) is finite:
    ``np.all(np.isfinite(values))`` without numpy's per-call overhead (a few microseconds,
    several times a frame on the tracker's path)."""
    return all(map(math.isfinite, values))


@dataclass(frozen=True)
class Detection:
    """Ball and bucket found in one top-down frame.

    Attributes:
        ball_uv_px: ``(2,)`` float64 ball centre as (u right, v down), pixels.
        ball_xyz_world: ``(3,)`` float64 ball centre on its plane, metres, world.
        ball_found: whether a ball was found; when False the two fields above
            are NaN, or the last estimate if the caller keeps one.
        bucket_uv_px: ``(2,)`` float64 bucket centre, pixels.
        bucket_xyz_world: ``(3,)`` float64 bucket centre at its rim height, metres, world.
        bucket_found: whether the bucket was found.
        ball_radius_px: apparent ball radius, pixels (NaN when not found).
        ball_partial: the ball was found but much of it is hidden (by the arm, or
            the frame's edge): its position is an estimate to trust less.
        ball_uv_silhouette_px: ``(2,)`` the silhouette's own centre, pixels, before any
            correction for the sphere's off-axis projection (what the tracker measures);
            NaN when not found or not given.
        ball_area_px: the silhouette's area (or probability mass), pixels: the equal-area
            radius is ``sqrt(area / pi)``; NaN when not found or not given.
        obstacles: the obstacle posts found, ``(x, y, radius)`` of each one's top disc,
            metres, world (:mod:`vision.post_fit`), largest first; empty for a network
            without the class, a window, or a frame without posts.
    """

    ball_uv_px: np.ndarray
    ball_xyz_world: np.ndarray
    ball_found: bool
    bucket_uv_px: np.ndarray
    bucket_xyz_world: np.ndarray
    bucket_found: bool
    ball_radius_px: float = float("nan")
    ball_partial: bool = False
    ball_uv_silhouette_px: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    ball_area_px: float = float("nan")
    obstacles: tuple[tuple[float, float, float], ...] = ()


@runtime_checkable
class DetectorProtocol(Protocol):
    """Anything that turns RGB frames into :class:`Detection` s.

    ``K`` (3, 3) and ``T_cam_world`` (4, 4) describe the camera of the frames;
    None means the camera recorded in the detector's checkpoint.
    """

    def detect(
        self, rgb: np.ndarray, K: np.ndarray | None = None, T_cam_world: np.ndarray | None = None
    ) -> Detection:
        """One ``(H, W, 3)`` uint8 frame."""
        ...

    def detect_batch(
        self,
        rgbs: np.ndarray,
        K: np.ndarray | None = None,
        T_cam_world: np.ndarray | None = None,
    ) -> list[Detection]:
        """A batch ``(N, H, W, 3)`` uint8; ``K`` ``(3, 3)`` or ``(N, 3, 3)``, likewise ``T_cam_world``."""
        ...
