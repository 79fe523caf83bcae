"""Expected weed control and seedling damage of a tine rotor (Zhang 2025 eq. (30)) over a row.

Definitions (the simulated trial's): a weed counts when its centre lies in the band |y| <= b; it
is removed when a tine tip passes within w / 2 of its centre (w the tine width), P_C = removed /
counted. A crop is damaged when a tip passes closer than stem radius + w / 2 to its stem centre,
P_D = damaged / crops. The expectation is over the field and the errors, by Monte Carlo with
fixed draws (:mod:`._outcome_field`): sample j is the interval from a crop A at x = 0 to the next
present crop B at x = s_j, with its weed candidates and B's measured position.

The controller (``wdopt.runtime.controllers.tines``), as this model has it:

* spin: one tine per plant, omega = 2 pi v / (N s), clipped (smoothly, ``clip_softness``) into
  the drive's range shrunk by the law's margin. Held constant over the whole interval and B's
  pass (the controller ramps at the drive's acceleration between passes: not modelled).
* pass phase: B passes (the axis abeam its *measured* position) at one of the two symmetric
  phases, tine 0 across the row or half a pitch off (the controller's DP finds these as its best
  bins), weighted by a softmax of B's error-free clearance at each over ``slot_softness``; where
  the clipped spin cannot turn a whole pitch in the interval, the phase slips by
  ``pitch - omega T`` and B passes at ``slip (u - 1/2)`` from the slot (u uniform: the DP
  spreads the slip over the neighbours, wherever in it this stem lands).
* the measured position of B is off by bias_x + error_x z along the row (the lateral error does
  not move tines that run above the row, and a stem on the row gives no lateral effect); speed
  jitter matters only through the latency (the controller follows by distance and scales the
  spin with the measured speed, so lambda is held): fold it into error_x
  (:func:`wdopt.models.outcome.row_stats_from_trial`).

Contacts: the distance from a point to the tips is a soft minimum (-tau log sum exp(-d / tau))
over ``tip_samples`` tip positions per tine across the axis travel [-R - w, s + R + w] (outside
it no tip reaches the interval's band), and each event is a sigmoid of its clearance over
``contact_softness``. Weeds are uniform over the band between A and B and weighted by the soft
indicator of lying outside both canopy discs inflated by the weed clearance and the weed's
radius: uniform over band-less-discs is uniform over the band re-weighted by that indicator.
E[P_C] is the weighted ratio over all samples (as the trial pools its weeds), E[P_D] the mean
over the B crops.

Approximated (beyond the law above): the crops stand on the row line; crops beyond A and B do not
exclude weeds of this interval (their discs barely reach it at these spacings); weeds near A are
swept by the rotor as phased for B; at most two consecutive gaps; the soft minimum errs low by
about tau ln(samples near the minimum) and the sampled minimum high by (arc per sample)^2 / (8 d).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from . import _trochoid as tr
from ._blade_tools import TineRotor
from ._blade_trochoid import tine_tip_positions
from ._fields import float_field
from ._outcome_field import RowDraws, RowStats, draw_row, interval_m, uniform_between

SLOT_FRACTIONS = (0.0, 0.5)  # tine 0 across the row, or the stem centred between two tines


class SpinLaw(eqx.Module):
    """The tine controller's spin law as the outcome model has it, SI units.

    Attributes:
        spin_min_rad_per_s, spin_max_rad_per_s: the drive's spin range.
        margin: the plan keeps this fraction inside the range (the controller's spin_margin).
        clip_softness_rad_per_s: width of the smooth clip of the synchronous spin into the range.
        slot_softness_m: temperature of the softmax between the two symmetric pass phases.
    """

    spin_min_rad_per_s: ArrayLike = float_field()
    spin_max_rad_per_s: ArrayLike = float_field()
    margin: ArrayLike = float_field(default=0.015)
    clip_softness_rad_per_s: ArrayLike = float_field(default=0.02)
    slot_softness_m: ArrayLike = float_field(default=0.002)


def spin_law_of(rotor: TineRotor) -> SpinLaw:
    """Return the rotor drive's spin law (its spin range); raise ValueError without one."""
    d = rotor.drive
    if d is None or d.spin_min_rad_per_s is None or d.spin_max_rad_per_s is None:
        raise ValueError("TineRotor.drive needs spin_min_rad_per_s and spin_max_rad_per_s")
    return SpinLaw(d.spin_min_rad_per_s, d.spin_max_rad_per_s)


def smooth_clip(x: ArrayLike, lo: ArrayLike, hi: ArrayLike, softness: ArrayLike) -> Array:
    """lo + softplus(x - lo) - softplus(x - hi), each at scale ``softness``: clip(x, lo, hi)
    within about softness ln 2, smooth everywhere."""
    x, lo, hi, k = (jnp.asarray(a) for a in (x, lo, hi, softness))
    return lo + k * jax.nn.softplus((x - lo) / k) - k * jax.nn.softplus((x - hi) / k)


def soft_distance(tips: Array, points: Array, softness: Array) -> Array:
    """Soft minimum over tips (K, 2) of the distance to each point (..., 2), metres."""
    d = tr.safe_norm(points[..., None, :] - tips)
    return -softness * jax.nn.logsumexp(-d / softness, axis=-1)


def synchronous_spin(rotor: TineRotor, law: SpinLaw, speed: Array, spacing: Array) -> Array:
    """The law's spin for a crop interval: 2 pi v / (N s) smoothly clipped into the range."""
    lo = law.spin_min_rad_per_s * (1.0 + law.margin)
    hi = law.spin_max_rad_per_s * (1.0 - law.margin)
    want = 2.0 * jnp.pi * speed / (rotor.tine_count * spacing)
    return smooth_clip(want, lo, hi, law.clip_softness_rad_per_s)


@eqx.filter_jit
def _outcome(
    rotor: TineRotor,
    law: SpinLaw,
    stats: RowStats,
    speed: Array,
    draws: RowDraws,
    contact: Array,
    soft: Array,
    tip_samples: int,
) -> tuple[Array, Array]:
    n = rotor.tine_count
    pitch = 2.0 * jnp.pi / n
    w = jnp.asarray(rotor.tine_width_m)
    radius = jnp.asarray(rotor.radius_m)
    clear_r = stats.stem_radius_m + 0.5 * w

    def one(d: RowDraws) -> tuple[Array, Array, Array]:
        s = interval_m(stats, d.spacing, d.gap)
        spin = synchronous_spin(rotor, law, speed, s)
        slip = pitch - spin * s / speed
        offset = slip * (d.slip - 0.5)
        measured = s + stats.bias_x_m + stats.error_x_m * d.error[0]
        t = jnp.linspace(-radius - w - 0.01, s + radius + w + 0.01, tip_samples) / speed
        stem = jnp.stack([s, jnp.zeros_like(s)])
        canopy = uniform_between(stats.canopy_min_m, stats.canopy_max_m, d.canopy)
        q = jnp.stack([s * d.weed[:, 0], stats.band_half_width_m * (2 * d.weed[:, 1] - 1)], -1)
        r_weed = uniform_between(stats.weed_min_m, stats.weed_max_m, d.weed[:, 2])
        weight = jnp.ones_like(r_weed)
        for c, rc in ((jnp.zeros(2), canopy[0]), (stem, canopy[1])):
            gap = tr.safe_norm(q - c) - rc - stats.weed_clearance_m - r_weed
            weight = weight * jax.nn.sigmoid(gap / contact)

        def at_slot(frac: float, pass_offset: ArrayLike, pass_x: Array) -> Array:
            phase = frac * pitch + pass_offset - spin * pass_x / speed
            r = dataclasses.replace(rotor, spin_rad_per_s=spin, forward_speed_m_per_s=speed,
                                    phase_rad=phase)  # fmt: skip
            return tine_tip_positions(r, t).reshape(-1, 2)

        nominal, damaged, removed = [], [], []
        for frac in SLOT_FRACTIONS:
            nominal.append(soft_distance(at_slot(frac, 0.0, s), stem, soft) - clear_r)
            tips = at_slot(frac, offset, measured)
            damaged.append(jax.nn.sigmoid(-(soft_distance(tips, stem, soft) - clear_r) / contact))
            removed.append(jax.nn.sigmoid((0.5 * w - soft_distance(tips, q, soft)) / contact))
        pick = jax.nn.softmax(jnp.stack(nominal) / law.slot_softness_m)
        dmg = jnp.sum(pick * jnp.stack(damaged))
        rem = jnp.sum(pick[:, None] * jnp.stack(removed), axis=0)
        return dmg, jnp.sum(weight * rem), jnp.sum(weight)

    dmg, rem, counted = jax.vmap(one)(draws)
    return jnp.sum(rem) / jnp.sum(counted), jnp.mean(dmg)


def expected_tine_outcome(
    rotor: TineRotor,
    stats: RowStats,
    speed_m_per_s: ArrayLike,
    key: Array,
    *,
    law: SpinLaw | None = None,
    samples: int = 256,
    weeds: int = 8,
    tip_samples: int = 512,
    contact_softness_m: ArrayLike = 5e-4,
    min_softness_m: ArrayLike = 2.5e-4,
) -> tuple[Array, Array]:
    """Return (E[P_C], E[P_D]) of a tine rotor under its controller over a row (module docstring).

    Smooth in the rotor's radius, tine width and axis offset, in the law's spin range, in the
    speed and in every statistic but the gap rate; the rotor's own spin and phase are not used
    (the controller sets them). Fixed ``key``: the same draws every call (common random numbers
    across designs).

    Args:
        rotor: the tine rotor (tine count static).
        stats: the row's statistics (:class:`RowStats`; :func:`row_stats_from_trial` maps a
            trial's options to them).
        speed_m_per_s: forward speed (> 0).
        key: the PRNG key of the draws.
        law: the spin law; None: the rotor drive's range (:func:`spin_law_of`).
        samples: crop intervals drawn (static); the standard error of E[P_D] is about
            sqrt(P_D (1 - P_D) / samples) for a hard event.
        weeds: weed candidates per interval (static).
        tip_samples: time samples per tine across an interval's travel (static): at 512 the tip
            moves ~2-5 mm between samples at 0.3-0.55 m/s for R ~ 0.12 m.
        contact_softness_m: sigmoid length of every contact event.
        min_softness_m: temperature of the soft minimum over tip samples.
    """
    law = spin_law_of(rotor) if law is None else law
    draws = draw_row(key, samples, weeds, stats.spacing_law)
    v = jnp.asarray(speed_m_per_s, dtype=jnp.result_type(speed_m_per_s, float))
    contact = jnp.asarray(contact_softness_m, dtype=v.dtype)
    soft = jnp.asarray(min_softness_m, dtype=v.dtype)
    return _outcome(rotor, law, stats, v, draws, contact, soft, tip_samples)
