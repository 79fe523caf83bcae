"""The stochastic row of :mod:`wdopt.models.outcome`: its statistics and the quadrature over it.

A row's statistics (:class:`RowStats`) are SI values. The expectations over the row are
deterministic quadratures, not Monte Carlo draws, so that an expected outcome is a smooth
function of the design and of every statistic:

* the crop interval (one spacing, or two or three where positions are empty): Gauss-Legendre
  nodes on the pieces of its range between the kinks of the integrand (the density's, and the
  spacings where the controller's spin law hits its range, which the caller passes), weighted by
  the density (:func:`interval_quadrature`);
* a weed's chance to lie outside a crop's canopy disc: the exact distribution of canopy radius
  plus weed radius, two uniforms (:func:`outside_canopy_probability`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from ._fields import float_field

_WIDTH_FLOOR_M = 1e-6  # a zero spread is a point mass: kept as a 1 um range (densities finite)


class RowStats(eqx.Module):
    """Statistics of a crop row and of the crop positions the controller sees, SI units.

    Attributes:
        spacing_m: mean crop spacing along the row.
        spacing_width_m: uniform law: half the range (spacing in spacing_m +- width); Gaussian
            law: the standard deviation (truncated at 3 sigma).
        gap_rate: probability that a crop position is empty.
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


def _irwin_hall(u: Array, k: int) -> Array:
    """Density (unnormalised) of the sum of k standard uniforms at u in [0, k], k = 1, 2, 3."""
    if k == 1:
        return jnp.ones_like(u)
    if k == 2:
        return jnp.where(u < 1.0, u, 2.0 - u)
    return jnp.where(u < 1.0, 0.5 * u**2, jnp.where(u < 2.0, 0.5 * (-2.0 * u**2 + 6.0 * u - 3.0),
                                                    0.5 * (3.0 - u) ** 2))  # fmt: skip


def interval_quadrature(stats: RowStats, kinks_m: Array, nodes: int, gaps: int
                        ) -> tuple[Array, Array]:  # fmt: skip
    """Return nodes and weights (M,) of the distance from a crop to the next present one.

    Position k + 1 is empty with probability gap_rate; ``gaps`` (static, 0-2) consecutive empty
    positions are modelled: interval = 1, 2 or 3 spacings with probability 1 - g, g (1 - g), g^2
    (the g^2 term takes the rest). The k-spacing interval's law: k uniforms summed (Irwin-Hall,
    kinks at its 1/k steps) or a Gaussian (truncated at 3 sigma, renormalised). Its range is cut
    at the density's kinks and at ``kinks_m`` (K,) (the integrand's), and each piece gets
    ``nodes`` Gauss-Legendre nodes, so a kink moving with the design moves a piece end, not
    across a node. The weights sum to 1.
    """
    x, wq = (jnp.asarray(a) for a in np.polynomial.legendre.leggauss(nodes))
    mean = jnp.asarray(stats.spacing_m)
    width = jnp.maximum(jnp.asarray(stats.spacing_width_m), _WIDTH_FLOOR_M)
    g = jnp.asarray(stats.gap_rate)
    probs = [1.0 - g, g * (1.0 - g), g * g][: gaps + 1]
    if gaps < 2:
        probs[-1] = probs[-1] + (g * (1.0 - g) if gaps == 0 else 0.0) + g * g
    s_all, w_all = [], []
    for k, prob in zip(range(1, gaps + 2), probs, strict=True):
        if stats.spacing_law == "gaussian":
            half = 3.0 * width * jnp.sqrt(float(k))
            lo, hi = k * mean - half, k * mean + half
            inner = jnp.zeros(0)
        else:
            lo, hi = k * (mean - width), k * (mean + width)
            inner = lo + 2.0 * width * jnp.arange(1, k)
        breaks = jnp.sort(jnp.concatenate([jnp.stack([lo, hi]), inner,
                                           jnp.clip(kinks_m, lo, hi)]))  # fmt: skip
        a, b = breaks[:-1, None], breaks[1:, None]
        s = 0.5 * (a + b) + 0.5 * (b - a) * x
        if stats.spacing_law == "gaussian":
            dens = jnp.exp(-0.5 * ((s - k * mean) / (width * jnp.sqrt(float(k)))) ** 2)
        else:
            dens = _irwin_hall((s - lo) / (2.0 * width), k)
        w = 0.5 * (b - a) * wq * dens
        s_all.append(s.reshape(-1))
        w_all.append(prob * w.reshape(-1) / jnp.sum(w))
    return jnp.concatenate(s_all), jnp.concatenate(w_all)


def _ramp2(x: Array) -> Array:
    return jnp.square(jnp.maximum(x, 0.0))


def outside_canopy_probability(stats: RowStats, distance_m: Array) -> Array:
    """P(a weed at this distance from a crop's centre lies beyond its canopy reach), exactly.

    Reach = canopy radius + weed clearance + weed radius, the radii independent uniforms: the CDF
    of a sum of two uniforms (piecewise quadratic, C1). Widths are floored at 1 um.
    """
    a1, a2 = jnp.asarray(stats.canopy_min_m), jnp.asarray(stats.weed_min_m)
    b1 = jnp.maximum(jnp.asarray(stats.canopy_max_m), a1 + _WIDTH_FLOOR_M)
    b2 = jnp.maximum(jnp.asarray(stats.weed_max_m), a2 + _WIDTH_FLOOR_M)
    t = distance_m - stats.weed_clearance_m
    cdf = _ramp2(t - a1 - a2) - _ramp2(t - b1 - a2) - _ramp2(t - a1 - b2) + _ramp2(t - b1 - b2)
    return jnp.clip(cdf / (2.0 * (b1 - a1) * (b2 - a2)), 0.0, 1.0)
