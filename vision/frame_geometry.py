"""One segmented frame (or window) -> ball and bucket in pixels and world: :func:`analyse_frame`.

The geometry :class:`vision.Detector` runs after its network, and the benchmarks on the true
masks: the ball's silhouette (:mod:`vision.ball_fit`), the bucket's box fit
(:mod:`vision.bucket_fit`), both through the frame's pinhole camera. It is on the tracker's
per-frame path (a ball-only window each step), so it allocates little and checks finiteness
without numpy's per-call overhead; its arithmetic is the fits' own.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from kinematics.camera import PinholeCamera
from vision.ball_fit import BallEstimate, ball_from_mask, expected_radius_px, sphere_centre_uv
from vision.bucket_fit import BucketEstimate, bucket_from_mask
from vision.data import CLASS_NAMES
from vision.post_fit import posts_from_mask
from vision.types import Detection, all_finite

__all__ = ["ARM", "BALL", "BUCKET", "FrameAnalysis", "analyse_frame"]

log = logging.getLogger(__name__)
BALL, BUCKET, ARM = CLASS_NAMES.index("ball"), CLASS_NAMES.index("bucket"), CLASS_NAMES.index("arm")
"""The class ids of the ball, the bucket and the arm in a label map."""
OBSTACLE = CLASS_NAMES.index("obstacle")
"""The class id of the obstacle posts."""


@dataclass(frozen=True)
class FrameAnalysis:
    """Everything the geometry found in one frame (the benchmark compares the methods).

    Attributes:
        detection: the :class:`Detection` handed to users.
        ball: the ball estimate (Hough and refined centres, silhouette pixels).
        bucket: the bucket estimate (bbox midpoint and rim-centre fit).
        ball_uv_hough_centre: Hough centre corrected for perspective, pixels.
        ball_xyz_hough: the Hough centre on the ball plane, world metres.
        bucket_xyz_bbox: the bbox midpoint on the rim plane, world metres.
    """

    detection: Detection
    ball: BallEstimate
    bucket: BucketEstimate
    ball_uv_hough_centre: np.ndarray
    ball_xyz_hough: np.ndarray
    bucket_xyz_bbox: np.ndarray


def analyse_frame(labels: np.ndarray, ball_prob: np.ndarray | None, K: np.ndarray, T_cam_world: np.ndarray,
                  scene: dict[str, Any], find_bucket: bool = True, baselines: bool = True) -> FrameAnalysis:
    """Geometry of one segmented frame. ``labels`` ``(H, W)`` class ids; ``ball_prob`` ``(H, W)``.

    ``scene`` holds ``ball_radius_m``, ``ball_centre_z_world``, ``bucket_rim_z_world``,
    ``bucket_outer_half_extent_m`` and ``bucket_height_m`` (as in ``detector.json``), and for
    a world with obstacle posts ``obstacle_top_z_world``: then a full frame's (``find_bucket``)
    posts are fitted too (:func:`vision.post_fit.posts_from_mask`).
    ``K`` may be a window's (:func:`kinematics.window_intrinsics`): a window is a pinhole
    camera with a shifted principal point, so its world positions come out the same.
    ``find_bucket=False`` skips the bucket (``bucket_found`` False, NaN positions): a window
    around the ball sees at most a piece of the bucket, whose fit would be meaningless.
    ``baselines=False`` skips the paper's Hough centre (``ball_uv_hough_centre`` and
    ``ball_xyz_hough`` NaN; ``ball_radius_px`` the equal-area radius): the tracker's windows
    need only the silhouette.
    """
    z_ball, radius = float(scene["ball_centre_z_world"]), float(scene["ball_radius_m"])
    z_rim = float(scene["bucket_rim_z_world"])
    cam = PinholeCamera(K, T_cam_world, labels.shape[1], labels.shape[0])
    with np.errstate(all="ignore"):
        try:
            r_px = expected_radius_px(K[:2, 2], z_ball, radius, K, T_cam_world, cam)
            ball = ball_from_mask(labels == BALL, ball_prob, r_px, labels == ARM, hough=baselines)
        except (ValueError, np.linalg.LinAlgError) as exc:  # never raise for an odd frame
            log.debug("ball geometry failed: %s", exc)
            ball = BallEstimate.missing()
        try:
            bucket = (bucket_from_mask(labels == BUCKET, K, T_cam_world, z_rim,
                                       float(scene["bucket_outer_half_extent_m"]),
                                       float(scene["bucket_height_m"]))
                      if find_bucket else BucketEstimate.missing())
        except (ValueError, np.linalg.LinAlgError) as exc:
            log.debug("bucket geometry failed: %s", exc)
            bucket = BucketEstimate.missing()
        if ball.found:
            uv = sphere_centre_uv(ball.uv_refined, z_ball, radius, K, T_cam_world, camera=cam)
            xyz = cam.unproject(uv, z_ball)
            if baselines:
                uv_h = sphere_centre_uv(ball.uv_hough, z_ball, radius, K, T_cam_world, camera=cam)
                xyz_h = cam.unproject(uv_h, z_ball)
            else:
                uv_h, xyz_h = np.full(2, np.nan), np.full(3, np.nan)
        else:
            uv, xyz, uv_h, xyz_h = np.full(2, np.nan), np.full(3, np.nan), np.full(2, np.nan), np.full(3, np.nan)
        if bucket.found:
            bxyz = np.array([*bucket.xy_fit, z_rim])
            buv = cam.project_cached(bxyz)
            bxyz_bbox = cam.unproject(bucket.uv_bbox, z_rim)
        else:
            bxyz, buv, bxyz_bbox = np.full(3, np.nan), np.full(2, np.nan), np.full(3, np.nan)
        z_post = scene.get("obstacle_top_z_world")
        posts = tuple(posts_from_mask(labels == OBSTACLE, cam, float(z_post))) if find_bucket and z_post is not None \
            else ()
    found = bool(ball.found and all_finite(xyz))
    det = Detection(
        ball_uv_px=uv, ball_xyz_world=xyz, ball_found=found,
        bucket_uv_px=buv, bucket_xyz_world=bxyz, bucket_found=bool(bucket.found and all_finite(bxyz)),
        ball_radius_px=ball.radius_hough if found else float("nan"),
        ball_partial=bool(found and ball.partial),
        ball_uv_silhouette_px=(ball.uv_refined if all_finite(ball.uv_refined) else ball.uv_hough)
        if found else np.full(2, np.nan),
        ball_area_px=float(ball.area_px) if found else float("nan"),
        obstacles=posts,
    )
    return FrameAnalysis(det, ball, bucket, uv_h, xyz_h, bxyz_bbox)
