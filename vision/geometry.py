"""Masks -> centres -> world: the paper's Hough circles and bounding boxes, and refinements.

Pixel coordinates follow OpenCV: pixel (u, v) = (column, row), and (0, 0) is the
*centre* of the top-left pixel, as in the dataset's ``K``.

Ball (paper eq. 2): the cleaned mask's largest blob, ``cv2.HoughCircles`` for
its centre and radius; refined by the probability-weighted moments of the ball
channel (the silhouette's centroid), or, for a ball partly hidden by the arm, a
circle of the expected radius fitted to the blob's unoccluded edge. A sphere
off the optical axis projects to an ellipse whose centre lies slightly farther
out than the projection of the sphere's centre; :func:`sphere_centre_uv` undoes
that before the ray is intersected with the plane of the ball's centre.

Bucket (paper eq. 3): ``cv2.findContours`` -> bounding box -> its midpoint on the
rim plane; refined by fitting the box's known shape (rim square and floor) so
that the projected silhouette's rim edges meet the observed ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    "BallEstimate",
    "BucketEstimate",
    "FrameCamera",
    "ball_from_mask",
    "bucket_from_mask",
    "expected_radius_px",
    "sphere_centre_uv",
]

_NAN2 = np.full(2, np.nan)


class FrameCamera:
    """One frame's camera with its inverse cached: the per-frame geometry calls it many times.

    Same conventions and results as :func:`kinematics.camera.project` and
    :func:`kinematics.camera.unproject_to_plane` (the tests check the two agree).
    """

    def __init__(self, K: np.ndarray, T_cam_world: np.ndarray) -> None:
        self.K = np.asarray(K, float)
        self.T = np.asarray(T_cam_world, float)
        self.K_inv = np.linalg.inv(self.K)
        self.R_world_cam = self.T[:3, :3].T
        self.origin = -self.R_world_cam @ self.T[:3, 3]

    def project(self, xyz: np.ndarray) -> np.ndarray:
        """World points ``(..., 3)`` -> pixels ``(..., 2)``."""
        p = np.asarray(xyz, float) @ self.T[:3, :3].T + self.T[:3, 3]
        uvw = p @ self.K.T
        return uvw[..., :2] / uvw[..., 2:3]

    def unproject(self, uv: np.ndarray, z_world: float) -> np.ndarray:
        """Pixel ``(2,)`` -> world point ``(3,)`` on the plane ``z = z_world``."""
        d = self.R_world_cam @ (self.K_inv @ np.array([uv[0], uv[1], 1.0]))
        return self.origin + ((z_world - self.origin[2]) / d[2]) * d

    def depth(self, xyz: np.ndarray) -> float:
        """Distance of a world point along the optical axis, metres."""
        return float(self.T[2, :3] @ xyz + self.T[2, 3])
_KERNEL = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))


@dataclass(frozen=True)
class BallEstimate:
    """The ball in one frame, pixels. NaN where not found.

    Attributes:
        found: a blob of plausible size was found.
        uv_hough: ``(2,)`` centre from ``cv2.HoughCircles`` (the paper's method).
        radius_hough: its radius, pixels.
        uv_refined: ``(2,)`` sub-pixel silhouette centre (moments, or an edge fit if partial).
        area_px: blob area, pixels (sum of probabilities in the blob, if given).
        partial: the blob is much smaller than a whole ball (e.g. the arm hides part of it).
    """

    found: bool
    uv_hough: np.ndarray
    radius_hough: float
    uv_refined: np.ndarray
    area_px: float
    partial: bool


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


def _largest_blob(mask: np.ndarray, min_area: int,
                  prob: np.ndarray | None = None) -> tuple[np.ndarray | None, np.ndarray]:
    """The best 8-connected blob of the opened ``mask`` (bool (H, W)) and its stats row.

    Among blobs of at least ``min_area`` pixels: the one the network is surest of
    (highest peak of ``prob``), else the largest. A sphere-shaped distractor the
    network half-believes is a ball loses to the ball itself.
    """
    m = mask.astype(np.uint8)
    opened = cv2.morphologyEx(m, cv2.MORPH_OPEN, _KERNEL)
    if opened.sum() >= min_area:  # opening removes specks; keep the raw mask if it erased a small ball
        m = opened
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n <= 1:
        return None, np.zeros(5, int)
    areas = stats[1:, cv2.CC_STAT_AREA]
    ok = np.flatnonzero(areas >= min_area)
    if ok.size == 0:
        return None, stats[1 + int(np.argmax(areas))]
    if prob is not None and ok.size > 1:
        peaks = [float(prob[labels == 1 + k].max()) for k in ok]
        best = 1 + int(ok[int(np.argmax(peaks))])
    else:
        best = 1 + int(ok[int(np.argmax(areas[ok]))])
    return labels == best, stats[best]


def expected_radius_px(uv: np.ndarray, z_world: float, radius_m: float, K: np.ndarray,
                       T_cam_world: np.ndarray) -> float:
    """Apparent radius (pixels) of a sphere of ``radius_m`` centred on plane ``z_world`` at ``uv``."""
    cam = FrameCamera(K, T_cam_world)
    depth = cam.depth(cam.unproject(np.asarray(uv, float), z_world))
    return float(cam.K[0, 0] * radius_m / max(depth, 1e-6))


def _hough(blob: np.ndarray, r_guess: float) -> tuple[np.ndarray, float]:
    img = cv2.GaussianBlur(blob.astype(np.uint8) * 255, (3, 3), 0)
    r_min, r_max = max(1, int(np.floor(0.6 * r_guess))), int(np.ceil(1.4 * r_guess)) + 1
    circles = cv2.HoughCircles(img, cv2.HOUGH_GRADIENT, dp=1, minDist=max(img.shape), param1=100,
                               param2=max(3, int(r_guess)), minRadius=r_min, maxRadius=r_max)
    if circles is None:
        return _NAN2.copy(), float("nan")
    u, v, r = circles[0, 0]
    return np.array([u, v], float), float(r)


def _moments(weights: np.ndarray) -> np.ndarray:
    total = float(weights.sum())
    if total <= 0:
        return _NAN2.copy()
    vs, us = np.indices(weights.shape)
    return np.array([(weights * us).sum() / total, (weights * vs).sum() / total])


def _edge_circle_fit(blob: np.ndarray, occluder: np.ndarray | None, radius: float,
                     start: np.ndarray, radius_weight: float = 1.0) -> np.ndarray | None:
    """Centre of the circle through the blob's edge pixels that no occluder (or frame edge) touches.

    A geometric least-squares fit of centre and radius, the radius held near
    ``radius`` by a prior of weight ``radius_weight`` (ball sizes vary by a few
    percent, so a fixed radius would bias the centre of a half-seen ball).
    """
    edge = blob & ~cv2.erode(blob.astype(np.uint8), _KERNEL, borderType=cv2.BORDER_CONSTANT,
                             borderValue=0).astype(bool)
    edge[0, :] = edge[-1, :] = edge[:, 0] = edge[:, -1] = False
    if occluder is not None:
        near = cv2.dilate(occluder.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        edge &= ~near
    vs, us = np.nonzero(edge)
    if len(us) < 6:
        return None
    pts = np.stack([us, vs], 1).astype(float)
    r_edge = radius - 0.5  # edge pixel centres lie about half a pixel inside the outline
    c = np.array([start[0], start[1], r_edge], float)
    w = np.sqrt(radius_weight)
    for _ in range(20):
        d = pts - c[:2]
        dist = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        J = np.vstack([np.column_stack([-d / dist[:, None], -np.ones(len(d))]), [0.0, 0.0, w]])
        res = np.append(dist - c[2], w * (c[2] - r_edge))
        step = np.linalg.lstsq(J, -res, rcond=None)[0]
        c += step
        if np.linalg.norm(step) < 1e-4:
            break
    return c[:2]


def ball_from_mask(
    mask: np.ndarray,
    prob: np.ndarray | None = None,
    radius_px: float = 5.75,
    occluder: np.ndarray | None = None,
    partial_ratio: float = 0.75,
) -> BallEstimate:
    """Find the ball in a binary mask (and, optionally, its probability map).

    Args:
        mask: ``(H, W)`` bool, the ball class.
        prob: ``(H, W)`` float in [0, 1], the ball channel's softmax; None uses ``mask``.
        radius_px: expected apparent radius, pixels (see :func:`expected_radius_px`).
        occluder: ``(H, W)`` bool, pixels that can hide the ball (the arm), for the edge fit.
        partial_ratio: a blob smaller than this fraction of a whole disc is ``partial``.
    """
    min_area = max(4, int(0.1 * np.pi * radius_px**2))
    blob, stats = _largest_blob(np.asarray(mask, bool), min_area, prob)
    if blob is None:
        return BallEstimate(False, _NAN2.copy(), float("nan"), _NAN2.copy(), 0.0, False)
    # work in a window around the blob: the same result, a fraction of the cost
    pad = int(np.ceil(radius_px)) + 4
    u0, v0 = max(0, stats[0] - pad), max(0, stats[1] - pad)
    u1, v1 = stats[0] + stats[2] + pad, stats[1] + stats[3] + pad
    offset = np.array([u0, v0], float)
    blob = blob[v0:v1, u0:u1]
    prob = None if prob is None else prob[v0:v1, u0:u1]
    occluder = None if occluder is None else occluder[v0:v1, u0:u1]
    est = _ball_in_window(blob, prob, radius_px, occluder, partial_ratio)
    return BallEstimate(True, est[0] + offset, est[1], est[2] + offset, est[3], est[4])


def _ball_in_window(blob, prob, radius_px, occluder, partial_ratio):
    uv_h, r_h = _hough(blob, radius_px)
    region = cv2.dilate(blob.astype(np.uint8), _KERNEL, iterations=2).astype(bool)
    weights = (prob if prob is not None else blob).astype(float) * region
    uv_m = _moments(weights)
    area = float(weights.sum())
    partial = area < partial_ratio * np.pi * radius_px**2
    uv = uv_m
    if partial:
        fit = _edge_circle_fit(blob, occluder, radius_px, uv_m)
        if fit is not None and np.linalg.norm(fit - uv_m) < 2 * radius_px:
            uv = fit
    if not np.all(np.isfinite(uv_h)):
        uv_h = uv_m.copy()  # Hough found no circle: the paper's method falls back to the centroid
    return uv_h, r_h, uv, area, bool(partial)


def sphere_centre_uv(uv_silhouette: np.ndarray, z_world: float, radius_m: float, K: np.ndarray,
                     T_cam_world: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Pixel of a sphere's centre from the centre of its elliptical silhouette.

    A sphere whose centre direction is ``theta`` off the optical axis and which
    subtends a half-angle ``alpha`` has its silhouette between ``tan(theta -
    alpha)`` and ``tan(theta + alpha)`` (normalised image coordinates) along the
    radial line, so the ellipse's centre sits at their mean, a little farther
    out than ``tan(theta)``. Solved for ``theta`` by Newton steps, the sphere's
    centre constrained to the plane ``z = z_world``.
    """
    K = np.asarray(K, float)
    uv = np.asarray(uv_silhouette, float)
    if not np.all(np.isfinite(uv)):
        return uv.copy()
    xn = np.array([(uv[0] - K[0, 2]) / K[0, 0], (uv[1] - K[1, 2]) / K[1, 1]])
    rho_c = float(np.hypot(*xn))
    if rho_c < 1e-12:
        return uv.copy()
    azimuth = xn / rho_c
    cam = FrameCamera(K, T_cam_world)
    theta = np.arctan(rho_c)
    for _ in range(iterations):
        xn_i = azimuth * np.tan(theta)
        uv_i = np.array([K[0, 0] * xn_i[0] + K[0, 2], K[1, 1] * xn_i[1] + K[1, 2]])
        p = cam.unproject(uv_i, z_world)
        alpha = np.arcsin(min(radius_m / np.linalg.norm(p - cam.origin), 0.99))
        g = 0.5 * (np.tan(theta + alpha) + np.tan(theta - alpha)) - rho_c
        dg = 0.5 * (1 / np.cos(theta + alpha) ** 2 + 1 / np.cos(theta - alpha) ** 2)
        theta -= g / dg
    xn_c = azimuth * np.tan(theta)
    return np.array([K[0, 0] * xn_c[0] + K[0, 2], K[1, 1] * xn_c[1] + K[1, 2]])


_CORNER_SIGNS = np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]], float)


def _box_corners(xy: np.ndarray, rim_z: float, half: float, height: float) -> np.ndarray:
    """The 8 corners ``(..., 8, 3)`` (rim first) of the box whose rim is centred on each ``xy`` ``(..., 2)``."""
    ring = np.asarray(xy, float)[..., None, :] + _CORNER_SIGNS * half
    top = np.concatenate([ring, np.full(ring.shape[:-1] + (1,), rim_z)], -1)
    bottom = top.copy()
    bottom[..., 2] = rim_z - height
    return np.concatenate([top, bottom], -2)


def _predicted_edges(xy, rim_z, half, height, cam: FrameCamera) -> tuple[np.ndarray, np.ndarray]:
    """Image bbox (left, top, right, bottom) ``(..., 4)`` of the box at each ``xy`` ``(..., 2)``,
    and which of the four edges the rim (not the floor) makes."""
    uv = cam.project(_box_corners(xy, rim_z, half, height))
    u, v = uv[..., 0], uv[..., 1]
    idx = np.stack([u.argmin(-1), v.argmin(-1), u.argmax(-1), v.argmax(-1)], -1)
    edges = np.stack([u.min(-1), v.min(-1), u.max(-1), v.max(-1)], -1)
    return edges, idx < 4


_JACOBIAN_STEPS = np.array([[0.0, 0.0], [1e-4, 0.0], [0.0, 1e-4]])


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
        K, T_cam_world: the frame's camera.
        rim_z: height of the rim, world metres.
        half_extent_m: outer half width of the (square) rim, metres.
        height_m: outer height, rim to floor, metres.
        min_area: smallest blob that counts, pixels.
    """
    blob, _ = _largest_blob(np.asarray(mask, bool), min_area)
    if blob is None:
        return BucketEstimate(False, _NAN2.copy(), _NAN2.copy(), None)
    contours, _ = cv2.findContours(blob.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    x, y, w, h = cv2.boundingRect(max(contours, key=cv2.contourArea))
    # eq. 3, x + w/2, in the pixel-centre convention (boundingRect counts whole pixels)
    uv_bbox = np.array([x + w / 2.0 - 0.5, y + h / 2.0 - 0.5])
    observed = np.array([x - 0.5, y - 0.5, x + w - 0.5, y + h - 0.5])  # the blob's outline
    cam = FrameCamera(K, T_cam_world)
    start = cam.unproject(uv_bbox, rim_z)[:2]
    xy = start.copy()
    for _ in range(6):
        # the edges at xy and at two nudged positions (the numerical Jacobian) in one call
        edges, rims = _predicted_edges(xy + _JACOBIAN_STEPS, rim_z, half_extent_m, height_m, cam)
        pred, rim = edges[0], rims[0]
        use = rim.copy()
        H, W = mask.shape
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
