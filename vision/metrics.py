"""Segmentation metrics in smp's two steps: ``get_stats`` (tp, fp, fn, tn) then ``iou_score``."""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["IoUAccumulator"]


class IoUAccumulator:
    """Sums per-class tp/fp/fn/tn over batches; :meth:`per_class_iou` over the whole set."""

    def __init__(self, num_classes: int) -> None:
        self.num_classes = num_classes
        self.stats = torch.zeros(4, num_classes, dtype=torch.long)

    def update(self, pred: torch.Tensor, target: torch.Tensor) -> None:
        """``pred``, ``target``: ``(N, H, W)`` class ids."""
        import segmentation_models_pytorch as smp

        tp, fp, fn, tn = smp.metrics.get_stats(
            pred.long().cpu(), target.long().cpu(), mode="multiclass", num_classes=self.num_classes
        )
        self.stats += torch.stack([tp.sum(0), fp.sum(0), fn.sum(0), tn.sum(0)])

    def per_class_iou(self) -> np.ndarray:
        """``(C,)`` IoU per class over everything seen (micro within each class)."""
        import segmentation_models_pytorch as smp

        tp, fp, fn, tn = (s[None] for s in self.stats)
        iou = smp.metrics.iou_score(tp, fp, fn, tn, reduction="none", zero_division=1.0)
        return iou[0].double().numpy()

    def miou(self) -> float:
        """Mean of :meth:`per_class_iou` over the classes."""
        return float(self.per_class_iou().mean())
