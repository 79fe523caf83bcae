"""Exact trochoid forms of :mod:`wdopt.models.blade`: tip positions and the loop's geometry.

Zhang 2025 eqs. (25)-(28) and the loop quantities derived from eq. (25) (blade module docstring).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from . import _trochoid as tr
from ._blade_tools import RotatingTool, tine_count_of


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
    theta = tool.spin_rad_per_s * t + tool.phase_rad + tr.tine_offsets_rad(tine_count_of(tool))
    p, _, _ = tr.tip_kinematics(
        radius_m=tool.radius_m,
        spin_rad_per_s=tool.spin_rad_per_s,
        forward_speed_m_per_s=tool.forward_speed_m_per_s,
        axis_lateral_m=tool.axis_lateral_m,
        theta_rad=theta,
        t_s=t,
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
    sin(phi*) = lambda phi* with phi* in (arccos(lambda), pi]. Solved by safeguarded Newton steps
    (``_trochoid.solve_loop_half_angle``) and differentiated implicitly, d phi* / d lambda =
    phi* / (cos phi* - lambda). NaN also flags a failed solve (not expected: the bracket always
    holds the root).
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
    return advance_per_rev_m(tool) / tine_count_of(tool)


def spin_for_plant_spacing(
    forward_speed_m_per_s: ArrayLike, plant_spacing_m: ArrayLike, tine_count: ArrayLike
) -> Array:
    """Return the spin 2 pi v / (N s), rad/s, at which one tine passes per plant spacing s.

    Zhang 2025 sets the tine speed from the measured plant spacing and the forward speed; with this
    spin the advance per tine equals s, so the path repeats from plant to plant.
    """
    v = jnp.asarray(forward_speed_m_per_s, dtype=jnp.result_type(forward_speed_m_per_s, float))
    return 2.0 * jnp.pi * v / (jnp.asarray(tine_count) * jnp.asarray(plant_spacing_m))
