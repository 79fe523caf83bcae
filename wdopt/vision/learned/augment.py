"""Augmentation of image + mask batches with kornia (GPU-able, differentiable).

Colour jitter stands in for the field's changing light; flips, rotation, scale/translation and
perspective for the camera's pose. The geometric transforms move image and mask together (the
mask resampled nearest-neighbour); the colour ones touch the image only. Pixels that a transform
brings in from outside the crop get the label :data:`IGNORE` so the loss skips them.

Randomness comes from torch's global generator: seed it (``torch.manual_seed``) to repeat a run.
"""

from __future__ import annotations

import kornia.augmentation as K  # noqa: N812 (kornia convention)
import torch

IGNORE = -1


def make_augmentation(
    *,
    rotation_deg: float = 180.0,
    scale: tuple[float, float] = (0.8, 1.25),
    perspective: float = 0.25,
    jitter: float = 0.25,
) -> K.AugmentationSequential:
    """Return the augmentation pipeline, applied as ``aug(images, masks)``.

    Args:
        rotation_deg: rotations are drawn from +-rotation_deg (a top-down camera: any heading).
        scale: range of the zoom factor (camera height changes).
        perspective: kornia's distortion scale (camera tilt).
        jitter: brightness/contrast/saturation jitter; hue gets a fifth of it.
    """
    return K.AugmentationSequential(
        K.ColorJiggle(jitter, jitter, jitter, jitter / 5.0, p=0.9),
        K.RandomHorizontalFlip(),
        K.RandomVerticalFlip(),
        K.RandomAffine(degrees=rotation_deg, translate=(0.05, 0.05), scale=scale, p=0.9),
        K.RandomPerspective(distortion_scale=perspective, p=0.3),
        data_keys=["input", "mask"],
    )


def augment_batch(
    aug: K.AugmentationSequential, images: torch.Tensor, labels: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Augment ``images`` (B, C, H, W) float in 0..1 and ``labels`` (B, H, W) int64 together.

    Returns:
        (images, labels), labels IGNORE where the transform had no source pixel.
    """
    # Shift labels by one so the zero padding of the warp marks "no label".
    shifted = (labels + 1).unsqueeze(1).to(images.dtype)
    out_img, out_mask = aug(images, shifted)
    out_labels = out_mask.squeeze(1).round().long() - 1
    return out_img.clamp(0.0, 1.0), out_labels
