"""Masks -> centres -> world: the paper's Hough circles and bounding boxes, and refinements.

A thin module that keeps ``from vision.geometry import ...`` working. The code lives in
:mod:`vision.blobs` (blob selection), :mod:`vision.ball_fit` (Hough, moments, edge-circle
fit, sphere-centre correction) and :mod:`vision.bucket_fit` (bbox midpoint, box-shape
fit); the camera, with its inverse cached, is :class:`kinematics.camera.PinholeCamera`.
"""

from __future__ import annotations

from vision.ball_fit import BallEstimate, ball_from_mask, expected_radius_px, sphere_centre_uv
from vision.bucket_fit import BucketEstimate, bucket_from_mask

__all__ = [
    "BallEstimate",
    "BucketEstimate",
    "ball_from_mask",
    "bucket_from_mask",
    "expected_radius_px",
    "sphere_centre_uv",
]
