"""Pinhole camera with Brown-Conrady distortion over flat ground.

Frames (see STYLE.md section 4):

* machine: x forward, y left, z up; the ground is the plane z = 0.
* camera: OpenCV convention, x to the image right, y to the image bottom, z along the optical axis.
* image: pixels (u, v) as OpenCV uses them: u to the right, v down, pixel centres on integers.

A camera with zero tilt, roll and yaw looks straight down with the top of the image towards the
machine's forward direction. ``tilt_rad`` turns the optical axis forward from the vertical (Li
2015 Fig. 6a), ``yaw_rad`` turns it about the vertical (left positive) and ``roll_rad`` turns the
image about the optical axis. All functions are pure ``jax.numpy`` and are jit-, vmap- and
grad-safe; points carry their coordinates on the last axis and any leading batch axes.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from ._fields import float_field

_UNDISTORT_NEWTON_STEPS = 12


class PinholeCamera(eqx.Module):
    """Intrinsics, distortion and mounting of a camera over flat ground, SI units.

    Attributes:
        fx_px, fy_px: focal lengths in pixels.
        cx_px, cy_px: principal point in OpenCV pixel coordinates.
        k1, k2, p1, p2, k3: Brown-Conrady coefficients in OpenCV's order.
        mount_height_m: height of the optical centre above the ground (> 0).
        tilt_rad: forward tilt of the optical axis from the vertical.
        roll_rad: rotation of the image about the optical axis.
        yaw_rad: rotation of the viewing direction about the vertical, left positive.
        x_m, y_m: position of the optical centre in the machine frame.
        image_width_px, image_height_px: image size (static).

    The numeric fields are stored as float arrays (Python numbers are converted at construction).
    """

    fx_px: ArrayLike = float_field()
    fy_px: ArrayLike = float_field()
    cx_px: ArrayLike = float_field()
    cy_px: ArrayLike = float_field()
    mount_height_m: ArrayLike = float_field()
    tilt_rad: ArrayLike = float_field()
    k1: ArrayLike = float_field(default=0.0)
    k2: ArrayLike = float_field(default=0.0)
    p1: ArrayLike = float_field(default=0.0)
    p2: ArrayLike = float_field(default=0.0)
    k3: ArrayLike = float_field(default=0.0)
    roll_rad: ArrayLike = float_field(default=0.0)
    yaw_rad: ArrayLike = float_field(default=0.0)
    x_m: ArrayLike = float_field(default=0.0)
    y_m: ArrayLike = float_field(default=0.0)
    image_width_px: int = eqx.field(static=True, default=640)
    image_height_px: int = eqx.field(static=True, default=480)


# Columns are the camera axes in the machine frame for a camera looking straight down, image top
# forward: camera x = machine -y (right), camera y = machine -x (back), camera z = machine -z
# (down).
_MACHINE_FROM_CAMERA_NADIR = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def machine_from_camera_rotation(cam: PinholeCamera) -> Array:
    """Return the 3x3 rotation taking camera-frame vectors to the machine frame.

    The composition is yaw about machine z, then the forward tilt (a rotation about machine y by
    -tilt, which turns the optical axis from straight down towards +x), then the nadir mounting,
    then roll about the optical axis: R = R_z(yaw) R_y(-tilt) N R_z(roll), N the nadir mounting.

    The product is written out entry by entry rather than as three 3x3 matmuls: under ``vmap`` a
    batch of tiny matmuls runs about 10x slower on XLA's CPU backend than the same arithmetic
    on whole arrays (``benchmarks/bench_sweep_models.py``); tests/models/test_camera.py checks
    the entries against the matrix product.
    """
    dtype = jnp.result_type(cam.tilt_rad, cam.yaw_rad, cam.roll_rad, float)
    cy, sy = jnp.cos(cam.yaw_rad), jnp.sin(cam.yaw_rad)
    ct, st = jnp.cos(cam.tilt_rad), jnp.sin(cam.tilt_rad)
    cr, sr = jnp.cos(cam.roll_rad), jnp.sin(cam.roll_rad)
    zero = jnp.zeros_like(ct)
    # B = R_z(yaw) R_y(-tilt) N, rows; then R = B R_z(roll) mixes B's first two columns.
    b = ((sy, -cy * ct, cy * st), (-cy, -sy * ct, sy * st), (zero, -st, -ct))
    rows = [
        jnp.stack(jnp.broadcast_arrays(b0 * cr + b1 * sr, b1 * cr - b0 * sr, b2))
        for b0, b1, b2 in b
    ]
    return jnp.stack(rows).astype(dtype)


def _apply_rotation(r: Array, v: Array) -> Array:
    """Return r @ v for vectors v (..., 3) as sums of products (machine_from_camera_rotation)."""
    return jnp.stack(
        [r[i, 0] * v[..., 0] + r[i, 1] * v[..., 1] + r[i, 2] * v[..., 2] for i in range(3)],
        axis=-1,
    )


def camera_centre_in_machine(cam: PinholeCamera) -> Array:
    """Return the optical centre (x, y, z) in the machine frame, metres."""
    return jnp.stack(jnp.broadcast_arrays(cam.x_m, cam.y_m, cam.mount_height_m)).astype(
        jnp.result_type(cam.mount_height_m, float)
    )


def distort_normalized(cam: PinholeCamera, xy: ArrayLike) -> Array:
    """Apply Brown-Conrady distortion (OpenCV's model) to normalised image coordinates (..., 2)."""
    xy = jnp.asarray(xy)
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + cam.k1 * r2 + cam.k2 * r2 * r2 + cam.k3 * r2 * r2 * r2
    xd = x * radial + 2.0 * cam.p1 * x * y + cam.p2 * (r2 + 2.0 * x * x)
    yd = y * radial + cam.p1 * (r2 + 2.0 * y * y) + 2.0 * cam.p2 * x * y
    return jnp.stack([xd, yd], axis=-1)


def _distortion_jacobian(cam: PinholeCamera, x: Array, y: Array) -> tuple[Array, ...]:
    """Return the entries (a, b, c, d) of d(xd, yd)/d(x, y) = [[a, b], [c, d]], analytic."""
    r2 = x * x + y * y
    radial = 1.0 + cam.k1 * r2 + cam.k2 * r2 * r2 + cam.k3 * r2 * r2 * r2
    d_radial = cam.k1 + 2.0 * cam.k2 * r2 + 3.0 * cam.k3 * r2 * r2  # d radial / d r2
    a = radial + 2.0 * x * x * d_radial + 2.0 * cam.p1 * y + 6.0 * cam.p2 * x
    b = 2.0 * x * y * d_radial + 2.0 * cam.p1 * x + 2.0 * cam.p2 * y
    c = 2.0 * x * y * d_radial + 2.0 * cam.p1 * x + 2.0 * cam.p2 * y
    d = radial + 2.0 * y * y * d_radial + 6.0 * cam.p1 * y + 2.0 * cam.p2 * x
    return jnp.asarray(a), jnp.asarray(b), jnp.asarray(c), jnp.asarray(d)


def _is_distortion_free(cam: PinholeCamera) -> bool:
    # True only for concrete coefficients (not tracers) that are all exactly zero: the Newton loop
    # is then the identity and skipping it saves compile time (several seconds for design problems
    # that differentiate through back-projection twice). A rig's camera is closed over by the
    # compiled design functions, so its coefficients stay concrete there.
    coeffs = (cam.k1, cam.k2, cam.p1, cam.p2, cam.k3)
    return all(not isinstance(k, jax.core.Tracer) and not np.any(np.asarray(k)) for k in coeffs)


def undistort_normalized(cam: PinholeCamera, xy_distorted: ArrayLike) -> Array:
    """Invert :func:`distort_normalized` by a fixed number of Newton steps (..., 2).

    Newton on the analytic 2x2 distortion Jacobian converges quadratically for the moderate
    distortion of real lenses; a fixed step count keeps the function jit/vmap/grad-safe. Starting
    point: the distorted coordinates themselves. Without distortion the first step is exact. Where
    the Jacobian is singular (|det| <= machine epsilon) the step is skipped, so the result stays
    finite (and is not an inverse there).
    """
    target = jnp.asarray(xy_distorted)
    if _is_distortion_free(cam):
        return target
    tx, ty = target[..., 0], target[..., 1]

    def step(_: int, xy: tuple[Array, Array]) -> tuple[Array, Array]:
        x, y = xy
        d = distort_normalized(cam, jnp.stack([x, y], axis=-1))
        rx, ry = d[..., 0] - tx, d[..., 1] - ty
        a, b, c, e = _distortion_jacobian(cam, x, y)
        det = a * e - b * c
        # Where the Jacobian is singular (the fold of a strong distortion) the inverse is not
        # defined: hold the iterate. Double-where keeps the value and gradient finite there.
        is_regular = jnp.abs(det) > jnp.finfo(det.dtype).eps
        det_safe = jnp.where(is_regular, det, 1.0)
        dx = jnp.where(is_regular, (e * rx - b * ry) / det_safe, 0.0)
        dy = jnp.where(is_regular, (a * ry - c * rx) / det_safe, 0.0)
        return x - dx, y - dy

    x, y = jax.lax.fori_loop(0, _UNDISTORT_NEWTON_STEPS, step, (tx, ty))
    return jnp.stack([x, y], axis=-1)


def intrinsic_matrix(cam: PinholeCamera) -> Array:
    """Return the 3x3 intrinsic matrix K."""
    zero = jnp.zeros_like(jnp.asarray(cam.fx_px, dtype=float))
    one = jnp.ones_like(zero)
    return jnp.stack(
        [
            jnp.stack([cam.fx_px + zero, zero, cam.cx_px + zero]),
            jnp.stack([zero, cam.fy_px + zero, cam.cy_px + zero]),
            jnp.stack([zero, zero, one]),
        ]
    )


def camera_from_machine(cam: PinholeCamera, points_in_machine: ArrayLike) -> Array:
    """Transform points (..., 3) from the machine frame into the camera frame."""
    r = machine_from_camera_rotation(cam)
    rel = jnp.asarray(points_in_machine) - camera_centre_in_machine(cam)
    return _apply_rotation(r.T, rel)  # R^T (p - C)


def project_to_image(cam: PinholeCamera, points_in_machine: ArrayLike) -> Array:
    """Project machine-frame points (..., 3) to distorted pixel coordinates (..., 2).

    Points behind the camera (camera z <= 0) have no image and give NaN.
    """
    pc = camera_from_machine(cam, points_in_machine)
    z = pc[..., 2]
    in_front = z > 0.0
    safe_z = jnp.where(in_front, z, 1.0)  # double-where: finite gradients where the point is behind
    xy = pc[..., :2] / safe_z[..., None]
    xyd = distort_normalized(cam, xy)
    u = cam.fx_px * xyd[..., 0] + cam.cx_px
    v = cam.fy_px * xyd[..., 1] + cam.cy_px
    uv = jnp.stack([u, v], axis=-1)
    return jnp.where(in_front[..., None], uv, jnp.nan)


def ground_to_image(cam: PinholeCamera, points_on_ground: ArrayLike) -> Array:
    """Project ground points (..., 2), machine frame (x, y) at z = 0, to pixels (..., 2)."""
    g = jnp.asarray(points_on_ground)
    p3 = jnp.concatenate([g, jnp.zeros_like(g[..., :1])], axis=-1)
    return project_to_image(cam, p3)


def pixel_rays_in_machine(cam: PinholeCamera, pixels: ArrayLike) -> Array:
    """Return the viewing-ray directions (..., 3) in the machine frame for pixels (..., 2).

    Each ray is scaled so that its camera-frame z component is one.
    """
    uv = jnp.asarray(pixels)
    xd = (uv[..., 0] - cam.cx_px) / cam.fx_px
    yd = (uv[..., 1] - cam.cy_px) / cam.fy_px
    xy = undistort_normalized(cam, jnp.stack([xd, yd], axis=-1))
    ray_c = jnp.concatenate([xy, jnp.ones_like(xy[..., :1])], axis=-1)
    return _apply_rotation(machine_from_camera_rotation(cam), ray_c)


def is_ground_visible(cam: PinholeCamera, pixels: ArrayLike) -> Array:
    """Return True where the pixel's viewing ray meets the ground in front of the camera."""
    return pixel_rays_in_machine(cam, pixels)[..., 2] < 0.0


def image_to_ground(cam: PinholeCamera, pixels: ArrayLike) -> Array:
    """Back-project pixels (..., 2) onto the ground plane; returns machine (x, y), metres (..., 2).

    Pixels whose ray does not descend to the ground (at or above the horizon) give NaN; use
    :func:`is_ground_visible` to test. Gradients stay finite for the valid pixels of a batch.
    """
    ray = pixel_rays_in_machine(cam, pixels)
    dz = ray[..., 2]
    hits = dz < 0.0
    safe_dz = jnp.where(hits, dz, -1.0)
    t = cam.mount_height_m / (-safe_dz)
    centre = camera_centre_in_machine(cam)
    xy = centre[:2] + t[..., None] * ray[..., :2]
    return jnp.where(hits[..., None], xy, jnp.nan)


def image_corners_px(cam: PinholeCamera) -> Array:
    """Return the outer image corners (4, 2): top-left, top-right, bottom-right, bottom-left.

    The corners are the outer edges of the corner pixels (OpenCV pixel centres are integers).
    """
    w = cam.image_width_px - 0.5
    h = cam.image_height_px - 0.5
    return jnp.array([[-0.5, -0.5], [w, -0.5], [w, h], [-0.5, h]])


def ground_footprint(cam: PinholeCamera) -> Array:
    """Return the ground corners (4, 2) of the image in the machine frame, metres.

    Order as :func:`image_corners_px`: far-left, far-right, near-right, near-left for a forward-
    looking camera. Corners above the horizon are NaN.
    """
    return image_to_ground(cam, image_corners_px(cam))


def ground_sampling_distance(cam: PinholeCamera, pixels: ArrayLike) -> Array:
    """Return the ground length (..., 2) spanned by one pixel step in u and in v, metres/px.

    Computed from the Jacobian of :func:`image_to_ground`; column norms give the metres per pixel
    along the image's u and v directions.
    """
    uv = jnp.asarray(pixels)
    flat = uv.reshape(-1, 2)
    jac = jax.vmap(jax.jacfwd(lambda p: image_to_ground(cam, p)))(flat)  # (n, 2 ground, 2 pixel)
    gsd = jnp.sqrt(jac[..., 0, :] ** 2 + jac[..., 1, :] ** 2)  # column norms, fused
    return gsd.reshape(uv.shape)


def footprint_row_interval(footprint: ArrayLike, row_y_m: ArrayLike) -> tuple[Array, Array]:
    """Return the (x_min, x_max) where the ground line y = row_y crosses a convex footprint.

    Args:
        footprint: (4, 2) convex quadrilateral, machine frame.
        row_y_m: lateral position(s) of the row lines, any shape.

    Returns:
        Two arrays of row_y's shape; NaN where the line misses the footprint.
    """
    fp = jnp.asarray(footprint)
    y = jnp.asarray(row_y_m)[..., None]
    a, b = fp, jnp.roll(fp, -1, axis=0)
    dy = b[:, 1] - a[:, 1]
    safe_dy = jnp.where(dy == 0.0, 1.0, dy)
    s = (y - a[:, 1]) / safe_dy
    crosses = (dy != 0.0) & (s >= 0.0) & (s <= 1.0)
    x = a[:, 0] + s * (b[:, 0] - a[:, 0])
    x_min = jnp.min(jnp.where(crosses, x, jnp.inf), axis=-1)
    x_max = jnp.max(jnp.where(crosses, x, -jnp.inf), axis=-1)
    ok = jnp.any(crosses, axis=-1)
    return jnp.where(ok, x_min, jnp.nan), jnp.where(ok, x_max, jnp.nan)


def is_row_fully_in_view(footprint: ArrayLike, row_y_m: ArrayLike) -> Array:
    """Return True where the row line crosses both the far (top) and near (bottom) image edges."""
    fp = jnp.asarray(footprint)
    y = jnp.asarray(row_y_m)

    def crosses(a: Array, b: Array) -> Array:
        lo, hi = jnp.minimum(a[1], b[1]), jnp.maximum(a[1], b[1])
        return (y >= lo) & (y <= hi)

    return crosses(fp[0], fp[1]) & crosses(fp[2], fp[3])
