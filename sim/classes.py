"""Class names and ids of the segmentation masks (the dataset format's contract)."""

from __future__ import annotations

from typing import Any

__all__ = ["BASE_CLASS_NAMES", "CLASS_IDS", "CLASS_NAMES", "class_names_of"]

CLASS_NAMES: tuple[str, ...] = ("background", "table", "arm", "ball", "bucket", "obstacle")
"""Class names; a name's index is its id in every mask."""
CLASS_IDS: dict[str, int] = {name: i for i, name in enumerate(CLASS_NAMES)}
"""Class id of each name: background 0, table 1, arm 2, ball 3, bucket 4, obstacle 5."""
BASE_CLASS_NAMES: tuple[str, ...] = CLASS_NAMES[:5]
"""The classes of a world without obstacle posts (every level but ``obstacles``)."""


def class_names_of(scene: Any) -> tuple[str, ...]:
    """The classes a world's masks can hold: all of them where it has obstacle posts
    (``scene.obstacles``), else the first five, so that a dataset of such a world lists the
    classes it always did and a five-class checkpoint reads it."""
    return CLASS_NAMES if getattr(scene, "obstacles", None) is not None else BASE_CLASS_NAMES
