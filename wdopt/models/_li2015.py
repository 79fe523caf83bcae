"""Li et al. 2015's special forms of the flat-ground camera: eqs. (2), (3), (6), (7).

Exposed as ``wdopt.models.li2015``; :mod:`wdopt.models.camera` is the general camera these are a
special case of (tests/models/test_camera.py checks that they agree).

Li's world frame (Fig. 6b): origin where the optical axis meets the ground, x_w lateral to the
image right, y_w forward. Li's image frame: x_i = u, y_i counted up the image from the bottom row,
so y_i = (I_y - 1) - v ("i increases from 0 to 479 up the image", eq. 3). The paper's principal
point (I_x/2, I_y/2) in those coordinates is cx = I_x/2, cy = I_y/2 - 1 in OpenCV pixels.

Z in eqs. (2), (6), (7) is the distance from the optical centre to the ground along the optical
axis, Z = h / cos(phi) for mounting height h and tilt phi. Derivation: a pixel offset (a, b) from
the principal point (b up the image) has the camera-frame ray (a, -b, f). Its vertical drop per
unit of ray parameter is f cos(phi) - b sin(phi), so it meets the ground at scale
s = h / (f cos(phi) - b sin(phi)); the lateral coordinate is
s a = (h / cos(phi)) a / (f - b tan(phi)), which is eq. (6) with Z = h / cos(phi); the forward
distance from the axis point is h tan(phi + beta) - h tan(phi) with tan(beta) = b / f, which
simplifies to (h / cos(phi)) b / (f cos(phi) - b sin(phi)), eq. (7).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from .camera import PinholeCamera


def axis_distance_m(mount_height_m: ArrayLike, tilt_rad: ArrayLike) -> Array:
    """Return Li's Z: the optical-axis distance to the ground, h / cos(phi)."""
    return jnp.asarray(mount_height_m) / jnp.cos(tilt_rad)


def world_from_image(
    x_i: ArrayLike,
    y_i: ArrayLike,
    *,
    focal_px: ArrayLike,
    tilt_rad: ArrayLike,
    axis_distance_m: ArrayLike,
    width_px: int,
    height_px: int,
) -> tuple[Array, Array]:
    """Return Li's world (x_w, y_w) from image (x_i, y_i), eqs. (6) and (7)."""
    a = jnp.asarray(x_i) - width_px / 2
    b = jnp.asarray(y_i) - height_px / 2
    z = jnp.asarray(axis_distance_m)
    x_w = z * a / (focal_px - b * jnp.tan(tilt_rad))  # Li 2015 eq. (6)
    y_w = z * b / (focal_px * jnp.cos(tilt_rad) - b * jnp.sin(tilt_rad))  # eq. (7)
    return x_w, y_w


def boundary_x_image(
    x_w: ArrayLike,
    y_i: ArrayLike,
    *,
    focal_px: ArrayLike,
    tilt_rad: ArrayLike,
    axis_distance_m: ArrayLike,
    width_px: int,
    height_px: int,
) -> Array:
    """Return the image abscissa x_i of the ground line at lateral x_w on image line y_i (eq. 2)."""
    b = jnp.asarray(y_i) - height_px / 2
    return jnp.asarray(x_w) * (focal_px - b * jnp.tan(tilt_rad)) / axis_distance_m + width_px / 2


def width_factor(
    y_i: ArrayLike, *, focal_px: ArrayLike, tilt_rad: ArrayLike, height_px: int
) -> Array:
    """Return Li's perspective factor W_0 / W_i for image line y_i, eq. (3).

    A target region of fixed ground width has image width proportional to f - (y_i - I_y/2) tan(phi)
    (eq. 2), so the factor is that quantity at the bottom line (y_i = 0) over its value at y_i.
    """
    t = jnp.tan(tilt_rad)
    w0 = focal_px - (0.0 - height_px / 2) * t
    wi = focal_px - (jnp.asarray(y_i) - height_px / 2) * t
    return jnp.asarray(w0 / wi)


def camera(
    *, focal_px: float, tilt_rad: float, mount_height_m: float, width_px: int, height_px: int
) -> PinholeCamera:
    """Return the distortion-free camera of Li's eqs. (2), (6), (7), optical centre at x = y = 0."""
    return PinholeCamera(
        fx_px=focal_px,
        fy_px=focal_px,
        cx_px=width_px / 2,
        cy_px=height_px / 2 - 1,
        mount_height_m=mount_height_m,
        tilt_rad=tilt_rad,
        image_width_px=width_px,
        image_height_px=height_px,
    )


def world_from_machine(cam: PinholeCamera, points_on_ground: ArrayLike) -> Array:
    """Express machine-frame ground points (..., 2) in Li's world frame (x_w, y_w)."""
    g = jnp.asarray(points_on_ground)
    axis_x = cam.x_m + cam.mount_height_m * jnp.tan(cam.tilt_rad)
    return jnp.stack([-(g[..., 1] - cam.y_m), g[..., 0] - axis_x], axis=-1)


def image_from_pixels(cam: PinholeCamera, pixels: ArrayLike) -> Array:
    """Express OpenCV pixels (..., 2) in Li's image coordinates (x_i, y_i)."""
    uv = jnp.asarray(pixels)
    return jnp.stack([uv[..., 0], (cam.image_height_px - 1) - uv[..., 1]], axis=-1)
