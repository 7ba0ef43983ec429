"""The ball in a mask: the paper's Hough circle (eq. 2) and sub-pixel refinements.

The cleaned mask's largest blob, ``cv2.HoughCircles`` for its centre and radius;
refined by the probability-weighted moments of the ball channel (the
silhouette's centroid), or, for a ball partly hidden by the arm, a circle of the
expected radius fitted to the blob's unoccluded edge. A sphere off the optical
axis projects to an ellipse whose centre lies slightly farther out than the
projection of the sphere's centre; :func:`sphere_centre_uv` undoes that before
the ray is intersected with the plane of the ball's centre.

Pixel coordinates follow OpenCV: pixel (u, v) = (column, row), and (0, 0) is the
*centre* of the top-left pixel, as in the dataset's ``K``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from kinematics.camera import PinholeCamera
from vision.blobs import MORPH_KERNEL, largest_blob, nan2

__all__ = ["BallEstimate", "ball_from_mask", "expected_radius_px", "sphere_centre_uv"]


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

    @classmethod
    def missing(cls) -> BallEstimate:
        """The estimate of a frame without a ball: not found, NaN centres and radius."""
        return cls(False, nan2(), float("nan"), nan2(), 0.0, False)


class _WindowFit(NamedTuple):
    """The ball fitted in a window around its blob; pixels in the window's coordinates."""

    uv_hough: np.ndarray
    """``(2,)`` Hough centre (the moments centre if Hough found no circle)."""
    radius_hough: float
    """Hough radius, pixels (NaN if it found no circle)."""
    uv_refined: np.ndarray
    """``(2,)`` moments centre, or the edge-circle fit's for a partial ball."""
    area_px: float
    """Sum of the weights (probabilities or mask) around the blob, pixels."""
    partial: bool
    """The area is below ``partial_ratio`` of a whole disc's."""


def expected_radius_px(uv: np.ndarray, z_world: float, radius_m: float, K: np.ndarray,
                       T_cam_world: np.ndarray, camera: PinholeCamera | None = None) -> float:
    """Apparent radius of a sphere centred on the plane ``z = z_world`` at a pixel.

    Args:
        uv: ``(2,)`` pixel of the sphere's centre.
        z_world: height of the centre, world metres.
        radius_m: sphere radius, metres.
        K: ``(3, 3)`` intrinsics.
        T_cam_world: ``(4, 4)`` world -> camera.
        camera: ``PinholeCamera(K, T_cam_world)`` if the caller has one (saves its set-up).

    Returns:
        The radius, pixels (focal length over depth along the optical axis).
    """
    cam = camera if camera is not None else PinholeCamera(K, T_cam_world)
    depth = cam.depth(cam.unproject(np.asarray(uv, float), z_world))
    return float(cam.K[0, 0] * radius_m / max(depth, 1e-6))


def _hough(blob: np.ndarray, r_guess: float) -> tuple[np.ndarray, float]:
    """``cv2.HoughCircles`` on the blurred blob ``(h, w)`` bool: centre ``(2,)`` and radius, pixels."""
    img = cv2.GaussianBlur(blob.astype(np.uint8) * 255, (3, 3), 0)
    r_min, r_max = max(1, int(np.floor(0.6 * r_guess))), int(np.ceil(1.4 * r_guess)) + 1
    circles = cv2.HoughCircles(img, cv2.HOUGH_GRADIENT, dp=1, minDist=max(img.shape), param1=100,
                               param2=max(3, int(r_guess)), minRadius=r_min, maxRadius=r_max)
    if circles is None:
        return nan2(), float("nan")
    u, v, r = circles[0, 0]
    return np.array([u, v], float), float(r)


_GRIDS: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}


def _grid(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``np.indices(shape)`` as ``(vs, us)``, read-only, made once per shape (windows repeat a few)."""
    grid = _GRIDS.get(shape)
    if grid is None:
        if len(_GRIDS) > 256:  # many frame sizes (blob windows of a benchmark): start over
            _GRIDS.clear()
        vs, us = np.indices(shape)
        vs.flags.writeable = us.flags.writeable = False
        grid = _GRIDS[shape] = (vs, us)
    return grid


def _moments(weights: np.ndarray) -> tuple[np.ndarray, float]:
    """Weighted centroid ``(2,)`` (u, v) of ``weights`` ``(h, w)`` (NaN if they sum to <= 0) and their sum."""
    total = float(weights.sum())
    if total <= 0:
        return nan2(), total
    vs, us = _grid(weights.shape)
    return np.array([(weights * us).sum() / total, (weights * vs).sum() / total]), total


def _edge_circle_fit(blob: np.ndarray, occluder: np.ndarray | None, radius: float,
                     start: np.ndarray, radius_weight: float = 1.0) -> np.ndarray | None:
    """Centre ``(2,)`` of the circle through the blob's edge pixels that no occluder (or frame edge) touches.

    A geometric least-squares fit of centre and radius, the radius held near
    ``radius`` by a prior of weight ``radius_weight`` (ball sizes vary by a few
    percent, so a fixed radius would bias the centre of a half-seen ball).
    None if fewer than 6 free edge pixels remain.
    """
    edge = blob & ~cv2.erode(blob.astype(np.uint8), MORPH_KERNEL, borderType=cv2.BORDER_CONSTANT,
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
    hough: bool = True,
) -> BallEstimate:
    """Find the ball in a binary mask (and, optionally, its probability map).

    Args:
        mask: ``(H, W)`` bool, the ball class.
        prob: ``(H, W)`` float in [0, 1], the ball channel's softmax; None uses ``mask``.
        radius_px: expected apparent radius, pixels (see :func:`expected_radius_px`).
        occluder: ``(H, W)`` bool, pixels that can hide the ball (the arm), for the edge fit.
        partial_ratio: a blob smaller than this fraction of a whole disc is ``partial``.
        hough: also run the Hough transform (the paper's centre). False: ``uv_hough`` is the
            centroid and ``radius_hough`` the equal-area radius (a tracker needs neither).

    Returns:
        The :class:`BallEstimate`, pixels of the full frame.
    """
    min_area = max(4, int(0.1 * np.pi * radius_px**2))
    blob, stats = largest_blob(np.asarray(mask, bool), min_area, prob)
    if blob is None:
        return BallEstimate.missing()
    # work in a window around the blob: the same result, a fraction of the cost
    pad = int(np.ceil(radius_px)) + 4
    u0, v0 = max(0, stats[0] - pad), max(0, stats[1] - pad)
    u1, v1 = stats[0] + stats[2] + pad, stats[1] + stats[3] + pad
    offset = np.array([u0, v0], float)
    blob = blob[v0:v1, u0:u1]
    prob = None if prob is None else prob[v0:v1, u0:u1]
    occluder = None if occluder is None else occluder[v0:v1, u0:u1]
    fit = _ball_in_window(blob, prob, radius_px, occluder, partial_ratio, hough)
    return BallEstimate(True, fit.uv_hough + offset, fit.radius_hough, fit.uv_refined + offset,
                        fit.area_px, fit.partial)


def _ball_in_window(blob: np.ndarray, prob: np.ndarray | None, radius_px: float,
                    occluder: np.ndarray | None, partial_ratio: float, hough: bool = True) -> _WindowFit:
    """Hough, moments and (if partial) edge fit of ``blob`` ``(h, w)`` bool; see :func:`ball_from_mask`."""
    uv_h, r_h = _hough(blob, radius_px) if hough else (nan2(), float("nan"))
    region = cv2.dilate(blob.astype(np.uint8), MORPH_KERNEL, iterations=2).astype(bool)
    weights = (prob if prob is not None else blob).astype(float) * region
    uv_m, area = _moments(weights)
    partial = area < partial_ratio * np.pi * radius_px**2
    uv = uv_m
    if partial:
        fit = _edge_circle_fit(blob, occluder, radius_px, uv_m)
        if fit is not None and np.linalg.norm(fit - uv_m) < 2 * radius_px:
            uv = fit
    if not np.all(np.isfinite(uv_h)):
        uv_h = uv_m.copy()  # Hough found no circle: the paper's method falls back to the centroid
    if not hough:
        r_h = float(np.sqrt(area / np.pi))
    return _WindowFit(uv_h, r_h, uv, area, bool(partial))


def sphere_centre_uv(uv_silhouette: np.ndarray, z_world: float, radius_m: float, K: np.ndarray,
                     T_cam_world: np.ndarray, iterations: int = 3, camera: PinholeCamera | None = None
                     ) -> np.ndarray:
    """Pixel of a sphere's centre from the centre of its elliptical silhouette.

    A sphere whose centre direction is ``theta`` off the optical axis and which
    subtends a half-angle ``alpha`` has its silhouette between ``tan(theta -
    alpha)`` and ``tan(theta + alpha)`` (normalised image coordinates) along the
    radial line, so the ellipse's centre sits at their mean, a little farther
    out than ``tan(theta)``. Solved for ``theta`` by Newton steps, the sphere's
    centre constrained to the plane ``z = z_world``.

    Args:
        uv_silhouette: ``(2,)`` silhouette centre, pixels (NaN passes through).
        z_world: height of the sphere's centre, world metres.
        radius_m: sphere radius, metres.
        K: ``(3, 3)`` intrinsics.
        T_cam_world: ``(4, 4)`` world -> camera.
        iterations: Newton steps.
        camera: ``PinholeCamera(K, T_cam_world)`` if the caller has one (saves its set-up).

    Returns:
        ``(2,)`` pixel of the sphere's centre.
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
    cam = camera if camera is not None else PinholeCamera(K, T_cam_world)
    theta = np.arctan(rho_c)
    origin = cam.position_world
    for _ in range(iterations):
        xn_i = azimuth * np.tan(theta)
        uv_i = (K[0, 0] * xn_i[0] + K[0, 2], K[1, 1] * xn_i[1] + K[1, 2])
        d = cam.unproject(uv_i, z_world) - origin
        alpha = np.arcsin(min(radius_m / math.sqrt(d @ d), 0.99))  # np.linalg.norm's sum, less its overhead
        # numpy's tan and cos (not math's, which round otherwise) of both angles in one call
        both = np.array([theta + alpha, theta - alpha])
        t, c = np.tan(both), np.cos(both)
        g = 0.5 * (t[0] + t[1]) - rho_c
        dg = 0.5 * (1 / c[0] ** 2 + 1 / c[1] ** 2)
        theta -= g / dg
    xn_c = azimuth * np.tan(theta)
    return np.array([K[0, 0] * xn_c[0] + K[0, 2], K[1, 1] * xn_c[1] + K[1, 2]])
