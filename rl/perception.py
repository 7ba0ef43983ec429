"""Detector-side helpers: the last-estimate filter, the colour stand-in and detector loading.

rl depends on vision only through :class:`vision.types.DetectorProtocol`; the real
``vision.Detector`` is imported lazily by :func:`load_detector`, so rl works before
(and without) a trained detector.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armstrike import UserError
from kinematics import unproject_to_plane
from sim import SceneConfig
from vision.types import Detection, DetectorProtocol

__all__ = ["COLOUR", "ColourDetector", "Perception", "PerceptionFilter", "load_detector", "nominal_priors"]

log = logging.getLogger(__name__)

COLOUR = "colour"
"""Name that :func:`load_detector` resolves to the built-in :class:`ColourDetector` stand-in."""


@dataclass(frozen=True)
class Perception:
    """What the observation uses from one detection, after the last-estimate fallback.

    Attributes:
        ball_xyz_world: ``(3,)`` ball centre estimate, metres.
        bucket_xyz_world: ``(3,)`` bucket centre (rim height) estimate, metres.
        ball_found: the detector found the ball in this frame (False: last estimate kept).
        bucket_found: the detector found the bucket in this frame.
    """

    ball_xyz_world: np.ndarray
    bucket_xyz_world: np.ndarray
    ball_found: bool
    bucket_found: bool


def nominal_priors(scene: SceneConfig) -> tuple[np.ndarray, np.ndarray]:
    """The estimates before any detection: the ball's nominal start and the bucket's nominal
    centre at rim height, ``(3,)`` each, metres, world."""
    k = scene.bucket
    return (np.asarray(scene.ball_start_xyz, dtype=float),
            np.array([k.centre_xyz[0], k.centre_xyz[1], k.rim_z]))


class PerceptionFilter:
    """Keeps the last good ball and bucket estimates of one env across detector misses.

    Args:
        ball_prior_xyz: ``(3,)`` estimate used before the first detection (the nominal start).
        bucket_prior_xyz: ``(3,)`` likewise for the bucket.
    """

    def __init__(self, ball_prior_xyz: np.ndarray, bucket_prior_xyz: np.ndarray) -> None:
        self._prior = (np.asarray(ball_prior_xyz, float).copy(), np.asarray(bucket_prior_xyz, float).copy())
        self.reset()

    def reset(self) -> None:
        """Forget the estimates (a new episode): fall back to the priors."""
        self.ball_xyz, self.bucket_xyz = (p.copy() for p in self._prior)
        self.last = Perception(self.ball_xyz.copy(), self.bucket_xyz.copy(), False, False)

    def update(self, det: Detection) -> Perception:
        """Take a detection; a miss (or a non-finite position) keeps the last estimate."""
        ball_ok = bool(det.ball_found) and bool(np.all(np.isfinite(det.ball_xyz_world)))
        bucket_ok = bool(det.bucket_found) and bool(np.all(np.isfinite(det.bucket_xyz_world)))
        if ball_ok:
            self.ball_xyz = np.asarray(det.ball_xyz_world, dtype=float).copy()
        if bucket_ok:
            self.bucket_xyz = np.asarray(det.bucket_xyz_world, dtype=float).copy()
        self.last = Perception(self.ball_xyz.copy(), self.bucket_xyz.copy(), ball_ok, bucket_ok)
        return self.last


def _nan2() -> np.ndarray:
    return np.full(2, np.nan)


class ColourDetector:
    """A stand-in detector: thresholds the default ball (orange) and bucket (blue) colours.

    It turns each blob's pixel centroid into a world point on the ball's plane (or
    the bucket's rim plane) with the frame's ``K`` and ``T_cam_world``. Good on the
    default scene and mild colour jitter; it is no substitute for the trained
    ResNet18-UNet, only a way to run detector mode (and to time it) without one.

    Args:
        K: ``(3, 3)`` default intrinsics.
        T_cam_world: ``(4, 4)`` default extrinsics.
        ball_z_m: height of the ball's centre plane, metres.
        bucket_z_m: height of the bucket's rim plane, metres.
        min_pixels: fewer matching pixels than this is a miss.
    """

    def __init__(
        self,
        K: np.ndarray,
        T_cam_world: np.ndarray,
        ball_z_m: float = 0.0,
        bucket_z_m: float = -0.04,
        min_pixels: int = 4,
    ) -> None:
        self.K, self.T_cam_world = np.asarray(K, float), np.asarray(T_cam_world, float)
        self.ball_z_m, self.bucket_z_m, self.min_pixels = ball_z_m, bucket_z_m, min_pixels

    def _blob(self, mask: np.ndarray) -> tuple[np.ndarray, float] | None:
        vs, us = np.nonzero(mask)
        if len(us) < self.min_pixels:
            return None
        return np.array([us.mean(), vs.mean()]), float(np.sqrt(len(us) / np.pi))

    def detect(
        self, rgb: np.ndarray, K: np.ndarray | None = None, T_cam_world: np.ndarray | None = None
    ) -> Detection:
        """Find the ball and the bucket in one ``(H, W, 3)`` uint8 frame."""
        K = self.K if K is None else np.asarray(K, float)
        T = self.T_cam_world if T_cam_world is None else np.asarray(T_cam_world, float)
        img = rgb.astype(np.int16)
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        ball = self._blob((r > 120) & (r - b > 90) & (r - g > 50))
        bucket = self._blob((b > 110) & (b - r > 70) & (b - g > 40))
        ball_uv, ball_r = (ball if ball is not None else (_nan2(), float("nan")))
        bucket_uv = bucket[0] if bucket is not None else _nan2()
        return Detection(
            ball_uv_px=ball_uv,
            ball_xyz_world=unproject_to_plane(ball_uv, self.ball_z_m, K, T),
            ball_found=ball is not None,
            bucket_uv_px=bucket_uv,
            bucket_xyz_world=unproject_to_plane(bucket_uv, self.bucket_z_m, K, T),
            bucket_found=bucket is not None,
            ball_radius_px=ball_r,
        )

    def detect_batch(
        self, rgbs: np.ndarray, K: np.ndarray | None = None, T_cam_world: np.ndarray | None = None
    ) -> list[Detection]:
        """A batch ``(N, H, W, 3)``; ``K`` ``(3, 3)`` or ``(N, 3, 3)``, likewise ``T_cam_world``."""
        n = len(rgbs)
        Ks = [None] * n if K is None else list(np.broadcast_to(K, (n, 3, 3)))
        Ts = [None] * n if T_cam_world is None else list(np.broadcast_to(T_cam_world, (n, 4, 4)))
        return [self.detect(rgbs[i], Ks[i], Ts[i]) for i in range(n)]


def load_detector(spec: str | Path, K: np.ndarray, T_cam_world: np.ndarray, ball_z_m: float,
                  bucket_z_m: float, device: str = "auto") -> DetectorProtocol:
    """Resolve ``spec`` to a detector: ``"colour"`` for the stand-in, else a vision checkpoint.

    Raises:
        UserError: the checkpoint is missing, or the vision package has no Detector yet.
    """
    if str(spec) == COLOUR:
        log.info("detector: the built-in colour-threshold stand-in (not the ResNet18-UNet)")
        return ColourDetector(K, T_cam_world, ball_z_m, bucket_z_m)
    path = Path(spec)
    if not path.exists():
        raise UserError(f"detector checkpoint {path} does not exist: train one with "
                        f"`python -m vision train` or pass --detector {COLOUR}")
    try:
        from vision import Detector  # type: ignore[attr-defined]
    except ImportError as exc:
        raise UserError(f"vision.Detector is not available ({exc}); pass --detector {COLOUR} "
                        "to use the colour-threshold stand-in") from exc
    try:
        return Detector.load(path, device=device)
    except (OSError, ValueError, KeyError) as exc:
        raise UserError(f"cannot load detector checkpoint {path}: {exc}") from exc
