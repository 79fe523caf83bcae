"""Sampled exact forms of :mod:`wdopt.models.blade`: tine stem clearance and the swept band.

Both minimise the distance from a point to the tine tip paths over the whole pass (samples, then
Newton; :func:`wdopt.models._trochoid.min_distance_to_tips`). They run as ``eqx.filter_jit`` cores:
the tool's numeric fields are float arrays (``_fields``) and the scalar arguments are converted
here, so repeated eager calls with other values compile once.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from . import _trochoid as tr
from ._blade_tools import TineRotor
from ._fields import as_float

_NEWTON_STEPS = 8


def stem_clearance_m(
    rotor: TineRotor, stem_xy_m: ArrayLike, stem_radius_m: ArrayLike, *, samples: int = 2048
) -> Array:
    """Return the clearance between the tine tips and round stems over the whole pass, metres.

    clearance = min over tines and times of |tip(t) - c| - stem_radius - tine_width / 2; negative
    means the stem is hit (by that depth). The tine is modelled as a round tip of diameter
    tine_width on its path.

    Method: per tine, ``samples`` (static) equally spaced times over the window in which the axis
    is within 2R + |c_y - axis_lateral| of the stem along x (outside it no tip can be the closest),
    then safeguarded Newton steps on d/dt |p(t) - c|^2 = 0 from the best sample. The value is
    continuous-exact (to float rounding) whenever that sample lies in the basin of the global
    minimum, i.e. the sampling resolves the path near the stem: the arc per sample is at most
    2 R (1 + lambda)(2 + |c_y - a| / R) / (lambda samples). The gradient is the envelope-theorem
    one: the minimising time is held fixed.

    Args:
        rotor: the tine rotor.
        stem_xy_m: stem centres (..., 2) in the ground frame.
        stem_radius_m: stem radii, broadcastable to stem_xy_m[..., 0].
        samples: time samples per tine (static).

    Returns:
        Clearances of the broadcast shape, metres.
    """
    stems = jnp.asarray(stem_xy_m, dtype=jnp.result_type(stem_xy_m, float))
    flat = stems.reshape(-1, 2)
    dmin = _min_distances(rotor, flat, samples).reshape(stems.shape[:-1])
    return dmin - stem_radius_m - 0.5 * jnp.asarray(rotor.tine_width_m)


@eqx.filter_jit
def _min_distances(rotor: TineRotor, points: Array, samples: int) -> Array:
    """Return the minimum tip distance (P,) to each of the points (P, 2)."""
    offsets = rotor.phase_rad + tr.tine_offsets_rad(rotor.tine_count)
    args = (rotor.radius_m, rotor.spin_rad_per_s, rotor.forward_speed_m_per_s, rotor.axis_lateral_m)

    def one(c: Array) -> Array:
        return tr.min_distance_to_tips(*args, offsets, c, samples=samples, steps=_NEWTON_STEPS)

    return jax.vmap(one)(points)


def swept_band_fraction(
    rotor: TineRotor,
    plant_x0_m: ArrayLike,
    plant_x1_m: ArrayLike,
    band_half_width_m: ArrayLike,
    protect_radius_m: ArrayLike,
    *,
    sharpness_m: ArrayLike = 1e-3,
    grid: tuple[int, int] = (64, 32),
    samples: int = 1024,
    chunk: int = 256,
) -> Array:
    """Return the smooth fraction of the intra-row band that some tine sweeps, dimensionless.

    The band is |y| <= band_half_width between plants at (x0, 0) and (x1, 0), less the discs of
    protect_radius around the plants. A band point q counts as swept when its distance d to the
    nearest tine path is below tine_width / 2. Smoothly: swept(q) = sigmoid((w/2 - d) / sharpness),
    in_band(q) = prod_plants sigmoid((|q - plant| - protect_radius) / sharpness), and the fraction
    is sum(in_band * swept) / sum(in_band) over a static cell-centred grid (nx, ny) of band points.

    As sharpness -> 0 this tends to the hard area fraction counted on the grid, which converges to
    the true area fraction as the grid is refined (error of order the cell size times the boundary
    length over the band area). d is computed as in :func:`stem_clearance_m` (``samples`` per tine
    over the pass window, then Newton), so it is the exact distance to the trochoids, not to a
    polyline whose corners would put kinks into the gradient.

    Args:
        rotor: the tine rotor.
        plant_x0_m, plant_x1_m: x of the two plants (x0 < x1) on the row line, metres.
        band_half_width_m: half width of the intra-row band, metres.
        protect_radius_m: radius of the protected disc around each plant, metres.
        sharpness_m: length scale of the sigmoids (> 0), metres.
        grid: (nx, ny) band points along and across the row (static).
        samples: time samples per tine and band point (static).
        chunk: band points per ``lax.map`` batch (static); bounds memory.
    """
    scalars = (plant_x0_m, plant_x1_m, band_half_width_m, protect_radius_m, sharpness_m)
    floats = (as_float(s) for s in scalars)  # traced, not static, in the compiled core
    return _swept_band(rotor, *floats, grid=grid, samples=samples, chunk=chunk)


@eqx.filter_jit
def _swept_band(
    rotor: TineRotor,
    x0: ArrayLike,
    x1: ArrayLike,
    b: ArrayLike,
    protect_radius_m: ArrayLike,
    sharpness_m: ArrayLike,
    *,
    grid: tuple[int, int],
    samples: int,
    chunk: int,
) -> Array:
    w = jnp.asarray(rotor.tine_width_m)
    x0, x1, b = jnp.asarray(x0), jnp.asarray(x1), jnp.asarray(b)
    nx, ny = grid
    qx = x0 + (jnp.arange(nx) + 0.5) / nx * (x1 - x0)
    qy = -b + (jnp.arange(ny) + 0.5) / ny * (2.0 * b)
    q = jnp.stack(jnp.meshgrid(qx, qy, indexing="ij"), axis=-1).reshape(-1, 2)

    offsets = rotor.phase_rad + tr.tine_offsets_rad(rotor.tine_count)
    args = (rotor.radius_m, rotor.spin_rad_per_s, rotor.forward_speed_m_per_s, rotor.axis_lateral_m)

    def one(c: Array) -> Array:
        return tr.min_distance_to_tips(*args, offsets, c, samples=samples, steps=_NEWTON_STEPS)

    d = jax.lax.map(one, q, batch_size=min(chunk, nx * ny))
    swept = jax.nn.sigmoid((0.5 * w - d) / sharpness_m)
    in_band = jnp.ones_like(d)
    for px in (x0, x1):
        gap = tr.safe_norm(q - jnp.stack([px, jnp.zeros_like(px)]))
        in_band = in_band * jax.nn.sigmoid((gap - protect_radius_m) / sharpness_m)
    return jnp.sum(in_band * swept) / jnp.sum(in_band)
