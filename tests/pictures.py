"""What a written figure must be for a test to pass: an image that reads back, of a real size,
with something drawn on it (not one flat colour)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def assert_picture(path: Path, min_side: int = 64) -> np.ndarray:
    """``path`` read back (PNG; a GIF's first frame): at least ``min_side`` pixels a side and not
    blank. Returns the pixels."""
    path = Path(path)
    if path.suffix == ".gif":
        ok, image = cv2.VideoCapture(str(path)).read()
        assert ok, f"{path}: not a GIF that reads"
    else:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        assert image is not None, f"{path}: not an image that reads"
    assert min(image.shape[:2]) >= min_side, f"{path}: {image.shape[:2]} pixels"
    assert float(image.std()) > 1.0, f"{path}: blank"
    return image
