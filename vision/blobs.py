"""Blob selection in binary masks, shared by the ball and bucket fits.

Pixel coordinates follow OpenCV: pixel (u, v) = (column, row), and (0, 0) is the
*centre* of the top-left pixel, as in the dataset's ``K``.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["MORPH_KERNEL", "largest_blob", "nan2"]

MORPH_KERNEL = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
"""The 3x3 elliptical structuring element of every opening, erosion and dilation."""


def nan2() -> np.ndarray:
    """A fresh ``(2,)`` float64 of NaN: a pixel position that was not found."""
    return np.full(2, np.nan)


def largest_blob(mask: np.ndarray, min_area: int,
                 prob: np.ndarray | None = None) -> tuple[np.ndarray | None, np.ndarray]:
    """The best 8-connected blob of the opened ``mask`` and its stats row.

    Among blobs of at least ``min_area`` pixels: the one the network is surest of
    (highest peak of ``prob``), else the largest. A sphere-shaped distractor the
    network half-believes is a ball loses to the ball itself. The opening (which
    removes specks) is skipped when it would leave fewer than ``min_area`` pixels.

    Args:
        mask: ``(H, W)`` bool.
        min_area: smallest blob that counts, pixels.
        prob: ``(H, W)`` float in [0, 1], the class's probability; None ranks by area.

    Returns:
        The blob, ``(H, W)`` bool (None if no blob is large enough), and its
        ``cv2.connectedComponentsWithStats`` row ``(5,)`` int (left, top, width,
        height, area; the largest blob's if none is large enough, zeros if none).
    """
    m = mask.astype(np.uint8)
    opened = cv2.morphologyEx(m, cv2.MORPH_OPEN, MORPH_KERNEL)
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
