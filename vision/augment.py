"""Training augmentation (albumentations 2.x, ``strict=True``): photometric, plus a mirror.

Only transforms that keep the class mask exactly right are used geometrically
(a left-right flip: the scene is symmetric in y). ``strict=True`` makes an
outdated argument name an error instead of a silently ignored default.
"""

from __future__ import annotations

import os

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import albumentations as A  # noqa: E402

__all__ = ["train_transform"]


def train_transform(seed: int, strength: float = 1.0) -> A.Compose:
    """The training pipeline for ``(H, W, 3)`` uint8 images and their masks.

    Args:
        seed: seeds the pipeline (reset each epoch for exact resumes).
        strength: probability scale of the photometric transforms, 0 to 1.
    """
    p = float(min(max(strength, 0.0), 1.0))
    return A.Compose(
        [
            A.HorizontalFlip(p=0.5),
            A.ColorJitter(brightness=(0.75, 1.25), contrast=(0.75, 1.25), saturation=(0.7, 1.3),
                          hue=(-0.05, 0.05), p=0.6 * p),
            A.RandomGamma(gamma_limit=(75, 135), p=0.3 * p),
            A.RandomShadow(shadow_roi=(0.0, 0.0, 1.0, 1.0), num_shadows_limit=(1, 2),
                           shadow_dimension=5, shadow_intensity_range=(0.2, 0.5), p=0.15 * p),
            A.GaussNoise(std_range=(0.01, 0.05), p=0.25 * p),
            A.GaussianBlur(blur_limit=(3, 3), sigma_limit=(0.2, 0.7), p=0.1 * p),
            A.ImageCompression(compression_type="jpeg", quality_range=(60, 95), p=0.15 * p),
        ],
        strict=True,
        seed=seed,
    )
