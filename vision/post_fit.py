"""Obstacle posts from a class mask: each blob's top disc, its centre and radius in the world.

A post is an upright cylinder whose top is a horizontal disc at a known height. Seen from
above, its silhouette is the top disc, the base disc (further from the camera, so smaller and
nearer the camera's nadir) and the wall between them. On the plane of the top every outline
pixel's corners are back-projected to, the silhouette is the hull of the top disc (centre
``c``, radius ``R``) and of the base disc as that plane sees it: scaled about the camera's
foot ``e`` by ``s = (h_eye - z_top) / (h_eye - z_base) < 1``. Along the direction ``u`` from
``e`` to the blob, the hull reaches ``|c - e| + R`` (the top disc's far edge); across it its
width is ``2 R`` (the larger disc's). Both are exact for the hull, so the fit is two extents,
measured over the outline pixels' centres and widened by half a pixel on each side (a pixel is
labelled where its centre is covered, so the outline lies on average half a pixel beyond).
"""

from __future__ import annotations

import cv2
import numpy as np

from kinematics.camera import PinholeCamera

__all__ = ["post_errors", "posts_from_mask"]

def posts_from_mask(mask: np.ndarray, cam: PinholeCamera, z_top: float, min_pixels: int = 6,
                    max_posts: int = 8) -> list[tuple[float, float, float]]:
    """The posts of a boolean obstacle mask ``(H, W)``: ``(x, y, radius)`` of each top disc,
    metres, world (the disc at ``z = z_top``), largest blob first.

    Blobs under ``min_pixels`` are dropped (stray labels); at most ``max_posts`` are kept.
    Two posts whose silhouettes touch are one blob, fitted as one: the level keeps them apart.
    """
    if not mask.any():
        return []
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    order = sorted(range(1, n), key=lambda k: -int(stats[k, cv2.CC_STAT_AREA]))
    eye = cam.position_world[:2]
    out = []
    for k in order[:max_posts]:
        if stats[k, cv2.CC_STAT_AREA] < min_pixels:
            break
        blob = (labels == k).astype(np.uint8)
        contours, _ = cv2.findContours(blob, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        uv = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(float)
        xy = cam.unproject_to_plane(uv, z_top)[:, :2]
        step = cam.unproject_to_plane(uv[:1] + [[1.0, 0.0]], z_top)[0, :2] - xy[0]
        half_px = 0.5 * float(np.hypot(*step))  # half a pixel on the top's plane, metres
        away = xy.mean(0) - eye
        norm = float(np.hypot(*away))
        u = away / norm if norm > 1e-9 else np.array([1.0, 0.0])
        v = np.array([-u[1], u[0]])
        along, across = (xy - eye) @ u, (xy - eye) @ v
        radius = 0.5 * float(across.max() - across.min()) + half_px
        centre = eye + u * (float(along.max()) + half_px - radius) + v * 0.5 * float(across.max() + across.min())
        if np.all(np.isfinite(centre)) and np.isfinite(radius):
            out.append((float(centre[0]), float(centre[1]), radius))
    return out


def post_errors(found: tuple[tuple[float, float, float], ...], truth: list[tuple[float, float, float]],
                match_m: float = 0.02) -> tuple[list[tuple[float, float]], int]:
    """Each true post ``(x, y, radius)`` against the nearest found one within ``match_m``:
    ``(position error, radius error)`` in millimetres for the matched ones, and how many found
    posts match none (false posts)."""
    errors, used = [], set()
    for x, y, r in truth:
        d = [np.hypot(fx - x, fy - y) if k not in used else np.inf for k, (fx, fy, _) in enumerate(found)]
        if d and min(d) <= match_m:
            k = int(np.argmin(d))
            used.add(k)
            errors.append((1000 * d[k], 1000 * (found[k][2] - r)))
    return errors, len(found) - len(used)
