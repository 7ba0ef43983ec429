"""The camera from the scene: find the table's calibration markers, fit pose and focal length.

A rig bumped between episodes does not know its camera to the millimetre; it knows its nominal
camera, how far a bump may move it, and where its markers are painted. :func:`calibrate` reads
the markers (dark discs on white squares) in a frame or in windows of it, each near its nominal
projection, and fits the camera's pose and one focal length (``fx = fy``, the principal point
nominal) to them: ``cv2.solvePnP`` (IPPE, the markers are coplanar) from the nominal
intrinsics, then a Levenberg-Marquardt refinement of the rotation, the camera's centre and the
focal length with the rig's tolerances as weak priors, outliers dropped one at a time. With too
few markers it returns the nominal camera, flagged. Pure numpy and OpenCV: it is handed the
nominal camera and the markers' world positions, never the simulator's camera.

The markers are coplanar and seen almost face on, so the focal length and the camera's height
trade against each other (only their ratio shows in the table plane): the priors (the camera's
centre within ``position_sigma_m`` of nominal, the focal length within ``focal_sigma``) settle
the split, which matters only off the table plane.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["CalibrationConfig", "CameraFit", "calibrate", "find_markers", "fit_camera", "marker_boxes"]

Box = tuple[int, int, int, int]


@dataclass(frozen=True)
class CalibrationConfig:
    """How the markers are read and the camera fitted. Pixel figures scale with the image:
    they are given in disc radii (the disc's nominal radius in the image read)."""

    search_radii: float = 1.6
    """A disc is looked for this many disc radii around its nominal projection (the rig's
    tolerances move it by up to about one radius)."""
    min_contrast: float = 40.0
    """Least grey-level difference between a disc and its white square (0-255)."""
    area_range: tuple[float, float] = (0.6, 1.6)
    """A disc's dark area, as a fraction of its nominal area, outside which it is rejected
    (covered, merged with a dark neighbour)."""
    min_markers: int = 6
    """Fewer markers found (or left after the outliers): the nominal camera, flagged."""
    outlier_radii: float = 0.08
    """A marker whose residual exceeds this many disc radii, and 4 robust sigmas, is dropped."""
    position_sigma_m: float = 0.005
    """Prior: the camera's centre lies within about this of its nominal place, per axis, metres."""
    focal_sigma: float = 0.015
    """Prior: the focal length lies within about this fraction of its nominal value."""
    rotation_sigma_rad: float = 0.02
    """Prior: the camera's rotation lies within about this of its nominal one, radians."""
    pixel_sigma_radii: float = 0.03
    """The markers' centroid noise, disc radii (weighs the pixels against the priors)."""
    iterations: int = 8
    """Levenberg-Marquardt iterations per fit."""


@dataclass(frozen=True)
class CameraFit:
    """One calibration.

    Attributes:
        K: ``(3, 3)`` intrinsics of the image the markers were read in (the nominal ones with
            the fitted ``fx = fy``).
        T_cam_world: ``(4, 4)`` OpenCV extrinsics, world -> camera.
        focal_px: the fitted focal length, pixels of that image.
        rms_px: RMS reprojection residual over the markers used, pixels.
        found: ``(N,)`` bool, the markers read in the image.
        used: ``(N,)`` bool, those the fit kept (found and not outliers).
        calibrated: False: too few markers, ``K`` and ``T_cam_world`` are the nominal ones.
    """

    K: np.ndarray
    T_cam_world: np.ndarray
    focal_px: float
    rms_px: float
    found: np.ndarray
    used: np.ndarray
    calibrated: bool


def _disc_radius_px(K: np.ndarray, T_cam_world: np.ndarray, xyz: np.ndarray, radius_m: float) -> np.ndarray:
    depth = xyz @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    return K[0, 0] * radius_m / depth[:, 2]


def _project(K: np.ndarray, R: np.ndarray, C: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    p = (xyz - C) @ R.T
    return K[:2, :2] @ (p[:, :2] / p[:, 2:3]).T + K[:2, 2:3]


def _search_half(r_px: float, cfg: CalibrationConfig) -> int:
    """Half side of a marker's search square, pixels: its search, the disc and the white ring."""
    return int(np.ceil(r_px * (cfg.search_radii + 1.5) + 1.0))


def marker_boxes(K: np.ndarray, T_cam_world: np.ndarray, markers_xyz_world: np.ndarray, disc_radius_m: float,
                 image_size: tuple[int, int], config: CalibrationConfig | None = None) -> list[Box]:
    """The window ``(u0, v0, w, h)`` each marker is searched in (cut to the image), from the camera
    ``K``, ``T_cam_world`` (the nominal one, or a first calibration's): a region of interest to
    render or read per marker."""
    cfg = config or CalibrationConfig()
    xyz = np.asarray(markers_xyz_world, dtype=float).reshape(-1, 3)
    uv = _project(K, T_cam_world[:3, :3], -T_cam_world[:3, :3].T @ T_cam_world[:3, 3], xyz).T
    half = _search_half(float(np.median(_disc_radius_px(K, T_cam_world, xyz, disc_radius_m))), cfg)
    W, H = image_size
    boxes = []
    for a, b in np.round(uv).astype(int) - half:
        u0, v0, u1, v1 = max(a, 0), max(b, 0), min(a + 2 * half + 1, W), min(b + 2 * half + 1, H)
        boxes.append((int(u0), int(v0), int(max(u1 - u0, 0)), int(max(v1 - v0, 0))))
    return boxes


def _crops(windows: Sequence[tuple[np.ndarray, Box]], uv: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray]:
    """A ``(2 half + 1)``-pixel square of grey levels about each ``uv`` ``(N, 2)``, cut from the
    window that holds most of it (padded by its edge pixels where the image ends), and each
    square's top-left pixel in the image. A marker no window touches gets a flat square."""
    side = 2 * half + 1
    greys = [(np.asarray(rgb, dtype=np.float32).sum(axis=-1) * np.float32(1 / 3), box) for rgb, box in windows]
    crops = np.zeros((len(uv), side, side), dtype=np.float32)
    corner = np.round(uv).astype(int) - half
    for i, (a, b) in enumerate(corner):
        best, overlap = None, 0
        for grey, (u0, v0, w, h) in greys:
            ov = max(min(a + side, u0 + w) - max(a, u0), 0) * max(min(b + side, v0 + h) - max(b, v0), 0)
            if ov > overlap:
                best, overlap = (grey, u0, v0), ov
        if best is not None:
            grey, u0, v0 = best
            rows = np.clip(np.arange(b, b + side) - v0, 0, grey.shape[0] - 1)
            cols = np.clip(np.arange(a, a + side) - u0, 0, grey.shape[1] - 1)
            crops[i] = grey[np.ix_(rows, cols)]
    return crops, corner


def find_markers(windows: Sequence[tuple[np.ndarray, Box]], K: np.ndarray, T_cam_world: np.ndarray,
                 markers_xyz_world: np.ndarray, disc_radius_m: float,
                 config: CalibrationConfig | None = None) -> np.ndarray:
    """Each marker's disc centre ``(N, 2)`` in pixels of the image ``K`` describes; NaN where
    it is not a clean dark disc on a light square near its nominal place.

    Each marker's search square is thresholded half-way between its dark and light levels; the
    dark blob nearest the nominal projection, of about the disc's area, round, not cut by the
    square's edge and ringed by light pixels all round, is the disc, and its intensity-weighted
    centroid (an anti-aliased edge pixel counts by its coverage) its centre.

    Args:
        windows: ``(rgb, box)`` pairs: ``(h, w, 3)`` uint8 pixels of the image's window
            ``box = (u0, v0, w, h)`` (the whole frame: ``(0, 0, W, H)``). A marker is read in
            the window that holds most of its search square.
        K: ``(3, 3)`` intrinsics of the image, T_cam_world: ``(4, 4)`` pose: the camera the
            markers are looked for through (the nominal one, or a first calibration's).
        markers_xyz_world: ``(N, 3)`` the discs' centres, world, metres.
        disc_radius_m: the discs' radius, metres.
    """
    cfg = config or CalibrationConfig()
    xyz = np.asarray(markers_xyz_world, dtype=float).reshape(-1, 3)
    R, t = T_cam_world[:3, :3], T_cam_world[:3, 3]
    uv = _project(K, R, -R.T @ t, xyz).T
    r = float(np.median(_disc_radius_px(K, T_cam_world, xyz, disc_radius_m)))
    half = _search_half(r, cfg)
    side = 2 * half + 1
    crops, corner = _crops(windows, uv, half)
    n = len(xyz)
    flat = crops.reshape(n, -1)
    k90 = int(0.9 * (flat.shape[1] - 1))
    light, dark = np.partition(flat, k90, axis=1)[:, k90], flat.min(axis=1)
    threshold = 0.5 * (light + dark)
    # every square's dark pixels side by side, a light column between: one labelling for all
    mosaic = np.zeros((side, n * (side + 1)), dtype=np.uint8)
    mosaic.reshape(side, n, side + 1)[:, :, :side] = (crops < threshold[:, None, None]).transpose(1, 0, 2)
    _, _, stats, centroids = cv2.connectedComponentsWithStats(mosaic, connectivity=4)
    x, y, w, h, a = stats[1:].T
    owner = x // (side + 1)
    x, cu, cv = x - owner * (side + 1), centroids[1:, 0] - owner * (side + 1), centroids[1:, 1]
    area = np.pi * r * r
    uv0 = uv - corner
    dist = np.hypot(cu - uv0[owner, 0], cv - uv0[owner, 1])
    disc_like = ((dist <= cfg.search_radii * r) & (a >= cfg.area_range[0] * area) & (a <= cfg.area_range[1] * area)
                 & (x > 0) & (y > 0) & (x + w < side) & (y + h < side)
                 & (np.maximum(w, h) <= 1.5 * np.minimum(w, h) + 1) & (light - dark >= cfg.min_contrast)[owner])
    best = np.full(n, -1)
    best_dist = np.full(n, np.inf)
    for j in np.flatnonzero(disc_like):  # the nearest disc-like blob of each square
        if dist[j] < best_dist[owner[j]]:
            best[owner[j]], best_dist[owner[j]] = j, dist[j]
    out = np.full((n, 2), np.nan)
    ok = best >= 0
    if not ok.any():
        return out
    c = np.column_stack([cu, cv])[best[ok]]
    g = crops[ok]
    coords = np.arange(side, dtype=np.float32)
    d2 = (coords[None, None, :] - c[:, 0, None, None]) ** 2 + (coords[None, :, None] - c[:, 1, None, None]) ** 2
    ring = (d2 > (r + 1.0) ** 2) & (d2 < (1.45 * r) ** 2)
    ring_min = np.where(ring, g, np.inf).min(axis=(1, 2))
    ring_light = np.where(ring, g, 0.0).sum(axis=(1, 2)) / np.maximum(ring.sum(axis=(1, 2)), 1)
    weight = np.clip((ring_light[:, None, None] - g) / (ring_light - dark[ok])[:, None, None], 0.0, 1.0)
    weight *= d2 < (r + 1.0) ** 2
    total = weight.sum(axis=(1, 2))
    centre = np.column_stack([(weight * coords[None, None, :]).sum(axis=(1, 2)),
                              (weight * coords[None, :, None]).sum(axis=(1, 2))]) / total[:, None]
    clean = ring_min >= threshold[ok]
    rows = np.flatnonzero(ok)[clean]
    out[rows] = centre[clean] + corner[rows]
    return out


def _skew(p: np.ndarray) -> np.ndarray:
    z = np.zeros(len(p))
    return np.stack([np.stack([z, -p[:, 2], p[:, 1]], -1), np.stack([p[:, 2], z, -p[:, 0]], -1),
                     np.stack([-p[:, 1], p[:, 0], z], -1)], 1)


def _refine(uv: np.ndarray, xyz: np.ndarray, K0: np.ndarray, R: np.ndarray, C: np.ndarray, f: float,
            R0: np.ndarray, C0: np.ndarray, sigma_px: float, cfg: CalibrationConfig
            ) -> tuple[np.ndarray, np.ndarray, float]:
    """Levenberg-Marquardt on (rotation increment, camera centre, focal length) with the priors,
    the reprojection residuals in pixels, the priors weighed in pixels of ``sigma_px``."""
    c, f0 = K0[:2, 2], K0[0, 0]
    w_prior = np.concatenate([np.full(3, sigma_px / cfg.rotation_sigma_rad),
                              np.full(3, sigma_px / cfg.position_sigma_m), [sigma_px / (cfg.focal_sigma * f0)]])
    J = np.zeros((2 * len(xyz) + 7, 7))
    J[2 * len(xyz):] = np.diag(w_prior)

    def residuals(R: np.ndarray, C: np.ndarray, f: float) -> tuple[np.ndarray, np.ndarray]:
        p = (xyz - C) @ R.T
        prior = np.concatenate([cv2.Rodrigues(R @ R0.T)[0].ravel(), C - C0, [f - f0]])
        return np.concatenate([(f * p[:, :2] / p[:, 2:3] + c - uv).ravel(), w_prior * prior]), p

    lam = 1e-4
    r, p = residuals(R, C, f)
    cost = float(r @ r)
    for _ in range(cfg.iterations):
        z = p[:, 2:3]
        q = p[:, :2] / z  # normalised image coordinates
        # d(pixel)/d(p_cam) is f/z [[1, 0, -qx], [0, 1, -qy]]; p_cam moves by -[p]x dw and by -R dC
        du_dp = np.concatenate([np.broadcast_to(np.eye(2), (len(p), 2, 2)), -q[:, :, None]], axis=2) * (f / z)[:, :, None]
        J_rot = np.cross(p[:, None, :], du_dp)  # du_dp @ -[p]x, row by row: p x a
        block = np.concatenate([J_rot, du_dp @ -R, q[:, :, None]], axis=2)
        J[:2 * len(p)] = block.reshape(-1, 7)
        A, g = J.T @ J, J.T @ r
        while True:
            step = -np.linalg.solve(A + lam * np.diag(np.diag(A)), g)
            R1, C1, f1 = cv2.Rodrigues(step[:3])[0] @ R, C + step[3:6], f + step[6]
            r1, p1 = residuals(R1, C1, f1)
            cost1 = float(r1 @ r1)
            if cost1 <= cost or lam > 1e4:
                break
            lam *= 10.0
        if cost1 > cost:
            break
        converged = cost - cost1 <= 1e-9 * cost + 1e-12
        R, C, f, r, p, cost, lam = R1, C1, f1, r1, p1, cost1, max(lam * 0.1, 1e-7)
        if converged:
            break
    return R, C, f


def fit_camera(uv: np.ndarray, K: np.ndarray, T_cam_world: np.ndarray, markers_xyz_world: np.ndarray,
               disc_radius_m: float, config: CalibrationConfig | None = None,
               guess: tuple[np.ndarray, np.ndarray] | None = None) -> CameraFit:
    """Fit pose and focal length to the markers read at ``uv`` ``(N, 2)`` (NaN: not found).

    Args:
        uv: the discs' centres, pixels of the image ``K`` describes.
        K: ``(3, 3)`` nominal intrinsics. T_cam_world: ``(4, 4)`` nominal pose (the start and the prior).
        markers_xyz_world: ``(N, 3)`` the discs' centres, world, metres.
        disc_radius_m: their radius (the pixel thresholds are in disc radii).
        guess: ``(K, T_cam_world)`` to start from (a first calibration's) instead of
            ``cv2.solvePnP``'s; the priors stay on the nominal camera.
    """
    cfg = config or CalibrationConfig()
    K, T0 = np.asarray(K, dtype=float), np.asarray(T_cam_world, dtype=float)
    xyz = np.asarray(markers_xyz_world, dtype=float).reshape(-1, 3)
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    found = np.all(np.isfinite(uv), axis=1)
    nominal = CameraFit(K.copy(), T0.copy(), float(K[0, 0]), float("nan"), found, np.zeros_like(found), False)
    if found.sum() < max(cfg.min_markers, 4):
        return nominal
    R0, C0 = T0[:3, :3], -T0[:3, :3].T @ T0[:3, 3]
    r_px = float(np.median(_disc_radius_px(K, T0, xyz, disc_radius_m)))
    sigma = cfg.pixel_sigma_radii * r_px
    used = found.copy()
    if guess is not None:
        Kg, Tg = (np.asarray(g, dtype=float) for g in guess)
        R, C, f = Tg[:3, :3], -Tg[:3, :3].T @ Tg[:3, 3], float(Kg[0, 0])
    else:
        ok, rvec, tvec = cv2.solvePnP(xyz[used], uv[used], K, None, flags=cv2.SOLVEPNP_IPPE)
        R, f = (cv2.Rodrigues(rvec)[0] if ok else R0), float(K[0, 0])
        C = -R.T @ tvec.ravel() if ok else C0
        if not ok or np.linalg.norm(C - C0) > 10 * cfg.position_sigma_m:  # a wild start: begin at nominal
            R, C = R0, C0
    while True:
        R, C, f = _refine(uv[used], xyz[used], K, R, C, f, R0, C0, sigma, cfg)
        Kf = K.copy()
        Kf[0, 0] = Kf[1, 1] = f
        err = np.full(len(xyz), np.inf)
        err[used] = np.linalg.norm(_project(Kf, R, C, xyz[used]).T - uv[used], axis=1)
        worst = int(np.argmax(np.where(used, err, -1.0)))
        limit = max(cfg.outlier_radii * r_px, 4.0 * 1.4826 * float(np.median(err[used])))
        if err[worst] <= limit:
            break
        used[worst] = False
        if used.sum() < cfg.min_markers:
            return CameraFit(K.copy(), T0.copy(), float(K[0, 0]), float("nan"), found, np.zeros_like(found), False)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ C
    rms = float(np.sqrt(np.mean(err[used] ** 2)))
    return CameraFit(Kf, T, f, rms, found, used, True)


def calibrate(windows: Sequence[tuple[np.ndarray, Box]], K: np.ndarray, T_cam_world: np.ndarray,
              markers_xyz_world: np.ndarray, disc_radius_m: float, config: CalibrationConfig | None = None,
              guess: tuple[np.ndarray, np.ndarray] | None = None) -> CameraFit:
    """The camera from the markers in ``windows`` (:func:`find_markers`, then :func:`fit_camera`).

    Args:
        windows: ``(rgb, box)`` pairs of the image (:func:`find_markers`).
        K: ``(3, 3)`` the nominal intrinsics of the image. T_cam_world: ``(4, 4)`` the nominal pose.
        markers_xyz_world: ``(N, 3)`` the discs' centres, world, metres.
        disc_radius_m: their radius, metres.
        config: how to read and fit.
        guess: ``(K, T_cam_world)`` of a first calibration: the markers are looked for through it
            and the fit starts from it (the priors stay on the nominal camera).

    Raises:
        ValueError: no markers, or a window that is not ``(h, w, 3)`` of its box's size.
    """
    xyz = np.asarray(markers_xyz_world, dtype=float).reshape(-1, 3)
    if len(xyz) == 0:
        raise ValueError("calibrate: no markers (markers_xyz_world is empty): use a level with markers, e.g. aim")
    for rgb, (_, _, w, h) in windows:
        if np.shape(rgb) != (h, w, 3):
            raise ValueError(f"calibrate: a window of shape {np.shape(rgb)} for a {w}x{h} box: pass (h, w, 3) RGB")
    K_look, T_look = guess if guess is not None else (K, T_cam_world)
    uv = find_markers(windows, np.asarray(K_look, float), np.asarray(T_look, float), xyz, disc_radius_m, config)
    return fit_camera(uv, K, T_cam_world, xyz, disc_radius_m, config, guess)
