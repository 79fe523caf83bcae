"""Smooth sampled forms of :mod:`wdopt.models.blade`, for design by gradient.

The exact forms (``_blade_clearance``) take minima over tines and passes (sample, pick the best
local minima, Newton): their values are right but their gradients jump where the nearest pass
changes, and a design optimum often sits exactly there (a stem centred between two tine
crossings). The forms here sample the tip paths densely over the pass and combine the samples
smoothly, so they are smooth in every parameter; they converge to the exact ones as samples grow
and softness shrinks.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array
from jax.custom_derivatives import SymbolicZero
from jax.typing import ArrayLike

from . import _trochoid as tr
from ._blade_tools import TineRotor
from ._blade_trochoid import tine_tip_positions


def _pass_samples(rotor: TineRotor, x_lo: Array, x_hi: Array, samples: int) -> Array:
    """Return tip positions (N * samples, 2) while the axis is within 2R + |a| of [x_lo, x_hi].

    At v = 0 the tips go round a fixed circle, so one revolution is sampled (as the exact forms
    do), at ``samples`` equally spaced times that do not repeat its first point.
    """
    v = jnp.asarray(rotor.forward_speed_m_per_s)
    reach = 2.0 * jnp.asarray(rotor.radius_m) + jnp.abs(jnp.asarray(rotor.axis_lateral_m))
    is_moving = v > 0.0
    v_safe = jnp.where(is_moving, v, 1.0)  # double-where: no division by v = 0, nor in the gradient
    half_rev = jnp.pi / jnp.asarray(rotor.spin_rad_per_s)
    t_lo = jnp.where(is_moving, (x_lo - reach) / v_safe, -half_rev)
    t_hi = jnp.where(is_moving, (x_hi + reach) / v_safe, half_rev * (1.0 - 2.0 / samples))
    t = jnp.linspace(t_lo, t_hi, samples)
    return tine_tip_positions(rotor, t).reshape(-1, 2)


@jax.custom_jvp
def _soft_min_distance(points: Array, tips: Array, softness: Array) -> Array:
    """Return -softness log sum_k exp(-|tip_k - q| / softness) for each point q, (Q,), metres.

    The same value as ``-softness * logsumexp(-safe_norm(tips - q) / softness)`` per point, written
    as one broadcast (Q, K) block instead of a vmap over points, with the shift by the nearest
    distance (the value does not depend on it): XLA fuses it into a few passes over the block,
    4-6x faster than the vmapped form (benchmarks/bench_tine_design.py). Distances use the
    double-where square root of :func:`wdopt.models._trochoid.safe_sqrt`, so a tip exactly on a
    point has a zero gradient.

    The derivative is written out (:func:`_soft_min_jvp`) instead of traced through the block:
    the tangent is d value = sum_k w_k d|tip_k - q| + (value - sum_k w_k d_k) / softness
    d softness with the soft-max weights w_k, one weighted reduction over the block, and it is
    differentiated again by autodiff where a second order is needed. Same numbers as autodiff
    through the block to ~1e-15; the tine_design objective's gradient 45 -> 37 ms (forward
    5 ms). What keeps it at ~7x the forward pass is XLA on CPU: two reductions over one shared
    (Q, K) producer run ~7x slower than either alone (measured), and the primal and tangent
    reductions share the distances.
    """
    return _soft_min_block(points, tips, softness)[-1]


def _soft_min_block(points: Array, tips: Array, softness: Array) -> tuple[Array, ...]:
    """Return offsets dx, dy, distances d, weights e (Q, K), sum of e (Q,), soft minimum (Q,).

    The weights e = exp((nearest - d) / softness) are shifted by the nearest distance, which
    cancels in the value and in the normalised weights e / sum(e).
    """
    dx = points[:, None, 0] - tips[None, :, 0]
    dy = points[:, None, 1] - tips[None, :, 1]
    d = tr.safe_sqrt(dx * dx + dy * dy)
    nearest = jnp.min(d, axis=1)
    e = jnp.exp((nearest[:, None] - d) / softness)
    total = jnp.sum(e, axis=1)
    return dx, dy, d, e, total, nearest - softness * jnp.log(total)


@functools.partial(_soft_min_distance.defjvp, symbolic_zeros=True)
def _soft_min_jvp(primals: tuple[Array, Array, Array], tangents: tuple[Any, Any, Any]) -> Any:
    """Tangent of the soft minimum, linear in the tangents of points, tips and softness.

    Zero tangents arrive symbolic and their terms are left out (a design solve moves the tips
    only). The weighted sum is one elementwise expression reduced over the tips.
    """
    points, tips, softness = primals
    d_points, d_tips, d_soft = tangents
    dx, dy, d, e, total, value = _soft_min_block(points, tips, softness)
    pos = d > 0.0
    u = jnp.where(pos, e / jnp.where(pos, d, 1.0), 0.0)
    tx = jnp.zeros_like(dx)
    ty = jnp.zeros_like(dy)
    if not isinstance(d_points, SymbolicZero):
        tx, ty = tx + d_points[:, None, 0], ty + d_points[:, None, 1]
    if not isinstance(d_tips, SymbolicZero):
        tx, ty = tx - d_tips[None, :, 0], ty - d_tips[None, :, 1]
    d_value = jnp.sum(u * (dx * tx + dy * ty), axis=1) / total
    if not isinstance(d_soft, SymbolicZero):
        wd = jnp.sum(e * d, axis=1) / total
        d_value = d_value + (value - wd) / softness * d_soft
    return value, d_value


def stem_clearance_smooth_m(
    rotor: TineRotor,
    stem_xy_m: ArrayLike,
    stem_radius_m: ArrayLike,
    *,
    softness_m: ArrayLike = 5e-4,
    samples: int = 1024,
) -> Array:
    """Return a smooth, conservative stem clearance (...), metres.

    -softness log sum exp(-|tip_k - c| / softness) over ``samples`` tip positions per tine across
    the pass, minus stem radius and half the tine width. The log-sum-exp lies in [min - softness
    ln(K), min] over the K samples, and the samples near the closest approach dominate it, so it
    errs on the safe side by about softness ln(samples near the minimum) (a few softness); the
    sampled minimum itself is within (arc per sample)^2 / (8 d) of the exact one.

    Args:
        rotor: the tine rotor (at forward speed 0, one revolution is sampled).
        stem_xy_m: stem centres (..., 2).
        stem_radius_m: stem radius, broadcastable to stem_xy_m[..., 0].
        softness_m: temperature of the smooth minimum (> 0).
        samples: time samples per tine (static).
    """
    stems = jnp.asarray(stem_xy_m, dtype=jnp.result_type(stem_xy_m, float))
    flat = stems.reshape(-1, 2)
    soft = jnp.asarray(softness_m)

    def one(c: Array) -> Array:
        tips = _pass_samples(rotor, c[0], c[0], samples)
        return _soft_min_distance(c[None, :], tips, soft)[0]

    d = jax.vmap(one)(flat).reshape(stems.shape[:-1])
    return d - stem_radius_m - 0.5 * jnp.asarray(rotor.tine_width_m)


def swept_band_fraction_smooth(
    rotor: TineRotor,
    plant_x0_m: ArrayLike,
    plant_x1_m: ArrayLike,
    band_half_width_m: ArrayLike,
    protect_radius_m: ArrayLike,
    *,
    sharpness_m: ArrayLike = 2e-3,
    softness_m: ArrayLike = 5e-4,
    grid: tuple[int, int] = (32, 16),
    samples: int = 512,
) -> Array:
    """Return a smooth fraction of the intra-row band the tines sweep, dimensionless.

    As :func:`swept_band_fraction` (same band, protected discs, cell-centred grid, swept(q) =
    sigmoid((w/2 - d) / sharpness)), but d is the smooth minimum -softness log sum exp(-|tip_k -
    q| / softness) over the tip samples k of all tines across the pass instead of the exact
    distance to the nearest path. It is smooth in every parameter; d errs low by about softness
    ln(samples near the closest approach) (so strips look that much wider), and the sampled
    minimum errs high by at most (arc per sample)^2 / (4 w). It tends to the exact fraction as
    softness and sharpness -> 0 with the samples refined.

    Args:
        rotor: the tine rotor (at forward speed 0, one revolution is sampled).
        plant_x0_m, plant_x1_m: x of the two plants (x0 < x1), metres.
        band_half_width_m: half width of the band, metres.
        protect_radius_m: protected radius around each plant, metres.
        sharpness_m: edge width of the swept and protected sigmoids (> 0).
        softness_m: temperature of the smooth minimum over samples (> 0).
        grid: (nx, ny) band points (static).
        samples: time samples per tine across the pass (static).
    """
    x0, x1 = jnp.asarray(plant_x0_m, float), jnp.asarray(plant_x1_m, float)
    b = jnp.asarray(band_half_width_m, float)
    nx, ny = grid
    qx = x0 + (jnp.arange(nx) + 0.5) / nx * (x1 - x0)
    qy = -b + (jnp.arange(ny) + 0.5) / ny * (2.0 * b)
    q = jnp.stack(jnp.meshgrid(qx, qy, indexing="ij"), axis=-1).reshape(-1, 2)
    tips = _pass_samples(rotor, x0, x1, samples)
    w = jnp.asarray(rotor.tine_width_m)
    soft = jnp.asarray(softness_m)

    s = jax.nn.sigmoid((0.5 * w - _soft_min_distance(q, tips, soft)) / sharpness_m)
    in_band = jnp.ones_like(s)
    for px in (x0, x1):
        gap = tr.safe_norm(q - jnp.stack([px, jnp.zeros_like(px)]))
        in_band = in_band * jax.nn.sigmoid((gap - protect_radius_m) / sharpness_m)
    return jnp.sum(in_band * s) / jnp.sum(in_band)
