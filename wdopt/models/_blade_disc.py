"""C-type cut-out disc functions of :mod:`wdopt.models.blade` (Li 2015 sec. 2.1, Fig. 2).

The disc's rim traces the tine trochoid (a disc counts as one tine), so the trochoid forms take a
disc too; these are the disc's own: the signed distance to its solid part and the stem clearance
over a pass.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from . import _trochoid as tr
from ._blade_tools import CutoutDisc


def disc_signed_distance_m(disc: CutoutDisc, points_in_tool: ArrayLike) -> Array:
    """Return the signed distance (...) from points (..., 2) to the disc's solid part, metres.

    The tool frame has its origin on the axis and turns with the disc; its +y axis is the cut-out
    bisector (at spin angle psi, a tool direction at angle a is the ground direction psi + a).
    Solid = {rho <= R, |angle| >= beta / 2}. Outside the solid the value is the distance to its
    boundary: the two radial edges (segments from the axis to the rim at angles +-beta / 2) and the
    solid rim arc; inside it is minus the distance to that boundary.
    """
    pts = jnp.asarray(points_in_tool)
    return tr.cutout_signed_distance(disc.radius_m, 0.5 * jnp.asarray(disc.cutout_rad), pts)


def disc_stem_clearance_m(
    disc: CutoutDisc, stem_radius_m: ArrayLike, *, samples: int = 2048
) -> Array:
    """Return the minimum signed clearance between a crop stem and the disc's solid part, metres.

    The stem is a circle of stem_radius on the row at the origin; the axis moves along
    y = axis_lateral at speed v (abeam the stem at t = 0) and the cut-out bisector points at
    phase + omega t. The result is the minimum over the whole pass of the signed distance from the
    stem centre to the solid minus stem_radius: positive = clear, negative = penetration depth.

    The pass window is |v t| <= sqrt((R + |d|)^2 - d^2), wider than the transit (the times the
    stem circle overlaps the disc's circle). Reason: a clear stem is often closest to the solid
    just outside the transit, where a rim corner of the cut-out sweeps past it, so a minimum over
    the transit alone would sit on the transit's end and depend on that choice. The window is
    exact: at t = 0 the stem is within |d| of the apex, so the minimum is at most |d| - r, while
    outside the window the clearance is at least rho - R - r > |d| - r. For negative clearances
    both definitions agree. A positive value c also bounds the stem's position error: the signed
    distance is 1-Lipschitz, so a stem displaced by less than c is not hit either.

    Method: ``samples`` (static) equally spaced times over the pass window, then golden-section
    search in the bracket of the best sample (the signed distance can have its minimum at a kink).
    Without the refinement the sampling error would be at most L dt / 2, L = v + omega (R + |d|)
    the stem's top speed in the tool frame (the signed distance is 1-Lipschitz); the refinement
    shrinks that by 0.618^48 whenever the samples resolve the minimum's basin. Gradients: at a
    smooth minimum the envelope-theorem one (the minimising time held fixed, after Newton
    polishing); at a kink minimum (a cut stem is deepest on the medial line between two boundary
    pieces) the minimiser follows the crossing by the implicit function theorem. For v = 0 one
    revolution is searched.

    Args:
        disc: the cut-out disc.
        stem_radius_m: stem radius (any shape), metres.
        samples: time samples over the pass window (static).
    """
    r_all = jnp.asarray(stem_radius_m, dtype=jnp.result_type(stem_radius_m, float))
    motion = (disc.spin_rad_per_s, disc.forward_speed_m_per_s, disc.axis_lateral_m, disc.phase_rad)
    out = tr.disc_pass_clearances(
        disc.radius_m, disc.cutout_rad, *motion, r_all.reshape(-1), samples=samples
    )
    return out.reshape(r_all.shape)


def disc_best_phase_rad(
    disc: CutoutDisc, stem_radius_m: ArrayLike, *, phases: int = 360, samples: int = 1024
) -> Array:
    """Return the phase, on a static grid of ``phases`` in [0, 2 pi), that maximises the clearance.

    The disc's own phase is ignored; the grid resolution is 2 pi / phases. Not differentiable.
    """
    grid = 2.0 * jnp.pi * jnp.arange(phases) / phases

    def score(phase: Array) -> Array:
        return disc_stem_clearance_m(
            eqx.tree_at(lambda d: d.phase_rad, disc, phase), stem_radius_m, samples=samples
        )

    return grid[jnp.argmax(jax.vmap(score)(grid))]
