"""Which bodies a window of the camera can see: bounding spheres against a pixel box.

A renderer that pays for every shape it is given (TinyRenderer does, on screen or not) can
leave out the shapes whose bounding sphere cannot reach the window. The test is conservative:
a sphere is dropped only when the box of its projection misses the window by a margin.
"""

from __future__ import annotations

import numpy as np

__all__ = ["spheres_in_window"]


def spheres_in_window(centre_world: np.ndarray, radius_m: np.ndarray, K: np.ndarray, T_cam_world: np.ndarray,
                      box: tuple[int, int, int, int], near_m: float, margin_px: float = 2.0) -> np.ndarray:
    """Which spheres may cover a pixel of the window ``box = (u0, v0, w, h)``.

    The projection of a sphere lies inside the image box of ``(x +- r) / (z +- r)`` (camera
    frame), so a sphere whose box misses the window by more than ``margin_px`` covers none of
    its pixels. A sphere that reaches the near plane, or whose radius is infinite, is kept.

    Args:
        centre_world: ``(n, 3)`` centres, world, metres.
        radius_m: ``(n,)`` radii, metres.
        K: ``(3, 3)`` the full frame's intrinsics (``box`` is in its pixels).
        T_cam_world: ``(4, 4)`` world -> camera (OpenCV: z forward).
        box: the window, pixels of the full frame.
        near_m: the near clipping plane, metres.
        margin_px: slack around the window, pixels.

    Returns:
        ``(n,)`` bool: True where the sphere may be seen.
    """
    T = np.asarray(T_cam_world, dtype=float)
    p = np.asarray(centre_world, dtype=float) @ T[:3, :3].T + T[:3, 3]
    radius = np.asarray(radius_m, dtype=float)
    finite = np.isfinite(radius)
    r = np.where(finite, radius, 0.0)[:, None]
    z_near, z_far = np.maximum(p[:, 2:3] - r, near_m), p[:, 2:3] + r
    # over the sphere's box, x / z is least at x - r over the nearer or farther depth, greatest at x + r
    lo = np.minimum((p[:, :2] - r) / z_near, (p[:, :2] - r) / z_far) * K[[0, 1], [0, 1]] + K[[0, 1], [2, 2]]
    hi = np.maximum((p[:, :2] + r) / z_near, (p[:, :2] + r) / z_far) * K[[0, 1], [0, 1]] + K[[0, 1], [2, 2]]
    start = np.array([box[0], box[1]], dtype=float) - 0.5 - margin_px
    end = start + [box[2], box[3]] + 2 * margin_px
    seen = np.all((hi >= start) & (lo <= end), axis=1)
    return seen | (p[:, 2] - r[:, 0] <= near_m) | ~finite
