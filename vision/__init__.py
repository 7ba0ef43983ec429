"""Segmentation, centroids and the frozen Detector (the ResNet18-UNet pipeline).

``vision.types`` (Detection, DetectorProtocol) is the contract with :mod:`rl`;
it and this package import no torch. :class:`Detector` is imported on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from vision.types import Detection, DetectorProtocol

if TYPE_CHECKING:
    from vision.detector import Detector

__all__ = ["Detection", "Detector", "DetectorProtocol"]


def __getattr__(name: str) -> Any:
    if name == "Detector":
        from vision.detector import Detector

        return Detector
    raise AttributeError(f"module 'vision' has no attribute {name!r}")
