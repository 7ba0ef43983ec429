"""Pictures of the world: coloured masks, the arm drawn from FK, a side view."""

from __future__ import annotations

import numpy as np

from kinematics import ArmConfig, CameraConfig, forward
from sim.camera import render
from sim.world import World

__all__ = ["CLASS_COLORS", "colorize_mask", "draw_arm", "side_view"]

CLASS_COLORS = np.array(
    [[0, 0, 0], [140, 105, 75], [200, 200, 205], [255, 110, 30], [40, 90, 220], [60, 200, 90]], dtype=np.uint8
)
"""RGB colour of each class id (background, table, arm, ball, bucket, obstacle)."""


def colorize_mask(mask: np.ndarray) -> np.ndarray:
    """Class-id mask ``(H, W)`` uint8 -> ``(H, W, 3)`` uint8 RGB picture."""
    return CLASS_COLORS[np.clip(mask, 0, len(CLASS_COLORS) - 1)]


def draw_arm(ax, q_rad: np.ndarray, arm: ArmConfig, plane: str = "xz", **kwargs) -> None:
    """Draw the arm's links from forward kinematics on a matplotlib axis.

    Args:
        ax: a matplotlib ``Axes``.
        q_rad: ``(4,)`` joint angles, radians.
        arm: the arm's DH config.
        plane: ``"xz"`` (side view) or ``"xy"`` (top view).
        **kwargs: passed to ``ax.plot``.
    """
    frames = forward(np.asarray(q_rad, dtype=float), arm).frames
    pts = frames[:, :3, 3]
    i, j = {"xz": (0, 2), "xy": (0, 1)}[plane]
    style = {"marker": "o", "lw": 3, "color": "0.3"} | kwargs
    ax.plot(pts[:, i], pts[:, j], **style)
    ax.plot(pts[-1, i], pts[-1, j], "o", color="tab:brown", ms=9)


def side_view(world: World, size: int = 256) -> np.ndarray:
    """A perspective RGB picture ``(size, size, 3)`` of the scene from the front-left."""
    cam = CameraConfig(
        eye_xyz=(0.55, -1.7, 0.75), target_xyz=(0.5, 0.0, 0.0), up_xyz=(0.0, 0.0, 1.0),
        fov_deg=45.0, width=size, height=size,
    )
    return render(world, cam).rgb
