"""The tracker's fast path: the window of the next frame to render and segment.

Once the track is locked and was measured in the last frame, only a small square around the
ball's predicted pixel needs to be seen: the next position from the state (a constant
velocity over one frame) projected through the full frame's camera. After a miss, or
before the first lock, the full frame is needed again (re-acquisition). rl's tracker mode
renders the window (``sim.render_window``), the track benchmark cuts it from the stored
frame (the same pixels: ``tests/sim/test_window_render.py``).
"""

from __future__ import annotations

import numpy as np

from kinematics.camera import PinholeCamera, clamp_window
from vision.tracking.types import TrackState
from vision.types import all_finite

__all__ = ["next_window"]


def next_window(state: TrackState | None, camera: PinholeCamera, window_px: int, fps: float
                ) -> tuple[int, int, int, int] | None:
    """The window ``(u0, v0, w, h)`` of the full frame for the next frame, or None for the full frame.

    Args:
        state: the tracker's state after the last frame (None: no frame yet).
        camera: the full frame's camera (its ``width`` and ``height`` set).
        window_px: the window's side (0: always the full frame).
        fps: the frame rate (one frame's step of the prediction).

    Returns:
        None when no window is asked for, the track is not locked, is lost, or had no
        measurement in the last frame, or the window would not fit the frame.
    """
    if (not window_px or state is None or state.regime == "none" or state.lost or not state.found
            or not all_finite(state.xyz)):
        return None
    w, h = camera.width, camera.height
    if w is None or h is None or window_px > min(w, h):
        return None
    nxt = np.asarray(state.xyz, float) + np.asarray(state.velocity, float) / fps
    return clamp_window(camera.project(nxt), (window_px, window_px), (w, h))
