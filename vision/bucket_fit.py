"""The bucket in a mask: the paper's bounding-box midpoint (eq. 3) and a box-shape fit.

``cv2.findContours`` -> bounding box -> its midpoint on the rim plane; refined by
fitting the box's known shape (rim square and floor) so that the projected
silhouette's rim edges meet the observed ones.

Pixel coordinates follow OpenCV: pixel (u, v) = (column, row), and (0, 0) is the
*centre* of the top-left pixel, as in the dataset's ``K``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from kinematics.camera import PinholeCamera
from vision.blobs import largest_blob, nan2

__all__ = ["BucketEstimate", "bucket_from_mask"]


@dataclass(frozen=True)
class BucketEstimate:
    """The bucket in one frame, pixels (NaN where not found).

    Attributes:
        found: a bucket blob was found.
        uv_bbox: ``(2,)`` bounding-box midpoint (the paper's eq. 3).
        xy_fit: ``(2,)`` rim centre (x, y), world metres, from the box-shape fit.
        bbox: (u_min, v_min, u_max, v_max) of the blob's pixel centres.
    """

    found: bool
    uv_bbox: np.ndarray
    xy_fit: np.ndarray
    bbox: tuple[int, int, int, int] | None

    @classmethod
    def missing(cls) -> BucketEstimate:
        """The estimate of a frame without a bucket: not found, NaN positions, no bbox."""
        return cls(False, nan2(), nan2(), None)


_CORNER_SIGNS = np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]], float)
_JACOBIAN_STEPS = np.array([[0.0, 0.0], [1e-4, 0.0], [0.0, 1e-4]])
"""The rim centre and two nudges (metres) at which the edges are predicted: a numerical Jacobian."""


def _box_corners(xy: np.ndarray, rim_z: float, half: float, height: float) -> np.ndarray:
    """The 8 corners ``(..., 8, 3)`` (rim first), metres, of the box whose rim is centred on each ``xy`` ``(..., 2)``."""
    ring = np.asarray(xy, float)[..., None, :] + _CORNER_SIGNS * half
    top = np.concatenate([ring, np.full(ring.shape[:-1] + (1,), rim_z)], -1)
    bottom = top.copy()
    bottom[..., 2] = rim_z - height
    return np.concatenate([top, bottom], -2)


def _predicted_edges(xy: np.ndarray, rim_z: float, half: float, height: float,
                     cam: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Image bbox of the box at each rim centre ``xy`` ``(..., 2)``, and which edges the rim makes.

    Returns:
        (left, top, right, bottom) ``(..., 4)`` pixels, and ``(..., 4)`` bool: True where
        the edge is a rim corner's (not the floor's).
    """
    uv = cam.project_cached(_box_corners(xy, rim_z, half, height))
    u, v = uv[..., 0], uv[..., 1]
    idx = np.stack([u.argmin(-1), v.argmin(-1), u.argmax(-1), v.argmax(-1)], -1)
    edges = np.stack([u.min(-1), v.min(-1), u.max(-1), v.max(-1)], -1)
    return edges, idx < 4


def bucket_from_mask(
    mask: np.ndarray,
    K: np.ndarray,
    T_cam_world: np.ndarray,
    rim_z: float,
    half_extent_m: float,
    height_m: float,
    min_area: int = 20,
) -> BucketEstimate:
    """Find the bucket in a binary mask: bbox midpoint (paper) and box-shape rim-centre fit.

    Args:
        mask: ``(H, W)`` bool, the bucket class.
        K: ``(3, 3)`` intrinsics of the frame's camera.
        T_cam_world: ``(4, 4)`` world -> camera of the frame's camera.
        rim_z: height of the rim, world metres.
        half_extent_m: outer half width of the (square) rim, metres.
        height_m: outer height, rim to floor, metres.
        min_area: smallest blob that counts, pixels.

    Returns:
        The :class:`BucketEstimate`; ``xy_fit`` falls back to the bbox midpoint on the
        rim plane where the fit runs away.
    """
    blob, _ = largest_blob(np.asarray(mask, bool), min_area)
    if blob is None:
        return BucketEstimate.missing()
    contours, _ = cv2.findContours(blob.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    x, y, w, h = cv2.boundingRect(max(contours, key=cv2.contourArea))
    # eq. 3, x + w/2, in the pixel-centre convention (boundingRect counts whole pixels)
    uv_bbox = np.array([x + w / 2.0 - 0.5, y + h / 2.0 - 0.5])
    observed = np.array([x - 0.5, y - 0.5, x + w - 0.5, y + h - 0.5])  # the blob's outline
    H, W = mask.shape
    cam = PinholeCamera(K, T_cam_world, W, H)
    start = cam.unproject(uv_bbox, rim_z)[:2]
    xy = start.copy()
    for _ in range(6):
        # the edges at xy and at two nudged positions (the numerical Jacobian) in one call
        edges, rims = _predicted_edges(xy + _JACOBIAN_STEPS, rim_z, half_extent_m, height_m, cam)
        pred, rim = edges[0], rims[0]
        use = rim.copy()
        use &= (observed > -0.4) & (observed < np.array([W, H, W, H]) - 0.6)  # not cut by the frame
        if use.sum() < 2:
            break
        J = (edges[1:] - pred).T / 1e-4
        step = np.linalg.lstsq(J[use], (observed - pred)[use], rcond=None)[0]
        xy = xy + step
        if np.linalg.norm(step) < 1e-5:
            break
    if not np.all(np.isfinite(xy)) or np.linalg.norm(xy - start) > 2 * half_extent_m:
        xy = start  # the fit ran away (a blob that is no box): keep the paper's estimate
    return BucketEstimate(True, uv_bbox, xy, (x, y, x + w - 1, y + h - 1))
