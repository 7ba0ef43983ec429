"""A colour-threshold stand-in for the ResNet18-UNet: detector mode without a trained detector.

It is good on the nominal look only: :data:`COLOUR_PRESET` names the look preset it needs
(``rl train --detector colour`` picks it by default, and the tests check that it finds
the ball under it).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from kinematics import PinholeCamera, unproject_to_plane
from vision.post_fit import posts_from_mask
from vision.types import Detection

__all__ = ["COLOUR", "COLOUR_PRESET", "ColourDetector"]

COLOUR = "colour"
"""Name that :func:`rl.perception.factory.load_detector` resolves to :class:`ColourDetector`."""
COLOUR_PRESET = "none"
"""The look preset the colour stand-in needs: the nominal colours (it thresholds them)."""


def _nan2() -> np.ndarray:
    return np.full(2, np.nan)


class ColourDetector:
    """A stand-in detector: thresholds the default ball (orange) and bucket (blue) colours, and
    with ``post_top_z_m`` the obstacle posts' grey (:func:`vision.post_fit.posts_from_mask`).

    It turns each blob's pixel centroid into a world point on the ball's plane (or
    the bucket's rim plane) with the frame's ``K`` and ``T_cam_world``. Good on the
    nominal look (preset :data:`COLOUR_PRESET`); it is no substitute for the trained
    ResNet18-UNet, only a way to run detector mode (and to time it) without one.

    Args:
        K: ``(3, 3)`` default intrinsics.
        T_cam_world: ``(4, 4)`` default extrinsics.
        ball_z_m: height of the ball's centre plane, metres.
        bucket_z_m: height of the bucket's rim plane, metres.
        min_pixels: fewer matching pixels than this is a miss.
        post_top_z_m: the obstacle posts' top, metres (a world with posts); None: no posts read.
    """

    randomization = {"preset": COLOUR_PRESET}
    """The looks it works under (read by :func:`rl.spec.resolve_spec`)."""
    class_names = ("ball", "bucket", "obstacle")
    """What it finds (:func:`rl.spec.resolve_spec` checks a level's needs against them)."""

    def __init__(self, K: np.ndarray, T_cam_world: np.ndarray, ball_z_m: float = 0.0,
                 bucket_z_m: float = -0.04, min_pixels: int = 4, post_top_z_m: float | None = None) -> None:
        self.K, self.T_cam_world = np.asarray(K, float), np.asarray(T_cam_world, float)
        self.ball_z_m, self.bucket_z_m, self.min_pixels = ball_z_m, bucket_z_m, min_pixels
        self.post_top_z_m = post_top_z_m

    def _blob(self, mask: np.ndarray) -> tuple[np.ndarray, float] | None:
        vs, us = np.nonzero(mask)
        if len(us) < self.min_pixels:
            return None
        return np.array([us.mean(), vs.mean()]), float(np.sqrt(len(us) / np.pi))

    def detect(self, rgb: np.ndarray, K: np.ndarray | None = None,
               T_cam_world: np.ndarray | None = None) -> Detection:
        """Find the ball and the bucket in one ``(H, W, 3)`` uint8 frame."""
        K = self.K if K is None else np.asarray(K, float)
        T = self.T_cam_world if T_cam_world is None else np.asarray(T_cam_world, float)
        img = rgb.astype(np.int16)
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        ball = self._blob((r > 120) & (r - b > 90) & (r - g > 50))
        bucket = self._blob((b > 110) & (b - r > 70) & (b - g > 40))
        ball_uv, ball_r = (ball if ball is not None else (_nan2(), float("nan")))
        bucket_uv = bucket[0] if bucket is not None else _nan2()
        posts = ()
        if self.post_top_z_m is not None:  # the nominal posts' grey, lit (53-95 in r and g, b a little over)
            grey = (r >= 45) & (r <= 110) & (np.abs(r - g) <= 6) & (b - r >= 0) & (b - r <= 14)
            posts = tuple(posts_from_mask(grey, PinholeCamera(K, T, rgb.shape[1], rgb.shape[0]), self.post_top_z_m,
                                          min_pixels=max(self.min_pixels, 6)))
        return Detection(
            ball_uv_px=ball_uv,
            ball_xyz_world=unproject_to_plane(ball_uv, self.ball_z_m, K, T),
            ball_found=ball is not None,
            bucket_uv_px=bucket_uv,
            bucket_xyz_world=unproject_to_plane(bucket_uv, self.bucket_z_m, K, T),
            bucket_found=bucket is not None,
            ball_radius_px=ball_r,
            ball_uv_silhouette_px=ball_uv,
            ball_area_px=float(np.pi * ball_r**2) if ball is not None else float("nan"),
            obstacles=posts,
        )

    def detect_batch(self, rgbs: np.ndarray, K: np.ndarray | None = None,
                     T_cam_world: np.ndarray | None = None) -> list[Detection]:
        """A batch ``(N, H, W, 3)``; ``K`` ``(3, 3)`` or ``(N, 3, 3)``, likewise ``T_cam_world``."""
        n = len(rgbs)
        Ks = [None] * n if K is None else list(np.broadcast_to(K, (n, 3, 3)))
        Ts = [None] * n if T_cam_world is None else list(np.broadcast_to(T_cam_world, (n, 4, 4)))
        return [self.detect(rgbs[i], Ks[i], Ts[i]) for i in range(n)]

    def detect_windows(self, rgbs: np.ndarray, K_windows: np.ndarray, T_cam_world: np.ndarray | None = None,
                       find_bucket: bool = False) -> list[Detection]:
        """Windows ``(N, h, w, 3)`` of a frame, each with its own ``K`` (the window's), as
        :meth:`vision.Detector.detect_windows`: the ball, and the bucket only with ``find_bucket``."""
        dets = self.detect_batch(rgbs, K_windows, T_cam_world)
        if find_bucket:
            return dets
        return [replace(d, bucket_uv_px=_nan2(), bucket_xyz_world=np.full(3, np.nan), bucket_found=False)
                for d in dets]
