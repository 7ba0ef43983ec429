"""Class names and ids of the segmentation masks (the dataset format's contract)."""

from __future__ import annotations

__all__ = ["CLASS_IDS", "CLASS_NAMES"]

CLASS_NAMES: tuple[str, ...] = ("background", "table", "arm", "ball", "bucket")
"""Class names; a name's index is its id in every mask."""
CLASS_IDS: dict[str, int] = {name: i for i, name in enumerate(CLASS_NAMES)}
"""Class id of each name: background 0, table 1, arm 2, ball 3, bucket 4."""
