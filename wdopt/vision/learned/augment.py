"""Augmentation of image + mask batches with kornia (GPU-able, differentiable).

Colour jitter stands in for the field's changing light; flips, rotation, scale/translation and
perspective for the camera's pose. The perspective is either kornia's random corner shifts or,
given the camera's intrinsics, the camera model's rotation homographies
(:func:`rotation_homographies`: the image of a camera tilted and panned by a few degrees). The
geometric transforms move image and mask together (the mask resampled nearest-neighbour); the
colour ones touch the image only. Pixels that a transform brings in from outside the crop get
the label :data:`IGNORE` so the loss skips them.

Randomness comes from torch's global generator (kornia) and the caller's numpy generator (the
homographies): seed both to repeat a run.
"""

from __future__ import annotations

import kornia.augmentation as K  # noqa: N812 (kornia convention)
import numpy as np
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


def rotation_homographies(
    k_px: tuple[float, float, float, float],
    origins_xy: np.ndarray,
    *,
    tilt_deg: float,
    pan_deg: float,
    rng: np.random.Generator,
) -> torch.Tensor:
    """Return (B, 3, 3) pixel homographies of crops for random camera tilts and pans.

    A camera turned about its own centre by R maps its image by ``K R K^-1`` whatever the scene
    (the pinhole model's rotation homography): the view of the same ground from a camera tilted
    by a few more degrees, the field's pitching. Tilt (about the image x axis) and pan (about
    the image y axis) are drawn uniformly from +-``tilt_deg`` and +-``pan_deg``; roll is an
    image rotation, which the affine step already draws. Each crop's homography is conjugated by
    its origin ``origins_xy[i]`` (x, y) in the frame, so it is the frame's warp seen through the
    crop.

    Args:
        k_px: the camera's (fx, fy, cx, cy) at the crops' resolution.
    """
    fx, fy, cx, cy = k_px
    k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    k_inv = np.linalg.inv(k)
    out = np.empty((len(origins_xy), 3, 3))
    for i, (ox, oy) in enumerate(np.asarray(origins_xy, float)):
        a = np.deg2rad(rng.uniform(-tilt_deg, tilt_deg))
        b = np.deg2rad(rng.uniform(-pan_deg, pan_deg))
        rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
        ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
        h = k @ ry @ rx @ k_inv
        shift, back = np.eye(3), np.eye(3)
        shift[:2, 2], back[:2, 2] = (ox, oy), (-ox, -oy)
        out[i] = back @ h @ shift
    return torch.from_numpy(out / out[:, 2:3, 2:3]).float()


def warp_batch(
    images: torch.Tensor, labels: torch.Tensor, homographies: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Warp ``images`` (B, C, H, W) bilinearly and ``labels`` (B, H, W) nearest by the pixel
    homographies (B, 3, 3) (source -> destination); pixels from outside get :data:`IGNORE`."""
    from kornia.geometry.transform import warp_perspective

    size = (images.shape[2], images.shape[3])
    out = warp_perspective(images, homographies, size, mode="bilinear")
    shifted = (labels + 1).unsqueeze(1).to(images.dtype)  # 0 from the zero padding = no label
    lab = warp_perspective(shifted, homographies, size, mode="nearest")
    return out.clamp(0.0, 1.0), lab.squeeze(1).round().long() - 1
