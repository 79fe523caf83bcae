"""Image-to-ground relations of Zhang et al. 2025, eqs. (14)-(17), and the ground homography.

The pipeline maps pixels to metres through the shared camera model
(:class:`~wdopt.vision.frame.GroundMapper`); eqs. (14)-(16) are its special case for a camera
looking straight down (:func:`nadir_ground_from_pixels`, tested equal), and eq. (17) gives the
plant spacing. :func:`ground_homography` is the 3x3 ground <- image homography the stitching
checks each image motion against.
"""

from __future__ import annotations

import numpy as np

from wdopt._numeric import scalar
from wdopt.models import camera as cm
from wdopt.vision._zhang2025_stitch import apply_homography
from wdopt.vision.frame import GroundMapper


def image_coordinates(
    pixels: np.ndarray, *, fx_px: float, fy_px: float, cx_px: float, cy_px: float
) -> np.ndarray:
    """Return normalised image coordinates (n, 2), eq. (15): u = (x - C_x)/f_x, v = (y - C_y)/f_y.

    The intrinsics are those of K, eq. (14).
    """
    p = np.asarray(pixels, float).reshape(-1, 2)
    return np.stack([(p[:, 0] - cx_px) / fx_px, (p[:, 1] - cy_px) / fy_px], axis=-1)


def camera_coordinates(image_xy: np.ndarray, depth_m: float) -> np.ndarray:
    """Return camera-frame points (n, 3), eq. (16): X = u d, Y = v d, Z = d."""
    uv = np.asarray(image_xy, float).reshape(-1, 2)
    return np.concatenate([uv * depth_m, np.full((len(uv), 1), depth_m)], axis=-1)


def plant_distance_m(p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Return the Euclidean distance between points (..., 2 or 3), eq. (17)."""
    return np.sqrt(np.sum((np.asarray(p2, float) - np.asarray(p1, float)) ** 2, axis=-1))


def nadir_ground_from_pixels(cam: cm.PinholeCamera, pixels: np.ndarray) -> np.ndarray:
    """Return machine-frame ground (x, y) (n, 2) of pixels by eqs. (14)-(16), camera looking down.

    With d = the mounting height, eq. (16) gives the camera-frame point on the ground; a camera
    with zero tilt, roll and yaw has camera x = machine -y and camera y = machine -x, so
    x = x_cam - Y and y = y_cam - X. This is :func:`wdopt.models.camera.image_to_ground` for that
    camera without distortion (the test shows it); for a tilted camera the depth differs per pixel
    and eqs. (14)-(16) no longer hold.
    """
    xy = image_coordinates(pixels, fx_px=scalar(cam.fx_px), fy_px=scalar(cam.fy_px),
                           cx_px=scalar(cam.cx_px), cy_px=scalar(cam.cy_px))  # fmt: skip
    xyz = camera_coordinates(xy, scalar(cam.mount_height_m))
    return np.stack([scalar(cam.x_m) - xyz[:, 1], scalar(cam.y_m) - xyz[:, 0]], axis=-1)


def ground_homography(mapper: GroundMapper, w: int, h: int) -> np.ndarray:
    """Return the 3x3 ground <- image homography of a distortion-free camera (normalised DLT).

    Args:
        mapper: the camera's ground mapper (distortion-free camera).
        w, h: the image size, pixels; a 4x4 grid of pixels over it is fitted.

    Raises:
        ValueError: fewer than 4 of the grid's pixels see the ground.
    """
    us, vs = np.meshgrid(np.linspace(0, w - 1, 4), np.linspace(0, h - 1, 4))
    px = np.stack([us.ravel(), vs.ravel()], axis=-1)
    g = mapper(px)
    ok = np.all(np.isfinite(g), axis=-1)
    if ok.sum() < 4:
        raise ValueError("camera sees less than 4 ground points: cannot stitch over the ground")
    px, g = px[ok], g[ok]

    def norm(p: np.ndarray) -> np.ndarray:
        c, s = p.mean(axis=0), np.sqrt(2.0) / np.mean(np.linalg.norm(p - p.mean(axis=0), axis=1))
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1]])

    ta, tb = norm(px), norm(g)
    a = apply_homography(ta, px)
    b = apply_homography(tb, g)
    rows = []
    for (x, y), (X, Y) in zip(a, b, strict=True):
        rows.append([x, y, 1, 0, 0, 0, -X * x, -X * y, -X])
        rows.append([0, 0, 0, x, y, 1, -Y * x, -Y * y, -Y])
    hn = np.linalg.svd(np.asarray(rows))[2][-1].reshape(3, 3)
    hmat = np.linalg.inv(tb) @ hn @ ta
    return hmat / hmat[2, 2]
