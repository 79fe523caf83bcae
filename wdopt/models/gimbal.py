"""Two-servo laser gimbal over flat ground: kinematics, servo quantisation, ground resolution.

Frames (see STYLE.md section 4): machine x forward, y left, z up, ground z = 0. The laser's rotation
centre sits at (x_m, y_m, height_m). Angles are (..., 2) ordered [alpha, theta]; ground points are
(..., 2) machine (x, y) in metres.

Geometry (Xiong et al. 2017, sec. 2.4.1, Fig. 7b): the waist servo alpha sits on the base and turns
about the machine x axis; the shoulder servo theta rides on the waist and turns about the waist's
lateral axis. At alpha = theta = 0 the beam points straight down. Its direction is

    d = R_x(alpha) R_y(-theta) (0, 0, -1) = (sin theta, cos theta sin alpha, -cos theta cos alpha)

(right-handed rotations; the minus sign makes positive theta point forward, positive alpha points
left), so the beam meets the ground at

    x = h tan(theta) / cos(alpha),   y = h tan(alpha)                          model="exact"

and, inversely, alpha = atan2(y, h), theta = atan2(x, sqrt(h^2 + y^2)) with (x, y) relative to the
rotation centre. The paper's eqn 1 uses x = h tan(theta), y = h tan(alpha) (model="separable"),
which drops the 1/cos(alpha) lengthening of the shoulder's lever arm. The two differ by
x (1/cos(alpha) - 1): 10.4 mm at the corner (100, 150) mm of the paper's area.

Paper reproduction (tests/models/test_gimbal.py with the gimbal of tests/paper_gimbal.py): h = 320
mm, Delta = 0.088 deg, coverage 200 mm (x) by 300 mm (y) with the rotation centre above the centre
of its area (x in [-100, 100] mm, y in [-150, 150] mm). The separable model gives the paper's
(Delta_x, Delta_y) from (0.49, 0.49) mm at the centre to (0.54, 0.60) mm at the corners (eqn 1
cells 0.4915 -> 0.5396 and 0.5996 mm). The exact model gives 0.586 x 0.604 mm per servo step at
the corner (0.658 x 0.600 mm for the bounding box of the step cell). A gimbal above a corner of its
area would give up to 0.68 x 0.92 mm, so the paper's numbers fix the centred placement.

Quantisation alone (round to the nearest step) misses by 0.18 mm on average, 0.39 mm at worst,
over that area (separable; exact: 0.19 and 0.43 mm), a tenth of the paper's measured 1.97 mm mean
weeding error. Driving an exact-geometry gimbal with the separable inverse misses by 1.84 mm on
average and 10.4 mm at the corners; whether the paper's gimbal did so is not stated.

All functions are pure ``jax.numpy`` and jit-, vmap- and grad-safe except :func:`check_gimbal`,
which is the eager edge validation. ``model`` and ``mode`` are static Python strings.
"""

from __future__ import annotations

import math
from typing import Literal

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from ._fields import float_field, optional_float_field

Model = Literal["exact", "separable"]
QuantizeMode = Literal["floor", "round"]

_MODELS = ("exact", "separable")
_MODES = ("floor", "round")


class Gimbal(eqx.Module):
    """A two-servo (waist alpha, shoulder theta) laser gimbal, SI units.

    The servos and the coverage area are the machine's: they come from the rig file's [[gimbal]]
    entry (``wdopt.rigs``), with no defaults here.

    Attributes:
        height_m: height h of the laser rotation centre above the ground (> 0).
        step_rad: servo resolution Delta (> 0).
        speed_rad_per_s: servo speed under load, used for move times (> 0).
        reach_x_min_m, reach_x_max_m, reach_y_min_m, reach_y_max_m: coverage rectangle in the
            machine frame.
        x_m, y_m: rotation centre position in the machine frame (default 0).
        accel_rad_per_s2: servo acceleration limit; inf (the default) means none.
        no_load_speed_rad_per_s: servo speed without load (> 0), or None; informative, the
            kinematics and move times do not use it.
        name: label of the gimbal in reports (static), or None.
        servo: the servo model, free text (static), or None.

    The numeric fields are stored as float arrays (Python numbers are converted at construction).
    """

    height_m: ArrayLike = float_field()
    step_rad: ArrayLike = float_field()
    speed_rad_per_s: ArrayLike = float_field()
    reach_x_min_m: ArrayLike = float_field()
    reach_x_max_m: ArrayLike = float_field()
    reach_y_min_m: ArrayLike = float_field()
    reach_y_max_m: ArrayLike = float_field()
    x_m: ArrayLike = float_field(default=0.0)
    y_m: ArrayLike = float_field(default=0.0)
    accel_rad_per_s2: ArrayLike = float_field(default=math.inf)
    no_load_speed_rad_per_s: ArrayLike | None = optional_float_field()
    name: str | None = eqx.field(static=True, default=None)
    servo: str | None = eqx.field(static=True, default=None)


def _check_model(model: str) -> None:
    if model not in _MODELS:
        raise ValueError(f"model must be one of {_MODELS}, got {model!r}")


def angles_from_ground(g: Gimbal, points_on_ground: ArrayLike, *, model: Model = "exact") -> Array:
    """Return the servo angles [alpha, theta] (..., 2), rad, that point the beam at ground points.

    Args:
        g: the gimbal.
        points_on_ground: (..., 2) ground (x, y), machine frame, metres.
        model: "exact" (module docstring) or "separable" (Xiong 2017 eqn 1's x = h tan theta).
    """
    _check_model(model)
    p = jnp.asarray(points_on_ground)
    dx, dy = p[..., 0] - g.x_m, p[..., 1] - g.y_m
    h = jnp.asarray(g.height_m)
    alpha = jnp.arctan2(dy, h)
    lever = jnp.sqrt(h * h + dy * dy) if model == "exact" else h  # beam length to the y line
    theta = jnp.arctan2(dx, lever)
    return jnp.stack(jnp.broadcast_arrays(alpha, theta), axis=-1)


def ground_from_angles(g: Gimbal, angles: ArrayLike, *, model: Model = "exact") -> Array:
    """Return the ground point (..., 2), machine (x, y) in metres, hit at servo angles (..., 2).

    Valid for |alpha|, |theta| < pi / 2 (the beam descends).
    """
    _check_model(model)
    a = jnp.asarray(angles)
    alpha, theta = a[..., 0], a[..., 1]
    y = g.height_m * jnp.tan(alpha)  # Xiong 2017 eqn 1
    x = g.height_m * jnp.tan(theta)
    if model == "exact":
        x = x / jnp.cos(alpha)  # the shoulder's lever arm is h / cos(alpha) long
    return jnp.stack(jnp.broadcast_arrays(x + g.x_m, y + g.y_m), axis=-1)


def quantize_angles(g: Gimbal, angles: ArrayLike, *, mode: QuantizeMode = "floor") -> Array:
    """Snap angles (..., 2) to the servo step lattice k * Delta (servo zero = beam straight down).

    ``mode="floor"`` is eqn 1's floor bracket (the lower edge of the step containing the angle);
    ``"round"`` is the nearest step, what a position servo commanded to the angle settles at. The
    result is piecewise constant, so its gradient is zero.
    """
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
    k = jnp.asarray(angles) / g.step_rad
    return (jnp.floor(k) if mode == "floor" else jnp.round(k)) * g.step_rad


def ground_cell_m(
    g: Gimbal, points_on_ground: ArrayLike, *, model: Model = "exact"
) -> tuple[Array, Array]:
    """Return the ground cell (lower, upper), each (..., 2) machine (x, y) in metres, of a point.

    The cell is the ground image of the servo step [k Delta, (k + 1) Delta] of each servo that
    contains the point's angles. For the separable model it is exactly eqn 1 (Xiong 2017),
    x in [h tan(Delta floor(theta / Delta)), h tan(Delta (floor(theta / Delta) + 1))], and likewise
    y with alpha. For the exact model the image is a curved quadrilateral and the returned bounds
    are its axis-aligned bounding box: x and y are monotonic in each angle over one step (no step
    straddles zero), so the box is spanned by the four corners.
    """
    lo = quantize_angles(g, angles_from_ground(g, points_on_ground, model=model), mode="floor")
    hi = lo + g.step_rad
    corners = jnp.stack(
        [
            lo,
            jnp.stack([lo[..., 0], hi[..., 1]], axis=-1),
            jnp.stack([hi[..., 0], lo[..., 1]], axis=-1),
            hi,
        ],
        axis=-2,
    )
    ground = ground_from_angles(g, corners, model=model)
    return jnp.min(ground, axis=-2), jnp.max(ground, axis=-2)


def ground_resolution_m(g: Gimbal, points_on_ground: ArrayLike, *, model: Model = "exact") -> Array:
    """Return the size [along_x, along_y] (..., 2), metres, of the point's ground cell (eqn 1).

    This is :func:`ground_cell_m`'s upper minus lower bound: the paper's laser ground resolution.
    It is piecewise constant in the point (zero gradient there); use
    :func:`ground_resolution_smooth_m` for design by gradient.
    """
    lower, upper = ground_cell_m(g, points_on_ground, model=model)
    return upper - lower


def ground_resolution_smooth_m(
    g: Gimbal, points_on_ground: ArrayLike, *, model: Model = "exact"
) -> Array:
    """Return the ground length [along_x, along_y] (..., 2), metres, of one servo step at a point.

    Delta times the column norms of the Jacobian of :func:`ground_from_angles`: along_x is the
    theta (shoulder) column, along_y the alpha (waist) column. Separable model: h Delta / cos^2 of
    the angle, the first-order form of eqn 1's cell. Exact model: the theta step moves the spot
    purely along x, h Delta / (cos^2 theta cos alpha); the alpha step moves it along y and also
    along x, h Delta / cos^2 alpha * sqrt(1 + tan^2 theta sin^2 alpha). The bounding box of
    :func:`ground_resolution_m` instead adds that alpha-induced x shift, h Delta tan theta
    sin alpha / cos^2 alpha, to along_x and leaves along_y at h Delta / cos^2 alpha, so for the
    exact model the two agree only where theta or alpha is zero.
    """
    a = angles_from_ground(g, points_on_ground, model=model)
    alpha, theta = a[..., 0], a[..., 1]
    hd = g.height_m * g.step_rad
    ca2 = jnp.cos(alpha) ** 2
    ct2 = jnp.cos(theta) ** 2
    if model == "separable":
        along_x, along_y = hd / ct2, hd / ca2
    else:
        along_x = hd / (ct2 * jnp.cos(alpha))
        along_y = hd / ca2 * jnp.sqrt(1.0 + (jnp.tan(theta) * jnp.sin(alpha)) ** 2)
    return jnp.stack([along_x, along_y], axis=-1)


def coverage_grid(g: Gimbal, *, nx: int, ny: int) -> Array:
    """Return an (ny, nx, 2) grid of ground points spanning the reach rectangle, edges included."""
    xs = jnp.linspace(g.reach_x_min_m, g.reach_x_max_m, nx)
    ys = jnp.linspace(g.reach_y_min_m, g.reach_y_max_m, ny)
    xx, yy = jnp.meshgrid(xs, ys, indexing="xy")
    return jnp.stack([xx, yy], axis=-1)


def resolution_map(
    g: Gimbal, *, nx: int, ny: int, model: Model = "exact", smooth: bool = False
) -> tuple[Array, Array]:
    """Return the ground resolution (ny, nx, 2) over the reach rectangle and the grid (ny, nx, 2).

    Args:
        g: the gimbal.
        nx, ny: grid sizes along x and y (static).
        model: kinematic model.
        smooth: use :func:`ground_resolution_smooth_m` instead of eqn 1's cells.
    """
    points = coverage_grid(g, nx=nx, ny=ny)
    fn = ground_resolution_smooth_m if smooth else ground_resolution_m
    return fn(g, points, model=model), points


def worst_ground_resolution_m(g: Gimbal, *, model: Model = "exact", smooth: bool = False) -> Array:
    """Return the largest ground resolution [along_x, along_y] (2,), metres, over the whole reach.

    The supremum over the reach rectangle, from a few candidate points instead of a map:

    * separable, eqn 1 cells or smooth: along_x depends on theta = atan2(dx, h) alone and grows
      with |theta| (the cell of step k is h (tan((k + 1) Delta) - tan(k Delta)), which grows with
      |k + 1/2|), along_y likewise on alpha alone, so the maxima are at the reach's x and y edges;
    * exact, smooth: along_x = Delta (h^2 + dx^2 + dy^2) / sqrt(h^2 + dy^2) grows with |dx| and,
      as a function of dy^2, falls then rises (its slope has the sign of h^2 + dy^2 - dx^2), so its
      maximum over a dy interval is at an end of the dy^2 range: a y edge, or dy = 0 when the
      reach spans the gimbal's y; along_y = (Delta / h) sqrt((h^2 + dy^2)^2 + dx^2 dy^2) grows
      with |dx| and |dy|: a corner.

    So two candidate points suffice: for the separable model the corners (x_min, y_min) and
    (x_max, y_max), which hold both x edges and both y edges; for the exact model the x edge
    farthest from the gimbal at the y edge farthest from it and at the gimbal's y clipped into the
    reach. A :func:`resolution_map` grid holds the corners, so its maximum equals this one unless
    the exact model's dy = 0 point is the worst (|dx| > h at the far x edge) and falls between
    grid lines (then this is the larger, and the true worst). The exact model's eqn 1 cell (a
    bounding box) has no such monotonicity; it raises ValueError: use :func:`resolution_map`.

    Args:
        g: the gimbal.
        model: kinematic model.
        smooth: use :func:`ground_resolution_smooth_m` instead of eqn 1's cells.
    """
    _check_model(model)
    if model == "exact" and not smooth:
        raise ValueError(
            "worst_ground_resolution_m: the exact model's eqn 1 cell has no closed-form worst "
            "point; use smooth=True or resolution_map"
        )
    x_lo, x_hi, y_lo, y_hi = jnp.broadcast_arrays(
        g.reach_x_min_m, g.reach_x_max_m, g.reach_y_min_m, g.reach_y_max_m
    )
    if model == "separable":
        xs, ys = jnp.stack([x_lo, x_hi]), jnp.stack([y_lo, y_hi])
    else:
        x_far = jnp.where(jnp.abs(x_lo - g.x_m) >= jnp.abs(x_hi - g.x_m), x_lo, x_hi)
        y_far = jnp.where(jnp.abs(y_lo - g.y_m) >= jnp.abs(y_hi - g.y_m), y_lo, y_hi)
        xs, ys = jnp.stack([x_far, x_far]), jnp.stack([y_far, jnp.clip(g.y_m, y_lo, y_hi)])
    fn = ground_resolution_smooth_m if smooth else ground_resolution_m
    first, second = (fn(g, jnp.stack([xs[i], ys[i]], axis=-1), model=model) for i in range(2))
    return jnp.maximum(first, second)  # not a max over a stacked axis: that fuses worse


def pointing_error_m(
    g: Gimbal,
    points_on_ground: ArrayLike,
    *,
    model: Model = "exact",
    plant_model: Model | None = None,
    mode: QuantizeMode = "round",
) -> Array:
    """Return the distance (...,), metres, between targets and where the quantised beam lands.

    The controller inverts ``model``, the servos snap to their step (``mode``, nearest step by
    default) and the beam lands where ``plant_model`` (default: ``model``) puts it. With equal
    models this is the quantisation error alone; ``model="separable", plant_model="exact"`` adds
    the error of driving a real gimbal with the paper's simplified inverse.
    """
    p = jnp.asarray(points_on_ground)
    commanded = quantize_angles(g, angles_from_ground(g, p, model=model), mode=mode)
    hit = ground_from_angles(g, commanded, model=model if plant_model is None else plant_model)
    d2 = jnp.sum((hit - p) ** 2, axis=-1)
    is_off = d2 > 0.0
    return jnp.where(is_off, jnp.sqrt(jnp.where(is_off, d2, 1.0)), 0.0)  # double-where at a hit


def mean_pointing_error_m(
    g: Gimbal,
    *,
    nx: int,
    ny: int,
    model: Model = "exact",
    plant_model: Model | None = None,
    mode: QuantizeMode = "round",
) -> Array:
    """Return the mean of :func:`pointing_error_m` over an (ny, nx) grid of the coverage area."""
    points = coverage_grid(g, nx=nx, ny=ny)
    return jnp.mean(pointing_error_m(g, points, model=model, plant_model=plant_model, mode=mode))


def is_reachable(g: Gimbal, points_on_ground: ArrayLike) -> Array:
    """Return True (...,) where ground points lie inside the reach rectangle, edges included."""
    p = jnp.asarray(points_on_ground)
    x, y = p[..., 0], p[..., 1]
    return (
        (x >= g.reach_x_min_m)
        & (x <= g.reach_x_max_m)
        & (y >= g.reach_y_min_m)
        & (y <= g.reach_y_max_m)
    )


_UNITS = {
    "height_m": "m",
    "x_m": "m",
    "y_m": "m",
    "step_rad": "rad",
    "speed_rad_per_s": "rad/s",
    "accel_rad_per_s2": "rad/s^2",
    "no_load_speed_rad_per_s": "rad/s",
    "reach_x_min_m": "m",
    "reach_x_max_m": "m",
    "reach_y_min_m": "m",
    "reach_y_max_m": "m",
}

_POSITIVE = (
    "height_m",
    "step_rad",
    "speed_rad_per_s",
    "accel_rad_per_s2",
    "no_load_speed_rad_per_s",
)


def check_gimbal(g: Gimbal) -> Gimbal:
    """Validate a gimbal eagerly (not under jit) and return it unchanged.

    Raises:
        ValueError: naming the field, its offending value and unit, when a field is NaN or infinite
            (accel may be +inf: no limit), height, step, speed, accel or the no-load speed (when
            given) is <= 0, or a reach minimum is not below its maximum. Fields may be arrays
            (stacked variants); all entries count.
    """
    values = {
        name: np.asarray(getattr(g, name), dtype=float)
        for name in _UNITS
        if getattr(g, name) is not None  # no_load_speed_rad_per_s is optional
    }
    for name, v in values.items():
        bad = np.isnan(v) | (np.isinf(v) & (name != "accel_rad_per_s2"))
        if np.any(bad):
            raise ValueError(f"Gimbal.{name} must be finite, got {v[bad].flat[0]} {_UNITS[name]}")
    for name in _POSITIVE:
        if name in values and np.any((v := values[name]) <= 0.0):
            bound = "> 0 (inf: no limit)" if name == "accel_rad_per_s2" else "> 0"
            raise ValueError(
                f"Gimbal.{name} must be {bound} {_UNITS[name]}, got {v[v <= 0.0].flat[0]}"
            )
    for axis in ("x", "y"):
        lo, hi = np.broadcast_arrays(values[f"reach_{axis}_min_m"], values[f"reach_{axis}_max_m"])
        if np.any(lo >= hi):
            i = np.argmax(lo >= hi)
            raise ValueError(
                f"Gimbal.reach_{axis}_min_m must be < reach_{axis}_max_m, got "
                f"{lo.flat[i]} m >= {hi.flat[i]} m"
            )
    return g
