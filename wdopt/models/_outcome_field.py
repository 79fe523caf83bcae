"""The stochastic row of :mod:`wdopt.models.outcome`: its statistics and the fixed draws.

A row's statistics (:class:`RowStats`) are SI values; the randomness is drawn once from a key as
standard uniforms and normals (:class:`RowDraws`) and mapped to the field by reparameterisation
(spacing = lo + (hi - lo) u, error = sigma z), so a model that averages over the draws is a smooth
function of every statistic except the gap rate (a gap is the step u < gap_rate).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ._fields import float_field

# Consecutive crop positions a sample looks at: one interval plus up to two gaps in it.
_SPACINGS = 3


class RowStats(eqx.Module):
    """Statistics of a crop row and of the crop positions the controller sees, SI units.

    Attributes:
        spacing_m: mean crop spacing along the row.
        spacing_width_m: uniform law: half the range (spacing in spacing_m +- width); Gaussian
            law: the standard deviation (cut at 3 sigma).
        gap_rate: probability that a crop position is empty (not differentiated).
        stem_radius_m: the stems' radius (what a tool must not touch).
        canopy_min_m, canopy_max_m: the crops' canopy radius, uniform.
        weed_min_m, weed_max_m: the weeds' radius, uniform.
        weed_clearance_m: no weed's disc comes closer than this to a crop's canopy disc.
        band_half_width_m: weeds count within |y - row| <= this (the tool's control width / 2).
        error_x_m, error_y_m: 1-sigma error of a measured crop position along and across the row.
        bias_x_m: mean error of a measured crop position along the row (measured - true).
        spacing_law: "uniform" or "gaussian" (static).
    """

    spacing_m: ArrayLike = float_field()
    spacing_width_m: ArrayLike = float_field()
    stem_radius_m: ArrayLike = float_field()
    band_half_width_m: ArrayLike = float_field()
    gap_rate: ArrayLike = float_field(default=0.0)
    canopy_min_m: ArrayLike = float_field(default=0.05)
    canopy_max_m: ArrayLike = float_field(default=0.07)
    weed_min_m: ArrayLike = float_field(default=0.004)
    weed_max_m: ArrayLike = float_field(default=0.008)
    weed_clearance_m: ArrayLike = float_field(default=0.01)
    error_x_m: ArrayLike = float_field(default=0.0)
    error_y_m: ArrayLike = float_field(default=0.0)
    bias_x_m: ArrayLike = float_field(default=0.0)
    spacing_law: str = eqx.field(static=True, default="uniform")

    def __check_init__(self) -> None:
        if self.spacing_law not in ("uniform", "gaussian"):
            raise ValueError(
                f"RowStats.spacing_law must be 'uniform' or 'gaussian', got {self.spacing_law!r}"
            )


class RowDraws(NamedTuple):
    """Standard draws of ``samples`` row intervals with ``weeds`` weed candidates each.

    Attributes:
        spacing: (S, 3) uniforms (uniform law) or normals (Gaussian law) of the spacings.
        gap: (S, 2) uniforms: the second and third crop position are empty when below gap_rate.
        canopy: (S, 2) uniforms of the two crops' canopy radii.
        error: (S, 2) normals of the measured stem's error along and across the row.
        slip: (S,) uniforms: where in its phase slip the controller puts the stem.
        weed: (S, W, 3) uniforms of each weed candidate's x, y and radius.
    """

    spacing: Array
    gap: Array
    canopy: Array
    error: Array
    slip: Array
    weed: Array


def draw_row(key: Array, samples: int, weeds: int, spacing_law: str = "uniform") -> RowDraws:
    """Return the fixed standard draws of :class:`RowDraws` (shapes static)."""
    k = jax.random.split(key, 6)
    shape = (samples, _SPACINGS)
    if spacing_law == "gaussian":
        spacing = jnp.clip(jax.random.normal(k[0], shape), -3.0, 3.0)
    else:
        spacing = jax.random.uniform(k[0], shape)
    return RowDraws(
        spacing=spacing,
        gap=jax.random.uniform(k[1], (samples, _SPACINGS - 1)),
        canopy=jax.random.uniform(k[2], (samples, 2)),
        error=jax.random.normal(k[3], (samples, 2)),
        slip=jax.random.uniform(k[4], (samples,)),
        weed=jax.random.uniform(k[5], (samples, weeds, 3)),
    )


def interval_m(stats: RowStats, spacing: Array, gap: Array) -> Array:
    """Distance from a crop to the next present one (..,), from draws (.., 3) and (.., 2).

    Position k + 1 is empty with probability gap_rate; at most two empty positions in a row are
    modelled (their probability gap_rate^3 is dropped).
    """
    mean, width = jnp.asarray(stats.spacing_m), jnp.asarray(stats.spacing_width_m)
    z = spacing if stats.spacing_law == "gaussian" else 2.0 * spacing - 1.0
    s = mean + width * z
    empty = jax.lax.stop_gradient((gap < stats.gap_rate).astype(s.dtype))
    return s[..., 0] + empty[..., 0] * (s[..., 1] + empty[..., 1] * s[..., 2])


def uniform_between(lo: ArrayLike, hi: ArrayLike, u: Array) -> Array:
    """lo + (hi - lo) u: a uniform draw reparameterised."""
    lo_a, hi_a = jnp.asarray(lo), jnp.asarray(hi)
    return jnp.asarray(lo_a + (hi_a - lo_a) * u)
