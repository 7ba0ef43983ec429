"""Dice plus focal loss: the ball is about half a percent of the pixels."""

from __future__ import annotations

import torch

__all__ = ["DiceFocalLoss"]


class DiceFocalLoss(torch.nn.Module):
    """``dice_weight * Dice + focal_weight * Focal`` over the 5 classes (smp's losses).

    Args:
        dice_weight: weight of the multiclass soft Dice loss.
        focal_weight: weight of the focal loss (gamma 2).
    """

    def __init__(self, dice_weight: float = 1.0, focal_weight: float = 1.0) -> None:
        super().__init__()
        from segmentation_models_pytorch.losses import DiceLoss, FocalLoss

        self.dice = DiceLoss(mode="multiclass", from_logits=True)
        self.focal = FocalLoss(mode="multiclass", gamma=2.0)
        self.dice_weight, self.focal_weight = dice_weight, focal_weight

    def forward(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """``logits`` ``(N, C, H, W)`` float, ``target`` ``(N, H, W)`` int64 -> scalar."""
        logits = logits.float()
        return self.dice_weight * self.dice(logits, target) + self.focal_weight * self.focal(logits, target)
