"""Segmentation, centroids and the frozen Detector (the ResNet18-UNet pipeline).

``vision.types`` (Detection, DetectorProtocol) is the contract with :mod:`rl`.
"""

from vision.types import Detection, DetectorProtocol

__all__ = ["Detection", "DetectorProtocol"]
