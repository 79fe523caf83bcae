"""Probability of a correct cut by a C-type cut-out disc (Li 2015) given the crop position error.

The blade controller (``wdopt.runtime.controllers.blades``) passes each crop with the cut-out
bisector at ``phase + k (D - X)``, D the distance travelled and X the crop's *measured* position,
and holds the disc's axis at a nominal lateral offset d from the measured crop (hitch). A crop
whose true position is off by (e_x, e_y) (measured minus true) therefore meets a pass whose phase
at its own abeam point is ``phase - k e_x`` and whose axis runs ``d + e_y`` from it. The cut is
correct when the stem stays clear of the disc's solid part over the whole pass: clearance > 0,
the clearance of :func:`wdopt.models.blade.disc_stem_clearance_m` (exact sampled minimum with
golden-section refinement; envelope gradients).

P(correct) = E[sigmoid(clearance(e) / softness)] over e_x = bias_x + sigma_x z_x, e_y =
sigma_y z_y (z standard normals drawn once from the key). Approximated: Gaussian, independent
errors (the camera part is an RMS over the view, :mod:`._outcome_position`); the gearing k and the
phase are the controller's, held fixed (they do not depend on the camera); the hitch holds d
exactly (its own lag is not modelled); the stem stands on a straight row.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from ._blade_disc import disc_stem_clearance_m
from ._blade_tools import CutoutDisc
from ._fields import float_field


class DiscPass(eqx.Module):
    """A disc's pass as the controller makes it, SI units.

    Attributes:
        disc: the disc, with its axis offset d from the crop, its phase at the crop's abeam
            point and a forward speed; its spin is set to k v here.
        gearing_rad_per_m: k, the bisector's turn per metre travelled.
        stem_radius_m: the crop stem's radius.
    """

    disc: CutoutDisc
    gearing_rad_per_m: ArrayLike = float_field()
    stem_radius_m: ArrayLike = float_field()


def pass_clearance_m(p: DiscPass, error_x_m: ArrayLike, error_y_m: ArrayLike,
                     *, samples: int = 512) -> Array:  # fmt: skip
    """Return the stem clearance (...) of the pass for a crop measured off by (e_x, e_y), m."""
    ex, ey = jnp.broadcast_arrays(jnp.asarray(error_x_m, float), jnp.asarray(error_y_m, float))
    d = p.disc
    k = jnp.asarray(p.gearing_rad_per_m)

    def one(e_x: Array, e_y: Array) -> Array:
        disc = dataclasses.replace(
            d,
            spin_rad_per_s=k * jnp.asarray(d.forward_speed_m_per_s),
            phase_rad=jnp.asarray(d.phase_rad) - k * e_x,
            axis_lateral_m=jnp.asarray(d.axis_lateral_m) + e_y,
        )
        return disc_stem_clearance_m(disc, p.stem_radius_m, samples=samples)

    flat = jax.vmap(one)(ex.reshape(-1), ey.reshape(-1))
    return flat.reshape(ex.shape)


def cut_probability(
    p: DiscPass,
    sigma_x_m: ArrayLike,
    sigma_y_m: ArrayLike,
    key: Array,
    *,
    bias_x_m: ArrayLike = 0.0,
    samples: int = 256,
    clearance_samples: int = 512,
    softness_m: ArrayLike = 5e-4,
) -> Array:
    """Return P(correct cut): the stem clear of the solid part over the pass (module docstring).

    Args:
        p: the pass.
        sigma_x_m, sigma_y_m: 1-sigma errors of the measured crop position along and across.
        key: PRNG key of the fixed normal draws (samples, 2).
        bias_x_m: mean error along the row (measured - true).
        samples: error draws (static).
        clearance_samples: time samples per pass clearance (static).
        softness_m: sigmoid length of the clear/cut event.
    """
    z = jax.random.normal(key, (samples, 2))
    ex = bias_x_m + sigma_x_m * z[:, 0]
    ey = sigma_y_m * z[:, 1]
    c = pass_clearance_m(p, ex, ey, samples=clearance_samples)
    return jnp.mean(jax.nn.sigmoid(c / softness_m))


_EXTENTS: OrderedDict[tuple[Any, ...], Array] = OrderedDict()  # by value of the pass, bounded
_EXTENTS_SIZE = 16
_STEPS = 60


def clear_extents_m(p: DiscPass, *, reach_m: float = 0.3, levels: int = 5,
                    samples: int = 512) -> Array:  # fmt: skip
    """Return how far the crop may be off along -x, +x, -y, +y with the stem still clear (4,), m.

    Along each half axis from the nominal pass (clear there): the first of 60 steps out to
    ``reach_m`` where the stem is cut, then ``levels`` - 1 times the first of 60 steps inside
    that step (so a ray that crosses the cut region and leaves it again, the axis passing beyond
    the stem, stops at the first crossing; resolution reach / 60^levels); ``reach_m`` where the
    stem is clear all the way. Every level evaluates the same (4, 60) clearances, so one
    compilation serves them all, and the result is kept per pass value (a problem built again
    for the same pass does not search again). Not differentiated: the extents are the pass's,
    fixed for a camera design.
    """
    leaves, tree = jax.tree_util.tree_flatten(p)
    concrete = not any(isinstance(x, jax.core.Tracer) for x in leaves)
    key = (tree, tuple(np.asarray(x).tobytes() for x in leaves), float(reach_m), levels,
           samples) if concrete else None  # fmt: skip
    if key is not None and key in _EXTENTS:
        _EXTENTS.move_to_end(key)
        return _EXTENTS[key]
    lo = jnp.zeros(4)
    hi = jnp.full(4, float(reach_m))
    frac = jnp.arange(1, _STEPS + 1) / _STEPS
    never = None
    for level in range(levels):
        steps = lo[:, None] + (hi - lo)[:, None] * frac  # (4, 60)
        ok = _clear_along(p, steps, samples)
        first = jnp.argmin(ok, axis=1)  # the first cut step
        if level == 0:
            never = jnp.all(ok, axis=1)
        new_hi = steps[jnp.arange(4), first]
        lo = jnp.where(first > 0, steps[jnp.arange(4), jnp.maximum(first - 1, 0)], lo)
        hi = new_hi
    assert never is not None
    out = jax.lax.stop_gradient(jnp.where(never, float(reach_m), 0.5 * (lo + hi)))
    if key is not None:
        _EXTENTS[key] = out
        while len(_EXTENTS) > _EXTENTS_SIZE:
            _EXTENTS.popitem(last=False)
    return out


@eqx.filter_jit
def _clear_along(p: DiscPass, dist: Array, samples: int) -> Array:
    """Whether the stem is clear (4, K) with the crop off by dist (4, K) along -x, +x, -y, +y."""
    dirs = jnp.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
    e = dirs[:, None, :] * dist[..., None]
    return pass_clearance_m(p, e[..., 0], e[..., 1], samples=samples) > 0.0


def log_miss_probability(extents_m: ArrayLike, sigma_x_m: ArrayLike, sigma_y_m: ArrayLike,
                         bias_x_m: ArrayLike = 0.0) -> Array:  # fmt: skip
    """Return ln(1 - P(correct cut)) for Gaussian errors and the clear box of ``extents_m``.

    The clear set is taken as the box -e0 < e_x < e1, -e2 < e_y < e3 (:func:`clear_extents_m`)
    and 1 - P = P(e_x outside) + P(e_y outside) (the union bound, the double miss dropped). Exact
    for errors along one axis; optimistic where both axes matter, as diagonal errors cut sooner
    than the box says (for the Li pass at sigma_x = sigma_y = 30 mm: 0.96 against the Monte
    Carlo's 0.90). For the Li rig the along-row error dominates (sigma_x ~ 7 sigma_y). In log
    form (log_ndtr), so it stays resolved where 1 - P is 1e-9: this is the
    objective to optimise when P is near 1 and a Monte Carlo estimate (:func:`cut_probability`)
    is flat.
    """
    e = jnp.asarray(extents_m)
    b = jnp.asarray(bias_x_m)
    nd = jax.scipy.special.log_ndtr
    along = jnp.logaddexp(nd(-(e[1] - b) / sigma_x_m), nd(-(e[0] + b) / sigma_x_m))
    across = jnp.logaddexp(nd(-e[3] / sigma_y_m), nd(-e[2] / sigma_y_m))
    return jnp.logaddexp(along, across)
