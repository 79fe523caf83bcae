"""Synthetic camera frames with known plants, rendered through the camera model.

For tests and benchmarks: each pixel is back-projected onto the ground with the rig's camera and
coloured by what lies there, so plant positions in metres are known exactly and perspective,
distortion and tilt are those of the model the pipelines invert.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wdopt.models import camera as cm
from wdopt.vision.frame import pixel_ground_grid


@dataclass(frozen=True)
class GroundPlant:
    """A plant on the ground: centre (machine frame, m), radius (m), lobes (0 = disc), class."""

    x_m: float
    y_m: float
    radius_m: float
    lobes: int = 0
    cls: str = "crop"
    rotation_rad: float = 0.0


def plant_masks(ground: np.ndarray, plants: list[GroundPlant]) -> np.ndarray:
    """Return an int label image (H, W): 0 soil, i + 1 where plant i covers the pixel's ground."""
    labels = np.zeros(ground.shape[:2], dtype=np.int32)
    for i, p in enumerate(plants):
        d = ground - np.array([p.x_m, p.y_m])
        r = np.hypot(d[..., 0], d[..., 1])
        if p.lobes:
            phi = np.arctan2(d[..., 1], d[..., 0]) - p.rotation_rad
            reach = p.radius_m * (0.45 + 0.55 * np.abs(np.cos(0.5 * p.lobes * phi)))
        else:
            reach = p.radius_m
        labels[np.nan_to_num(r, nan=np.inf) <= reach] = i + 1
    return labels


def ground_texture(ground: np.ndarray, *, seed: int = 0, cell_m: float = 0.004) -> np.ndarray:
    """Return a ground-fixed texture in [-1, 1] (H, W): value noise on a cell_m grid, bilinear.

    The pattern belongs to the ground, not the image, so consecutive frames of a moving camera see
    the same soil (what feature matching and stitching need).
    """
    rng = np.random.default_rng(seed)
    table = rng.uniform(-1.0, 1.0, size=(1024, 1024)).astype(np.float32)
    g = np.nan_to_num(ground, nan=0.0) / cell_m
    i0 = np.floor(g).astype(np.int64)
    f = (g - i0).astype(np.float32)
    ix, iy = i0[..., 0] % 1024, i0[..., 1] % 1024
    jx, jy = (ix + 1) % 1024, (iy + 1) % 1024
    fx, fy = f[..., 0], f[..., 1]
    top = table[ix, iy] * (1 - fy) + table[ix, jy] * fy
    bottom = table[jx, iy] * (1 - fy) + table[jx, jy] * fy
    return top * (1 - fx) + bottom * fx


def render(
    cam: cm.PinholeCamera,
    plants: list[GroundPlant],
    *,
    seed: int = 0,
    soil_bgr: tuple[int, int, int] = (60, 85, 110),
    crop_bgr: tuple[int, int, int] = (45, 150, 70),
    weed_bgr: tuple[int, int, int] = (50, 135, 85),
    noise: float = 6.0,
    texture: float = 0.0,
    texture_seed: int = 0,
    ground: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Render a BGR uint8 frame and its label image (0 soil, i + 1 plant i).

    Args:
        cam: the camera.
        plants: what lies on the ground.
        seed: noise seed.
        soil_bgr, crop_bgr, weed_bgr: mean colours.
        noise: per-pixel Gaussian noise (grey levels, each channel).
        texture: amplitude (grey levels) of the ground-fixed soil texture; 0 = none.
        texture_seed: seed of the ground texture (keep it fixed across frames of one field).
        ground: a precomputed :func:`~wdopt.vision.frame.pixel_ground_grid` (reused across
            frames of one camera).
    """
    g = pixel_ground_grid(cam) if ground is None else ground
    labels = plant_masks(g, plants)
    img = np.empty((*g.shape[:2], 3), dtype=np.float32)
    img[:] = soil_bgr
    if texture:
        img += texture * ground_texture(g, seed=texture_seed)[..., None]
    for i, p in enumerate(plants):
        img[labels == i + 1] = crop_bgr if p.cls == "crop" else weed_bgr
    rng = np.random.default_rng(seed)
    img += np.asarray(rng.normal(0.0, noise, size=img.shape), dtype=np.float32)
    return np.clip(img, 0, 255).astype(np.uint8), labels
