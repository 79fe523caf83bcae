"""Expected weed control and seedling damage of a tine rotor (Zhang 2025 eq. (30)) over a row.

Definitions (the simulated trial's): a weed counts when its centre lies in the band |y| <= b; it
is removed when a tine tip passes within w_weed / 2 of its centre (w_weed the working width,
default the tine width w), P_C = removed / counted. A crop is damaged when a tip passes closer
than stem radius + w / 2 to its stem centre, P_D = damaged / crops. An interval runs from a crop
A at x = 0 to the next present crop B at x = s.

The controller (``wdopt.runtime.controllers.tines``), as this model has it:

* spin: one tine per plant, omega = 2 pi v / (N s), clipped into the drive's range shrunk by the
  law's margin, held over the interval and B's pass (the ramps between passes are not modelled);
* pass phase: B passes (the axis abeam its *measured* position) at one of the two symmetric
  phases, tine 0 across the row or half a pitch off (the controller's DP finds these as its best
  bins), weighted by a softmax of B's error-free clearance at each over ``slot_softness``; where
  the clipped spin cannot turn a whole pitch in the interval the phase slips by
  ``pitch - omega s / v`` and B lands uniformly within that slip of the slot (the DP spreads it);
* B's measured position is off by bias_x + error_x z along the row (speed jitter folded into
  error_x by :func:`wdopt.models.outcome.row_stats_from_trial`).

So the stem sits at xi from where the pattern expects it: xi = -(bias + sigma z) + (v / omega)
slip (u - 1/2), a Gaussian convolved with a uniform, whose CDF F is closed-form. With the
pattern phased at the slot, the stem's clearance c(xi) (exact distance to the trochoids:
samples in the window where a tip can be near, then Newton) is found on a grid
of xi over the error's support; its roots are refined by Newton, and P(clear) = sum over the
roots of +-F(root): exact in the error law, smooth in the design (a root's design gradient by
the implicit function theorem). A floor ``contact_softness`` on sigma keeps it smooth with no
error.

Quadrature (deterministic: the same value every call): the interval s by Gauss-Legendre nodes on
the pieces of its range between the spacings where the spin law clips (so the kink of the
clipped spin never crosses a node; :func:`._outcome_field.interval_quadrature`, gaps included
with their probabilities); weeds on a fixed cell-centred grid over [0, s] x [-b, b], weighted by
the exact probability of lying outside both canopy discs (canopy + clearance + weed radius), a
weed removed by sigmoid((w_weed / 2 - d) / tau), tau = max(contact softness, half the grid cell),
so the grid sum of the soft edge has no ripple as the pattern moves (error ~exp(-2 pi^2 tau / h)).
E[P_C] pools the weeds of all intervals (each weighted by its area, as a trial pools its weeds),
E[P_D] averages over the B crops.

Approximated: the crops stand on the row line; crops beyond A and B do not exclude weeds of this
interval; weeds near A are swept by the rotor as phased for B; at most two consecutive gaps;
P_C is taken with the pattern at the mean stem offset (the error's spread and the slip's spread
are applied to the stem only: they move weeds near the canopies in or out of reach, a second
order effect on P_C); the soft removal edge widens the strip slightly (by tau ln(1 + e^(-w / 2
tau)) per side); the lateral error does not move tines that run above the row.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array
from jax.scipy.special import ndtr
from jax.typing import ArrayLike

from . import _trochoid as tr
from ._blade_tools import TineRotor
from ._fields import float_field
from ._outcome_field import RowStats, interval_quadrature, outside_canopy_probability

SLOT_FRACTIONS = (0.0, 0.5)  # tine 0 across the row, or the stem centred between two tines
_NEWTON = 6  # Newton steps of a tip distance
_ROOT_NEWTON = 4  # Newton steps of a clearance root along xi
_SLOPE_FLOOR = 0.05  # |dc/dxi| floor of the implicit gradient at a near-tangent root


class SpinLaw(eqx.Module):
    """The tine controller's spin law as the outcome model has it, SI units.

    Attributes:
        spin_min_rad_per_s, spin_max_rad_per_s: the drive's spin range.
        margin: the plan keeps this fraction inside the range (the controller's spin_margin).
        slot_softness_m: temperature of the softmax between the two symmetric pass phases.
    """

    spin_min_rad_per_s: ArrayLike = float_field()
    spin_max_rad_per_s: ArrayLike = float_field()
    margin: ArrayLike = float_field(default=0.015)
    slot_softness_m: ArrayLike = float_field(default=0.002)


def spin_law_of(rotor: TineRotor) -> SpinLaw:
    """Return the rotor drive's spin law (its spin range); raise ValueError without one."""
    d = rotor.drive
    if d is None or d.spin_min_rad_per_s is None or d.spin_max_rad_per_s is None:
        raise ValueError("TineRotor.drive needs spin_min_rad_per_s and spin_max_rad_per_s")
    return SpinLaw(d.spin_min_rad_per_s, d.spin_max_rad_per_s)


def _range(law: SpinLaw) -> tuple[Array, Array]:
    lo = jnp.asarray(law.spin_min_rad_per_s) * (1.0 + law.margin)
    return lo, jnp.asarray(law.spin_max_rad_per_s) * (1.0 - law.margin)


def synchronous_spin(rotor: TineRotor, law: SpinLaw, speed: ArrayLike, spacing: ArrayLike
                     ) -> Array:  # fmt: skip
    """The law's spin for a crop interval: 2 pi v / (N s) clipped into the range (shrunk)."""
    lo, hi = _range(law)
    return jnp.clip(2.0 * jnp.pi * jnp.asarray(speed) / (rotor.tine_count * spacing), lo, hi)


def _offset_cdf(x: Array, mean: Array, sigma: Array, half: Array) -> Array:
    """CDF of N(mean, sigma^2) + U(-half, half) at x (the integral of Phi in closed form)."""
    small = half < 1e-3 * sigma
    h = jnp.where(small, 1.0, half)
    y = (x - mean) / sigma

    def big(t: Array) -> Array:  # the antiderivative of Phi: t Phi(t) + phi(t)
        return t * ndtr(t) + jnp.exp(-0.5 * t * t) / jnp.sqrt(2.0 * jnp.pi)

    wide = sigma / (2.0 * h) * (big(y + h / sigma) - big(y - h / sigma))
    narrow = ndtr(y) - half**2 / (6.0 * sigma**2) * y * jnp.exp(-0.5 * y * y) / jnp.sqrt(
        2.0 * jnp.pi)  # fmt: skip
    return jnp.where(small, narrow, wide)


def _distance_fn(rotor: TineRotor, spin: Array, speed: Array, frac: Array, reach: Array,
                 samples: int) -> Callable[[Array], Array]:  # fmt: skip
    """Distance (P,) from points (P, 2) to the tips with the axis abeam x = 0 at tine angle
    frac x pitch (the stem frame of the pass), exact where below ``reach``.

    Per point and tine: ``samples`` times over the window where the axis is within R + reach of
    the point along x (a tip outside it is farther than reach), the best two local minima
    refined by Newton; the gradient is the envelope theorem's (the minimising time held fixed).
    """
    n = rotor.tine_count
    offsets = (frac * 2.0 * jnp.pi / n + tr.tine_offsets_rad(n))[:, None]
    radius, lateral = jnp.asarray(rotor.radius_m), jnp.asarray(rotor.axis_lateral_m)
    half = (radius + reach) / speed
    grid = jnp.linspace(-1.0, 1.0, samples)

    def one(c: Array) -> Array:
        t_mid = c[0] / speed

        def kin(u: Array) -> tuple[Array, Array, Array]:
            t = t_mid + u * half
            p, dp, ddp = tr.tip_kinematics(radius_m=radius, spin_rad_per_s=spin,
                                           forward_speed_m_per_s=speed, axis_lateral_m=lateral,
                                           theta_rad=spin * t + offsets, t_s=t)  # fmt: skip
            return p - c, dp * half, ddp * half**2

        def dist_sq(u: Array) -> Array:
            return jnp.sum(kin(u)[0] ** 2, axis=-1)

        def derivs(u: Array) -> tuple[Array, Array]:
            rel, dp, ddp = kin(u)
            return jnp.sum(rel * dp, -1), jnp.sum(dp * dp, -1) + jnp.sum(rel * ddp, -1)

        d2 = dist_sq(jnp.broadcast_to(grid, (n, samples)))
        inf = jnp.full((n, 1), jnp.inf, d2.dtype)
        left, right = jnp.concatenate([inf, d2[:, :-1]], 1), jnp.concatenate([d2[:, 1:], inf], 1)
        score = jnp.where((d2 <= left) & (d2 <= right), d2, jnp.inf)
        _, idx = jax.lax.top_k(-score, 2)
        u0 = grid[idx]
        step = 2.0 / (samples - 1)
        lo, hi = jnp.maximum(u0 - step, -1.0), jnp.minimum(u0 + step, 1.0)
        u_star = jax.lax.stop_gradient(tr.newton_minimise(derivs, u0, lo, hi, _NEWTON))
        return tr.safe_sqrt(jnp.min(jnp.minimum(dist_sq(u_star), dist_sq(u0))))

    return jax.vmap(one)


def _clear_probability(dist: Callable[[Array], Array], clear_r: Array, mean: Array,
                       sigma: Array, half: Array, grid: int) -> Array:  # fmt: skip
    """P(c(xi) > 0) for xi ~ N(mean, sigma^2) + U(-half, half): roots of c on a grid, refined."""
    reach = jnp.abs(mean) + half + 6.0 * sigma + 1e-3
    xi = jax.lax.stop_gradient(jnp.linspace(-reach, reach, grid))

    def clearance(x: Array) -> Array:
        return dist(jnp.stack([x, jnp.zeros_like(x)], -1)) - clear_r

    def value_slope(x: Array) -> tuple[Array, Array]:
        return jax.jvp(clearance, (x,), (jnp.ones_like(x),))

    c = jax.lax.stop_gradient(clearance(xi))
    a, b, ca, cb = xi[:-1], xi[1:], c[:-1], c[1:]
    cross = (ca > 0.0) != (cb > 0.0)
    den = jnp.where(cross, cb - ca, 1.0)
    r = jnp.clip(a - ca * (b - a) / den, a, b)

    def newton(_: int, r: Array) -> Array:
        val, slope = jax.lax.stop_gradient(value_slope(r))
        safe = jnp.where(jnp.abs(slope) > 1e-9, slope, 1e-9)
        return jnp.clip(r - val / safe, a, b)

    r = jax.lax.fori_loop(0, _ROOT_NEWTON, newton, r)
    r = jax.lax.stop_gradient(r)
    val, slope = value_slope(r)
    slope = jax.lax.stop_gradient(jnp.sign(slope) * jnp.maximum(jnp.abs(slope), _SLOPE_FLOOR))
    root = r - (val - jax.lax.stop_gradient(val)) / slope  # value r, implicit gradient
    f = _offset_cdf(root, mean, sigma, half)
    p = jnp.sum(jnp.where(cross, jnp.where(ca > 0.0, f, -f), 0.0))
    ends = _offset_cdf(xi[jnp.array([0, -1])], mean, sigma, half)
    return p + jnp.where(c[-1] > 0.0, ends[1], 0.0) - jnp.where(c[0] > 0.0, ends[0], 0.0)


@eqx.filter_jit
def _outcome(rotor: TineRotor, law: SpinLaw, stats: RowStats, speed: Array, contact: Array,
             weed_w: Array, sizes: tuple[int, int, int, int, int, int]
             ) -> tuple[Array, Array]:  # fmt: skip
    nodes, gaps, nx, ny, tip_samples, grid = sizes
    n = rotor.tine_count
    pitch = 2.0 * jnp.pi / n
    w = jnp.asarray(rotor.tine_width_m)
    clear_r = jnp.asarray(stats.stem_radius_m) + 0.5 * w
    lo, hi = _range(law)
    kinks = 2.0 * jnp.pi * speed / (n * jnp.stack([hi, lo]))
    s_nodes, s_weights = interval_quadrature(stats, kinks, nodes, gaps)
    sigma = jnp.sqrt(jnp.square(stats.error_x_m) + jnp.square(contact))
    mean = -jnp.asarray(stats.bias_x_m)
    band = jnp.asarray(stats.band_half_width_m)
    ux = (jnp.arange(nx) + 0.5) / nx
    uy = (jnp.arange(ny) + 0.5) / ny * 2.0 - 1.0
    cell = jnp.maximum(jnp.asarray(stats.spacing_m) / nx, 2.0 * band / ny)
    tau = jnp.maximum(contact, 0.5 * cell)
    # Distances matter up to the removal edge (+ 8 tau) or the stem's clearance (+ 2 cm).
    reach = jnp.maximum(0.5 * weed_w + 8.0 * tau, clear_r + 0.02)

    def one(s: Array) -> tuple[Array, Array, Array]:
        spin = synchronous_spin(rotor, law, speed, s)
        half = 0.5 * jnp.abs(pitch - spin * s / speed) * speed / spin
        q = jnp.stack(jnp.meshgrid(s * ux, band * uy, indexing="ij"), -1).reshape(-1, 2)
        weight = outside_canopy_probability(stats, tr.safe_norm(q))
        weight = weight * outside_canopy_probability(stats, tr.safe_norm(q - jnp.stack(
            [s, jnp.zeros_like(s)])))  # fmt: skip
        in_pattern = q + jnp.stack([mean - s, jnp.zeros_like(s)])

        def at_slot(frac: Array) -> tuple[Array, Array, Array]:
            dist = _distance_fn(rotor, spin, speed, frac, reach, tip_samples)
            nominal = dist(jnp.zeros((1, 2)))[0] - clear_r
            clear = _clear_probability(dist, clear_r, mean, sigma, half, grid)
            return nominal, clear, jax.nn.sigmoid((0.5 * weed_w - dist(in_pattern)) / tau)

        nominal, clear, removed = jax.vmap(at_slot)(jnp.asarray(SLOT_FRACTIONS))
        pick = jax.nn.softmax(nominal / law.slot_softness_m)
        damaged = 1.0 - jnp.sum(pick * clear)
        rem = jnp.sum(pick[:, None] * removed, axis=0)
        return damaged, s * jnp.sum(weight * rem), s * jnp.sum(weight)

    dmg, rem, counted = jax.lax.map(one, s_nodes)
    return jnp.sum(s_weights * rem) / jnp.sum(s_weights * counted), jnp.sum(s_weights * dmg)


def expected_tine_outcome(
    rotor: TineRotor,
    stats: RowStats,
    speed_m_per_s: ArrayLike,
    key: Array | None = None,
    *,
    law: SpinLaw | None = None,
    weed_width_m: ArrayLike | None = None,
    spacing_nodes: int = 2,
    gaps: int = 2,
    weed_grid: tuple[int, int] = (24, 24),
    tip_samples: int = 16,
    stem_grid: int = 32,
    contact_softness_m: ArrayLike = 5e-4,
) -> tuple[Array, Array]:
    """Return (E[P_C], E[P_D]) of a tine rotor under its controller over a row (module docstring).

    A deterministic quadrature, smooth in the rotor's radius, tine width and axis offset, in the
    law's spin range, in the speed and in every statistic; the rotor's own spin and phase are not
    used (the controller sets them).

    Args:
        rotor: the tine rotor (tine count static).
        stats: the row's statistics (:class:`RowStats`; :func:`row_stats_from_trial` maps a
            trial's options to them).
        speed_m_per_s: forward speed (> 0).
        key: not used (the expectation is a quadrature, no draws); kept so callers of the
            earlier Monte Carlo form still work.
        law: the spin law; None: the rotor drive's range (:func:`spin_law_of`).
        weed_width_m: the width within which a passing tip removes a weed (the trial's
            ``TrialOptions.tine_working_width_m``), used for P_C only; None: the tine width.
        spacing_nodes: Gauss-Legendre nodes per piece of the interval's range (static).
        gaps: consecutive empty crop positions modelled, 0-2 (static).
        weed_grid: (nx, ny) weeds along and across the band per interval (static).
        tip_samples: time samples per tine of a tip distance before Newton (static).
        stem_grid: points of the stem-offset grid the clearance roots are bracketed on (static).
        contact_softness_m: floor of the position error (smooths the damage event where the
            error is 0) and of the weed removal edge's softness.
    """
    del key
    law = spin_law_of(rotor) if law is None else law
    v = jnp.asarray(speed_m_per_s, dtype=jnp.result_type(speed_m_per_s, float))
    contact = jnp.asarray(contact_softness_m, dtype=v.dtype)
    width = rotor.tine_width_m if weed_width_m is None else weed_width_m
    weed_w = jnp.asarray(width, dtype=v.dtype)
    if not 0 <= gaps <= 2:
        raise ValueError(f"expected_tine_outcome: gaps must be 0, 1 or 2, got {gaps}")
    sizes = (spacing_nodes, gaps, *weed_grid, tip_samples, stem_grid)
    return _outcome(rotor, law, stats, v, contact, weed_w, sizes)
