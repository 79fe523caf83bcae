"""The scalar functions of :mod:`wdopt.sweep.functions`, each a thin reading of a shared model.

Each takes the rig (variables substituted) and returns a scalar, SI. Anything the rig lacks is a
ValueError at trace time, naming the rig file and the section or field.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import jax
import jax.numpy as jnp

from wdopt.design.problems import camera_accuracy as ca
from wdopt.models import blade as bl
from wdopt.models import camera as cm
from wdopt.models import gimbal as gm
from wdopt.report import rig as report
from wdopt.rigs import Rig

# camera_accuracy's noise defaults (the Li rig's camera_tilt problem writes the same values);
# tests/sweep/test_functions.py checks they still equal the builder's defaults.
LI_NOISE = {
    "pixel_error_px": 1.0 / math.sqrt(12.0),
    "height_vibration_m": 0.010,
    "tilt_vibration_rad": math.radians(0.5),
}


def _where(rig: Rig) -> str:
    return rig.source or rig.name or "rig"


def _camera(rig: Rig) -> cm.PinholeCamera:
    if rig.camera is None:
        raise ValueError(f"{_where(rig)}: the rig has no [camera] section")
    return rig.camera


def _footprint(rig: Rig) -> jax.Array:
    # Corners: far-left, far-right, near-right, near-left (camera.ground_footprint).
    return cm.ground_footprint(_camera(rig))


def nearest_ground_ahead_m(rig: Rig) -> jax.Array:
    """Return the footprint's smallest x, metres."""
    return jnp.min(_footprint(rig)[:, 0])


def farthest_ground_ahead_m(rig: Rig) -> jax.Array:
    """Return the footprint's largest x, metres."""
    return jnp.max(_footprint(rig)[:, 0])


def footprint_length_m(rig: Rig) -> jax.Array:
    """Return the footprint's extent along x, metres."""
    x = _footprint(rig)[:, 0]
    return jnp.max(x) - jnp.min(x)


def footprint_width_near_m(rig: Rig) -> jax.Array:
    """Return the near edge's width (near-left y minus near-right y), metres."""
    fp = _footprint(rig)
    return fp[3, 1] - fp[2, 1]


def footprint_width_far_m(rig: Rig) -> jax.Array:
    """Return the far edge's width (far-left y minus far-right y), metres."""
    fp = _footprint(rig)
    return fp[0, 1] - fp[1, 1]


def gsd_m_per_px(rig: Rig, row: str) -> jax.Array:
    """Return the GSD [u, v] (2,), m/px, at the image's bottom or top centre (as the report)."""
    cam = _camera(rig)
    v = cam.image_height_px - 1.0 if row == "bottom" else 0.0
    pixel = jnp.array([(cam.image_width_px - 1) / 2, v])
    return cm.ground_sampling_distance(cam, pixel)


def _rows_y(rig: Rig) -> jax.Array:
    f = rig.field
    if not f.rows:
        raise ValueError(f"{_where(rig)}: [field] rows is needed for a row's view")
    if f.rows > 1 and f.row_spacing_m is None:
        raise ValueError(f"{_where(rig)}: [field] row_spacing is needed for {f.rows} rows")
    spacing = 0.0 if f.row_spacing_m is None else f.row_spacing_m
    return (jnp.arange(f.rows) - (f.rows - 1) / 2) * spacing  # report.worked_row_positions_m


def _row_intervals(rig: Rig) -> tuple[jax.Array, jax.Array]:
    return cm.footprint_row_interval(_footprint(rig), _rows_y(rig))


def visible_row_length_min_m(rig: Rig) -> jax.Array:
    """Return the shortest visible length of the worked rows, metres (0 for a row not seen)."""
    lo, hi = _row_intervals(rig)
    seen = jnp.isfinite(lo)
    return jnp.min(jnp.where(seen, jnp.where(seen, hi, 0.0) - jnp.where(seen, lo, 0.0), 0.0))


def row_ground_ahead_min_m(rig: Rig) -> jax.Array:
    """Return the smallest x at which a worked row enters the footprint, metres (NaN: unseen)."""
    lo, _ = _row_intervals(rig)
    return jnp.min(lo)


def crop_position_error_rms_m(rig: Rig) -> jax.Array:
    """Return camera_accuracy's objective at :data:`LI_NOISE`, metres."""
    _camera(rig)
    f = rig.field
    spacing = f.plant_spacing_max_m if f.plant_spacing_max_m is not None else f.plant_spacing_m
    if spacing is None:
        raise ValueError(f"{_where(rig)}: [field] needs plant_spacing_max or plant_spacing")
    _rows_y(rig)
    params: dict[str, Any] = {k: jnp.asarray(v) for k, v in LI_NOISE.items()}
    params["plant_spacing_max_m"] = jnp.asarray(spacing)
    problem = ca.BUILDER.build(rig, (), params, {"square_pixels": True})
    return jnp.reshape(problem.objective(rig, params), ())


def _blade(rig: Rig) -> bl.RotatingTool:
    if rig.blade is None:
        raise ValueError(f"{_where(rig)}: the rig has no [blade] section")
    return rig.blade


def speed_ratio(rig: Rig) -> jax.Array:
    """Return Zhang's lambda of the rig's tool."""
    return bl.speed_ratio(_blade(rig))


def theta_max_rad(rig: Rig) -> jax.Array:
    """Return the tine angle of the loop's first vertical tangent, rad."""
    return bl.theta_max_rad(_blade(rig))


def loop_length_m(rig: Rig) -> jax.Array:
    """Return the loop length along travel, metres."""
    return bl.loop_length_m(_blade(rig))


def loop_depth_m(rig: Rig) -> jax.Array:
    """Return the loop extent across travel, metres."""
    return bl.loop_depth_m(_blade(rig))


def advance_per_rev_m(rig: Rig) -> jax.Array:
    """Return the axis advance per revolution, metres."""
    return bl.advance_per_rev_m(_blade(rig))


def advance_per_tine_m(rig: Rig) -> jax.Array:
    """Return the axis advance per tine, metres."""
    return bl.advance_per_tine_m(_blade(rig))


def _gimbals(rig: Rig) -> tuple[gm.Gimbal, ...]:
    if not rig.gimbals:
        raise ValueError(f"{_where(rig)}: the rig has no [[gimbal]] entries")
    return rig.gimbals


def gimbal_worst_resolution_m(rig: Rig, model: str) -> jax.Array:
    """Return the worst [x, y] ground resolution (2,) over every gimbal's reach, metres.

    Separable: eqn 1's cells (the report's ``ground_resolution_m``); exact: the smooth step
    length (the report's ``ground_resolution_exact_m``). Closed-form worst points
    (:func:`wdopt.models.gimbal.worst_ground_resolution_m`), not the report's 81 x 81 map.
    """
    if model == "separable":
        per = [gm.worst_ground_resolution_m(g, model="separable") for g in _gimbals(rig)]
    else:
        per = [gm.worst_ground_resolution_m(g, model="exact", smooth=True) for g in _gimbals(rig)]
    return functools.reduce(jnp.maximum, per)


def _quantisation_errors(rig: Rig) -> jax.Array:
    n = report._GIMBAL_MAP_POINTS  # the report's map, so the numbers agree
    return jnp.stack(
        [
            gm.pointing_error_m(g, gm.coverage_grid(g, nx=n, ny=n), model="exact", mode="round")
            for g in _gimbals(rig)
        ]
    )


def quantisation_error_max_m(rig: Rig) -> jax.Array:
    """Return the largest rounded-beam miss over the gimbals' maps, metres."""
    return jnp.max(_quantisation_errors(rig))


def quantisation_error_mean_m(rig: Rig) -> jax.Array:
    """Return the mean rounded-beam miss over the gimbals' maps, metres."""
    return jnp.mean(_quantisation_errors(rig))
