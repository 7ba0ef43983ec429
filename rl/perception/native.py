"""Reads at the sensor's native resolution: the ball and the bucket again, from regions of interest.

The acquisition frame (``EnvConfig.image_size_px``, 128 px: 5 mm a pixel on the ``aim``
level's table) finds the ball and the bucket. A real rig's sensor has more pixels than that
frame (``PerceptionConfig.sensor_px``, e.g. 512) and reads out a region of interest where it needs
precision. :class:`NativeReads` does that for every full frame: around each object found,
a window of the sensor at its native resolution (:class:`NativeSensor`, which renders it
pixel for pixel as the full-resolution frame would show it), segmented by a network trained
at that scale (``python -m datagen render --resolution 512``, then ``python -m vision train
--encoder-depth 3 --crop 64``), through the same geometry with the window's camera. The
refined detection is given back in the acquisition frame's pixels, so that a filter or the
tracker sees one pixel grid.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from kinematics import clamp_window, project, window_intrinsics
from vision.types import Detection

__all__ = ["MAX_SHIFT_M", "NativeReads", "NativeSensor", "native_intrinsics", "native_window", "to_frame_px"]


def native_intrinsics(K_told: np.ndarray, K_frame: np.ndarray, K_native: np.ndarray) -> np.ndarray:
    """The sensor's intrinsics at native resolution that go with ``K_told`` of the acquisition frame.

    ``K_frame`` and ``K_native`` are the nominal camera's at the two sizes (the renderer's
    principal point does not scale exactly with the size). What the told camera differs by
    from the nominal one (focal lengths, a shifted principal point) carries over, scaled.
    """
    K_told, K_frame, K_native = (np.asarray(k, float) for k in (K_told, K_frame, K_native))
    s = K_native[0, 0] / K_frame[0, 0]
    K = K_native.copy()
    K[0, 0], K[1, 1] = K_told[0, 0] * s, K_told[1, 1] * s
    K[:2, 2] += (K_told[:2, 2] - K_frame[:2, 2]) * s
    return K


@dataclass(frozen=True)
class NativeSensor:
    """One frame's sensor at native resolution.

    Attributes:
        K: ``(3, 3)`` the native frame's intrinsics as perception is told them.
        T_cam_world: ``(4, 4)`` the told extrinsics (the acquisition frame's).
        size: the native frame's side, pixels (square).
        read: renders the window ``(u0, v0, w, h)`` of the native frame, ``(h, w, 3)`` uint8.
    """

    K: np.ndarray
    T_cam_world: np.ndarray
    size: int
    read: Callable[[tuple[int, int, int, int]], np.ndarray]


def to_frame_px(uv: np.ndarray, K_from: np.ndarray, K_to: np.ndarray) -> np.ndarray:
    """Pixels ``(..., 2)`` of one camera (a native window's ``K_from``) as pixels of another with
    the same pose (the acquisition frame's ``K_to``): the same rays."""
    uv = np.asarray(uv, float)
    rays = np.einsum("ij,...j->...i", np.linalg.inv(np.asarray(K_from, float)),
                     np.concatenate([uv, np.ones((*uv.shape[:-1], 1))], axis=-1))
    uvw = np.einsum("ij,...j->...i", np.asarray(K_to, float), rays)
    return uvw[..., :2] / uvw[..., 2:3]


def native_window(box: tuple[int, int, int, int], K_frame: np.ndarray, native: NativeSensor,
                  side: int) -> tuple[int, int, int, int]:
    """The native window of ``side`` pixels centred on the acquisition frame's window ``box``."""
    u0, v0, w, h = box
    centre = to_frame_px(np.array([u0 + (w - 1) / 2.0, v0 + (h - 1) / 2.0]), K_frame, native.K)
    return clamp_window(centre, (side, side), (native.size, native.size))


MAX_SHIFT_M = 0.015
"""A native read farther than this from the acquisition frame's estimate (in the table plane) is
taken for a misread and the acquisition frame's kept: well beyond the acquisition frame's own
error under the scene calibration (a few millimetres)."""


class NativeReads:
    """The ball and the bucket of full frames read again from windows at native resolution.

    A read that misses, or lands more than :data:`MAX_SHIFT_M` from the acquisition frame's
    estimate, keeps the acquisition frame's detection.

    Args:
        detector: a detector at the sensor's scale, with ``detect_windows(rgbs, K_windows,
            T_cam_world, find_bucket=...)`` (``vision.Detector`` of a native checkpoint, or the
            colour stand-in).
        ball_px: the ball window's side, native pixels (a multiple of 32).
        bucket_px: the bucket window's side, native pixels.
    """

    def __init__(self, detector: Any, ball_px: int = 64, bucket_px: int = 128) -> None:
        self.detector, self.ball_px, self.bucket_px = detector, int(ball_px), int(bucket_px)

    def refine(self, views: Sequence[Any], dets: list[Detection]) -> list[Detection]:
        """``dets`` of ``views`` with each found ball and bucket of a full frame that carries a
        :class:`NativeSensor` (``view.native``) read again from a native window; a read that
        misses, or is farther than :data:`MAX_SHIFT_M`, keeps the acquisition frame's detection."""
        out = list(dets)
        for what, side in (("ball", self.ball_px), ("bucket", self.bucket_px)):
            jobs = [(k, v.native) for k, (v, d) in enumerate(zip(views, dets, strict=True))
                    if getattr(v, "native", None) is not None and v.window is None
                    and getattr(d, f"{what}_found") and side <= v.native.size]
            if not jobs:
                continue
            boxes, rgbs, Ks, Ts = [], [], [], []
            for k, nat in jobs:
                uv = project(getattr(dets[k], f"{what}_xyz_world"), nat.K, nat.T_cam_world)
                box = clamp_window(uv, (side, side), (nat.size, nat.size))
                boxes.append(box)
                rgbs.append(nat.read(box))
                Ks.append(window_intrinsics(nat.K, box))
                Ts.append(nat.T_cam_world)
            found = self.detector.detect_windows(np.stack(rgbs), np.stack(Ks), np.stack(Ts),
                                                 find_bucket=what == "bucket")
            for (k, nat), box, fine in zip(jobs, boxes, found, strict=True):
                out[k] = _merge(out[k], fine, what, views[k], nat, box)
        return out


def _merge(det: Detection, fine: Detection, what: str, view: Any, nat: NativeSensor,
           box: tuple[int, int, int, int]) -> Detection:
    """``det`` with its ball (or bucket) taken from the native read ``fine``, in the
    acquisition frame's pixels (through the told camera)."""
    if what == "bucket":
        if not (fine.bucket_found and np.all(np.isfinite(fine.bucket_xyz_world))) or _far(
                fine.bucket_xyz_world, det.bucket_xyz_world):
            return det
        return replace(det, bucket_xyz_world=fine.bucket_xyz_world,
                       bucket_uv_px=project(fine.bucket_xyz_world, view.K, view.T_cam_world))
    if not (fine.ball_found and np.all(np.isfinite(fine.ball_xyz_world))) or _far(
            fine.ball_xyz_world, det.ball_xyz_world):
        return det
    scale = float(view.K[0, 0] / nat.K[0, 0])  # acquisition pixels per native pixel
    # the silhouette's centre, a pixel of the native window: the frame's pixel on the same ray
    sil = to_frame_px(fine.ball_uv_silhouette_px, window_intrinsics(nat.K, box), view.K)
    return replace(det, ball_xyz_world=fine.ball_xyz_world,
                   ball_uv_px=project(fine.ball_xyz_world, view.K, view.T_cam_world),
                   ball_radius_px=fine.ball_radius_px * scale, ball_partial=fine.ball_partial,
                   ball_uv_silhouette_px=sil, ball_area_px=fine.ball_area_px * scale**2)


def _far(fine_xyz: np.ndarray, coarse_xyz: np.ndarray) -> bool:
    """Whether a native read is farther than :data:`MAX_SHIFT_M` from the coarse estimate."""
    d = np.asarray(fine_xyz, float)[:2] - np.asarray(coarse_xyz, float)[:2]
    return bool(d @ d > MAX_SHIFT_M**2)
