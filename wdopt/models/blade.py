"""Rotating weeding tools over flat ground: cycloid tine rotors and C-type cut-out discs.

Frames (STYLE.md section 4): the top view of the ground in the machine frame, x forward (the
direction of travel), y left; the crop row is the line y = 0 and the tool axis is abeam the origin
at t = 0. A tine (or a direction fixed in a disc) at angle theta points along (sin theta,
cos theta) from the axis: theta is measured from +y towards +x, and spin omega > 0 turns it
clockwise seen from above.

Tine k of N has theta_k(t) = omega t + phase + 2 pi k / N and its tip is at

    x = v t + R sin(theta),   y = axis_lateral + R cos(theta),

which is Zhang 2025 eq. (25), x = (v / omega) theta + R sin(theta), written with time. With the
speed ratio lambda = v / (omega R) (Zhang's lambda) the path is the trochoid x / R = lambda theta +
sin theta: on the +y side (theta = 0) a tip moves forward at v + omega R, on the -y side
(theta = pi) at v - omega R, i.e. backwards when lambda < 1, which draws a loop. The loop exists
iff lambda < 1.

Zhang's eqs. (18)-(24) and (29) are garbled in the seed text; the loop quantities here are derived
from eq. (25) directly (see each docstring). A C-type disc (Li 2015 sec. 2.1, Fig. 2) is a disc of
radius R with a pie-shaped cut-out; its rim traces the same trochoid, so the trochoid functions
take either tool (a disc counts as one tine).

All functions are pure ``jax.numpy``; jit-, vmap- and grad-safe (the sampled models run as
``eqx.filter_jit`` cores, so eager calls compile once). Parameters are scalars per tool; use
``jax.vmap`` over stacked tools for batches. ``check_rotor`` / ``check_disc`` validate eagerly
at the edges (rig loader, CLI).
"""

from __future__ import annotations

from typing import TypeVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from . import _trochoid as tr

_NEWTON_STEPS = 8


class TineRotor(eqx.Module):
    """A rotor of N tines of tip radius R on a vertical axis moving forward, SI units.

    Attributes:
        radius_m: tip radius R (> 0).
        spin_rad_per_s: spin omega (> 0), clockwise seen from above (module docstring).
        forward_speed_m_per_s: forward speed v of the axis (>= 0).
        axis_lateral_m: lateral position of the axis relative to the crop-row line y = 0.
        phase_rad: angle of tine 0 when the axis is abeam x = 0 (t = 0).
        tine_width_m: working width w of one tine (>= 0); a tine sweeps a strip of width w centred
            on its tip path.
        tine_count: number N of equally spaced tines (static).
    """

    radius_m: ArrayLike
    spin_rad_per_s: ArrayLike
    forward_speed_m_per_s: ArrayLike
    axis_lateral_m: ArrayLike = 0.0
    phase_rad: ArrayLike = 0.0
    tine_width_m: ArrayLike = 0.0
    tine_count: int = eqx.field(static=True, default=1)


class CutoutDisc(eqx.Module):
    """Li 2015 rotating C-type blade: a disc of radius R with a pie-shaped cut-out, SI units.

    Attributes:
        radius_m: disc radius R (> 0).
        cutout_rad: opening angle beta of the cut-out sector, apex at the axis, in (0, 2 pi).
        spin_rad_per_s: spin omega (> 0), same sense as :class:`TineRotor`.
        forward_speed_m_per_s: forward speed v of the axis (>= 0).
        axis_lateral_m: lateral offset d of the axis from the crop row, |d| < R.
        phase_rad: direction of the cut-out bisector when the axis is abeam the crop (t = 0).
    """

    radius_m: ArrayLike
    cutout_rad: ArrayLike
    spin_rad_per_s: ArrayLike
    forward_speed_m_per_s: ArrayLike
    axis_lateral_m: ArrayLike
    phase_rad: ArrayLike = 0.0


RotatingTool = TineRotor | CutoutDisc
ToolT = TypeVar("ToolT")


def _tine_count(tool: RotatingTool) -> int:
    return tool.tine_count if isinstance(tool, TineRotor) else 1


def _as_float_arrays(tree: ToolT) -> ToolT:
    # The sampled models run as compiled cores (eqx.filter_jit), so eager calls from a CLI or a
    # test loop compile once. filter_jit keeps Python floats static; arrays make them traced.
    return jax.tree.map(lambda x: jnp.asarray(x, dtype=jnp.result_type(x, float)), tree)


# --- Trochoid quantities --------------------------------------------------------------------------


def speed_ratio(tool: RotatingTool) -> Array:
    """Return Zhang's speed ratio lambda = v / (omega R) (dimensionless)."""
    return jnp.asarray(tool.forward_speed_m_per_s) / (tool.spin_rad_per_s * tool.radius_m)


def has_loop(tool: RotatingTool) -> Array:
    """Return True where the tip path has loops (lambda < 1)."""
    return speed_ratio(tool) < 1.0


def tine_tip_positions(tool: RotatingTool, t_s: ArrayLike) -> Array:
    """Return the ground positions (..., N, 2) of the N tine tips at times t_s (...), metres.

    For a :class:`CutoutDisc` the single "tine" is the rim point on the cut-out bisector.
    """
    t = jnp.asarray(t_s, dtype=jnp.result_type(t_s, float))[..., None]
    theta = tool.spin_rad_per_s * t + tool.phase_rad + tr.tine_offsets_rad(_tine_count(tool))
    p, _, _ = tr.tip_kinematics(
        tool.radius_m,
        tool.spin_rad_per_s,
        tool.forward_speed_m_per_s,
        tool.axis_lateral_m,
        theta,
        t,
    )
    return p


def theta_max_rad(tool: RotatingTool) -> Array:
    """Return the tine angle of the loop's first vertical tangent, arccos(-lambda), rad.

    Zhang eqs. (26)-(28): dx/dtheta = v/omega + R cos(theta) = 0 gives cos(theta_max) = -lambda, the
    root in (pi/2, pi); the second tangent is at 2 pi - theta_max. For lambda >= 1 the tangents have
    merged at theta = pi and the loop has vanished: the result is clipped to pi there (with a zero
    gradient; the true derivative 1 / sqrt(1 - lambda^2) diverges as lambda -> 1).
    """
    lam = speed_ratio(tool)
    loop = lam < 1.0
    lam_safe = jnp.where(loop, lam, 0.0)  # double-where: arccos' is singular at -1
    return jnp.where(loop, jnp.arccos(-lam_safe), jnp.pi)


def loop_length_m(tool: RotatingTool) -> Array:
    """Return the loop length along travel between the two vertical tangents, metres; 0 if none.

    With alpha = pi - theta_max = arccos(lambda), x(theta) = R (lambda theta + sin theta) is largest
    on the loop at theta_max and smallest at 2 pi - theta_max, so

        L = x(theta_max) - x(2 pi - theta_max) = 2R (sin theta_max - lambda (pi - theta_max))
          = 2R (sqrt(1 - lambda^2) - lambda arccos(lambda)).

    dL/dlambda = -2R arccos(lambda) < 0, so L falls from 2R (lambda = 0) to 0 (lambda = 1). This
    is presumably Zhang's chord S of eq. (29), which the seed text lost; it follows from eq. (28).
    """
    lam = speed_ratio(tool)
    loop = lam < 1.0
    lam_safe = jnp.where(loop, lam, 0.0)
    length = 2.0 * tool.radius_m * (jnp.sqrt(1.0 - lam_safe**2) - lam_safe * jnp.arccos(lam_safe))
    return jnp.where(loop, length, 0.0)


def self_intersection_half_angle_rad(tool: RotatingTool) -> Array:
    """Return phi*, the half angle of the loop's self-intersection, rad; NaN where there is no loop.

    A loop crosses itself at two tine angles with equal x and y. Equal y = a + R cos(theta) within
    one loop means theta = pi - phi and pi + phi (the path is mirror-symmetric about theta = pi),
    and equal x means R (lambda (pi - phi) + sin phi) = R (lambda (pi + phi) - sin phi), i.e.
    sin(phi*) = lambda phi* with phi* in (arccos(lambda), pi]. Solved with optimistix bisection and
    differentiated by its implicit adjoint, d phi* / d lambda = phi* / (cos phi* - lambda). NaN also
    flags a failed solve (not expected: the bracket always holds the root).
    """
    lam = jnp.asarray(speed_ratio(tool))
    loop = lam < 1.0
    lam_safe = jnp.where(loop, lam, 0.5)  # a well-posed stand-in where the solve is not used
    flat = lam_safe.reshape(-1)
    phi, ok = jax.vmap(tr.solve_loop_half_angle)(flat)
    phi, ok = phi.reshape(lam.shape), ok.reshape(lam.shape)
    return jnp.where(loop & ok, phi, jnp.nan)


def self_intersection_rad(tool: RotatingTool) -> Array:
    """Return Zhang's theta_J = pi - phi*, the tine angle at the loop's self-intersection, rad.

    The loop is traced for theta in [theta_J, 2 pi - theta_J]; NaN where there is no loop.
    """
    return jnp.pi - self_intersection_half_angle_rad(tool)


def loop_depth_m(tool: RotatingTool) -> Array:
    """Return the loop's extent across travel, R (1 - cos phi*), metres; 0 where there is no loop.

    On the loop y = axis_lateral + R cos(theta) runs from its minimum axis_lateral - R (at
    theta = pi) to axis_lateral - R cos(phi*) at the crossing, so the depth lies in (0, 2R].
    """
    phi = self_intersection_half_angle_rad(tool)
    finite = jnp.isfinite(phi)
    depth = tool.radius_m * (1.0 - jnp.cos(jnp.where(finite, phi, 0.0)))
    return jnp.where(has_loop(tool), jnp.where(finite, depth, jnp.nan), 0.0)


def advance_per_rev_m(tool: RotatingTool) -> Array:
    """Return the forward advance of the axis per revolution, 2 pi v / omega, metres."""
    return 2.0 * jnp.pi * jnp.asarray(tool.forward_speed_m_per_s) / tool.spin_rad_per_s


def advance_per_tine_m(tool: RotatingTool) -> Array:
    """Return the advance between successive tines, 2 pi v / (omega N), metres."""
    return advance_per_rev_m(tool) / _tine_count(tool)


def spin_for_plant_spacing(
    forward_speed_m_per_s: ArrayLike, plant_spacing_m: ArrayLike, tine_count: ArrayLike
) -> Array:
    """Return the spin 2 pi v / (N s), rad/s, at which one tine passes per plant spacing s.

    Zhang 2025 sets the tine speed from the measured plant spacing and the forward speed; with this
    spin the advance per tine equals s, so the path repeats from plant to plant.
    """
    v = jnp.asarray(forward_speed_m_per_s, dtype=jnp.result_type(forward_speed_m_per_s, float))
    return 2.0 * jnp.pi * v / (jnp.asarray(tine_count) * jnp.asarray(plant_spacing_m))


# --- Stem clearance of a tine rotor ---------------------------------------------------------------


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
    dmin = _min_distances(_as_float_arrays(rotor), flat, samples).reshape(stems.shape[:-1])
    return dmin - stem_radius_m - 0.5 * jnp.asarray(rotor.tine_width_m)


@eqx.filter_jit
def _min_distances(rotor: TineRotor, points: Array, samples: int) -> Array:
    """Return the minimum tip distance (P,) to each of the points (P, 2)."""
    offsets = rotor.phase_rad + tr.tine_offsets_rad(rotor.tine_count)
    args = (rotor.radius_m, rotor.spin_rad_per_s, rotor.forward_speed_m_per_s, rotor.axis_lateral_m)

    def one(c: Array) -> Array:
        return tr.min_distance_to_tips(*args, offsets, c, samples=samples, steps=_NEWTON_STEPS)

    return jax.vmap(one)(points)


# --- Intra-row band swept by the tines ------------------------------------------------------------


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
    scalars = _as_float_arrays(
        (plant_x0_m, plant_x1_m, band_half_width_m, protect_radius_m, sharpness_m)
    )
    return _swept_band(_as_float_arrays(rotor), *scalars, grid=grid, samples=samples, chunk=chunk)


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


# --- C-type cut-out disc (Li 2015) ----------------------------------------------------------------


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
    d = _as_float_arrays(disc)
    args = (d.radius_m, d.cutout_rad, d.spin_rad_per_s, d.forward_speed_m_per_s, d.axis_lateral_m)
    out = tr.disc_pass_clearances(*args, d.phase_rad, r_all.reshape(-1), samples=samples)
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


# --- Eager validation at the edges ----------------------------------------------------------------


def check_rotor(rotor: TineRotor) -> TineRotor:
    """Validate a rotor eagerly; raise ValueError naming the field, value and unit. Returns it."""
    n = rotor.tine_count
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"TineRotor.tine_count must be an integer >= 1, got {n!r}")
    tr.check_motion("TineRotor", rotor)
    tr.check_field("TineRotor", "tine_width_m", rotor.tine_width_m, "m", ">= 0", lambda a: a >= 0)
    return rotor


def check_disc(disc: CutoutDisc) -> CutoutDisc:
    """Validate a disc eagerly; raise ValueError naming the field, value and unit. Returns it."""
    tr.check_motion("CutoutDisc", disc)
    tr.check_field(
        "CutoutDisc",
        "cutout_rad",
        disc.cutout_rad,
        "rad",
        "in (0, 2 pi)",
        lambda a: (a > 0) & (a < 2 * np.pi),
    )
    radius = np.asarray(disc.radius_m, dtype=float)
    need = f"|axis_lateral_m| < radius_m = {disc.radius_m} m"
    tr.check_field(
        "CutoutDisc", "axis_lateral_m", disc.axis_lateral_m, "m", need, lambda a: abs(a) < radius
    )
    return disc


# --- Smooth sampled forms, for design by gradient -------------------------------------------------
#
# The exact forms above take minima over tines and passes (sample, pick the best local minima,
# Newton): their values are right but their gradients jump where the nearest pass changes, and a
# design optimum often sits exactly there (a stem centred between two tine crossings). The forms
# below sample the tip paths densely over the pass and combine the samples smoothly, so they are
# smooth in every parameter; they converge to the exact ones as samples grow and softness shrinks.


def _pass_samples(rotor: TineRotor, x_lo: Array, x_hi: Array, samples: int) -> Array:
    """Return tip positions (N * samples, 2) while the axis is within 2R of [x_lo, x_hi]."""
    v = jnp.asarray(rotor.forward_speed_m_per_s)
    reach = 2.0 * jnp.asarray(rotor.radius_m) + jnp.abs(jnp.asarray(rotor.axis_lateral_m))
    t = jnp.linspace((x_lo - reach) / v, (x_hi + reach) / v, samples)
    return tine_tip_positions(rotor, t).reshape(-1, 2)


def stem_clearance_smooth_m(
    rotor: TineRotor,
    stem_xy_m: ArrayLike,
    stem_radius_m: ArrayLike,
    *,
    softness_m: ArrayLike = 5e-4,
    samples: int = 1024,
) -> Array:
    """Return a smooth, conservative stem clearance (...), metres; forward speed must be > 0.

    -softness log sum exp(-|tip_k - c| / softness) over ``samples`` tip positions per tine across
    the pass, minus stem radius and half the tine width. The log-sum-exp lies in [min - softness
    ln(K), min] over the K samples, and the samples near the closest approach dominate it, so it
    errs on the safe side by about softness ln(samples near the minimum) (a few softness); the
    sampled minimum itself is within (arc per sample)^2 / (8 d) of the exact one.

    Args:
        rotor: the tine rotor (forward speed > 0).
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
        d = tr.safe_norm(tips - c)
        return -soft * jax.nn.logsumexp(-d / soft)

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
        rotor: the tine rotor (forward speed > 0).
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

    def swept(point: Array) -> Array:
        d = -soft * jax.nn.logsumexp(-tr.safe_norm(tips - point) / soft)
        return jax.nn.sigmoid((0.5 * w - d) / sharpness_m)

    s = jax.vmap(swept)(q)
    in_band = jnp.ones_like(s)
    for px in (x0, x1):
        gap = tr.safe_norm(q - jnp.stack([px, jnp.zeros_like(px)]))
        in_band = in_band * jax.nn.sigmoid((gap - protect_radius_m) / sharpness_m)
    return jnp.sum(in_band * s) / jnp.sum(in_band)
