"""A contact sheet of a dataset: frames with their masks overlaid and true centres marked."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from armstrike import atomic_path
from datagen.render import iter_frames
from sim.viz import colorize_mask

__all__ = ["contact_sheet"]



def contact_sheet(root: Path, out: Path, count: int = 16, columns: int = 4, scale: int = 2,
                  alpha: float = 0.45) -> Path:
    """Write a grid of the first ``count`` frames of dataset ``root`` to ``out`` (PNG).

    Each cell shows the RGB frame with its class mask blended in, a cyan cross on
    the ball's true pixel centre and a yellow cross on the bucket rim's centre.
    """
    cells = []
    for meta in iter_frames(root):
        if len(cells) == count:
            break
        rgb = cv2.imread(str(root / meta["rgb"]), cv2.IMREAD_COLOR)[..., ::-1]
        mask = cv2.imread(str(root / meta["mask"]), cv2.IMREAD_UNCHANGED)
        blend = (rgb * (1 - alpha) + colorize_mask(mask) * alpha).astype(np.uint8)
        big = cv2.resize(blend, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        for key, colour in (("ball_uv_px", (0, 255, 255)), ("bucket_uv_px", (255, 255, 0))):
            u, v = (np.asarray(meta[key]) + 0.5) * scale
            cv2.drawMarker(big, (int(round(u)), int(round(v))), colour, cv2.MARKER_CROSS, 4 * scale, 1)
        cv2.putText(big, str(meta["index"]), (3, 12), cv2.FONT_HERSHEY_PLAIN, 0.9, (255, 255, 255), 1)
        cells.append(big)
    if not cells:
        raise ValueError(f"{root} has no frames")
    h, w = cells[0].shape[:2]
    rows = -(-len(cells) // columns)
    sheet = np.zeros((rows * h, columns * w, 3), np.uint8)
    for i, cell in enumerate(cells):
        r, c = divmod(i, columns)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = cell
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        cv2.imwrite(str(tmp), sheet[..., ::-1])
    return out
