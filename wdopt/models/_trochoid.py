"""Private helpers for :mod:`wdopt.models.blade`: tip kinematics, distances, 1-D refinement.

Angles follow blade.py: a tine (or a disc direction) at angle theta points along (sin theta,
cos theta) in the ground frame (x forward, y left), so theta is measured from +y towards +x.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

_INV_PHI = 0.5 * (5.0**0.5 - 1.0)  # 0.618..., the golden-section shrink factor
_GOLDEN_ITERS = 48


def safe_sqrt(sq: ArrayLike) -> Array:
    """Return sqrt(sq) for sq >= 0 with a finite (zero) gradient at sq = 0 (double-where)."""
    sq = jnp.asarray(sq)
    pos = sq > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def safe_norm(v: ArrayLike) -> Array:
    """Return the Euclidean norm over the last axis, gradient-safe at the origin."""
    v = jnp.asarray(v)
    return safe_sqrt(jnp.sum(v * v, axis=-1))


def safe_angle(x: ArrayLike, y: ArrayLike) -> Array:
    """Return the blade.py angle of the vector (x, y), i.e. atan2(x, y); 0 at the origin."""
    x, y = jnp.asarray(x), jnp.asarray(y)
    zero = (x == 0.0) & (y == 0.0)
    return jnp.where(zero, 0.0, jnp.arctan2(jnp.where(zero, 0.0, x), jnp.where(zero, 1.0, y)))


def tine_offsets_rad(tine_count: int) -> Array:
    """Return the angular offsets 2 pi k / N of the N tines, shape (N,)."""
    return 2.0 * jnp.pi * jnp.arange(tine_count) / tine_count


def tip_kinematics(
    *,
    radius_m: ArrayLike,
    spin_rad_per_s: ArrayLike,
    forward_speed_m_per_s: ArrayLike,
    axis_lateral_m: ArrayLike,
    theta_rad: ArrayLike,
    t_s: ArrayLike,
) -> tuple[Array, Array, Array]:
    """Return tip position, velocity and acceleration (..., 2) for tine angles theta at times t.

    Zhang 2025 eq. (25) with the axis moving along y = axis_lateral: x = v t + R sin(theta),
    y = axis_lateral + R cos(theta), theta = omega t + const. Units m, m/s, m/s^2.
    """
    radius, spin = jnp.asarray(radius_m), jnp.asarray(spin_rad_per_s)
    speed, t = jnp.asarray(forward_speed_m_per_s), jnp.asarray(t_s)
    s, c = jnp.sin(theta_rad), jnp.cos(theta_rad)
    p = jnp.stack([speed * t + radius * s, axis_lateral_m + radius * c], axis=-1)
    dp = jnp.stack([speed + radius * spin * c, -radius * spin * s], axis=-1)
    ddp = jnp.stack([-radius * spin**2 * s, -radius * spin**2 * c], axis=-1)
    return p, dp, ddp


def segment_distance(p: Array, direction: Array, length: ArrayLike) -> Array:
    """Return the distance from points p (..., 2) to the segment from 0 to length * direction."""
    u = jnp.clip(jnp.sum(p * direction, axis=-1), 0.0, length)
    return safe_norm(p - u[..., None] * direction)


def newton_minimise(
    derivs: Callable[[Array], tuple[Array, Array]], s0: Array, lo: Array, hi: Array, steps: int
) -> Array:
    """Refine a minimiser of a scalar function by safeguarded Newton steps on f'(s) = 0.

    ``derivs(s)`` returns (f'(s), f''(s)), elementwise over any shape. Iterates stay in [lo, hi];
    where f'' <= 0 (no local convexity) a bisection-sized step downhill is taken instead.
    """

    def body(_: int, s: Array) -> Array:
        g, gp = derivs(s)
        convex = gp > 0.0
        step = jnp.where(convex, -g / jnp.where(convex, gp, 1.0), -jnp.sign(g) * 0.25 * (hi - lo))
        return jnp.clip(s + step, lo, hi)

    return jax.lax.fori_loop(0, steps, body, s0)


def golden_minimise(f: Callable[[Array], Array], lo: Array, hi: Array, iters: int) -> Array:
    """Return the golden-section minimiser of a scalar function, unimodal on [lo, hi].

    Derivative-free, so it also converges to minima at kinks (e.g. where a signed distance switches
    between boundary pieces). The bracket shrinks by 0.618 per iteration, one evaluation each.
    """
    c = hi - _INV_PHI * (hi - lo)
    d = lo + _INV_PHI * (hi - lo)

    def body(_: int, state: tuple[Array, ...]) -> tuple[Array, ...]:
        a, b, c, d, fc, fd = state
        left = fc < fd  # the minimum lies in [a, d]
        a, b = jnp.where(left, a, c), jnp.where(left, d, b)
        x_new = jnp.where(left, b - _INV_PHI * (b - a), a + _INV_PHI * (b - a))
        f_new = f(x_new)
        c, d, fc, fd = (
            jnp.where(left, x_new, d),
            jnp.where(left, c, x_new),
            jnp.where(left, f_new, fd),
            jnp.where(left, fc, f_new),
        )
        return a, b, c, d, fc, fd

    _, _, c, d, fc, fd = jax.lax.fori_loop(0, iters, body, (lo, hi, c, d, f(c), f(d)))
    return jnp.where(fc < fd, c, d)


_HALF_ANGLE_NEWTON_STEPS = 6


def solve_loop_half_angle(lam: Array) -> tuple[Array, Array]:
    """Solve sin(phi) = lambda phi on [arccos(lambda), pi] for a scalar lambda in [0, 1).

    Returns (phi, ok), ok where phi is finite. g(phi) = sin(phi) - lambda phi rises on
    (0, arccos(lambda)) and falls, concave, after it, so the bracket holds exactly one root and
    Newton steps clipped to the bracket converge to it. The start sqrt(6 (1 - lambda)) is the root
    of the cubic series (exact as lambda -> 1); from there five steps reach the float64 rounding
    of g over lambda in [0, 1) and six are taken. This replaced an optimistix bisection (about 50
    steps to 8 eps, 20x slower under vmap, ``benchmarks/bench_sweep_models.py``). As lambda -> 1
    the root is a near-double one and phi is known only to about sqrt(eps / (1 - lambda)), by any
    method. Gradient by the implicit function theorem, d phi / d lambda = phi / (cos phi - lambda).
    """
    sg = jax.lax.stop_gradient
    lam = jnp.asarray(lam, dtype=jnp.result_type(lam, float))
    lam_c = sg(lam)
    lower = jnp.arccos(lam_c)
    upper = jnp.asarray(jnp.pi, lower.dtype)

    def newton(_: int, phi: Array) -> Array:
        g = jnp.sin(phi) - lam_c * phi
        slope = jnp.cos(phi) - lam_c
        falls = slope < 0.0  # false only at phi = arccos(lambda) itself
        step = jnp.where(falls, g / jnp.where(falls, slope, -1.0), 0.0)
        return jnp.clip(phi - step, lower, upper)

    start = jnp.clip(jnp.sqrt(6.0 * (1.0 - lam_c)), lower, upper)
    # Unrolled: XLA fuses the steps into one elementwise kernel (a loop makes a pass each).
    phi = sg(jax.lax.fori_loop(0, _HALF_ANGLE_NEWTON_STEPS, newton, start, unroll=True))
    slope = sg(jnp.cos(phi) - lam)
    falls = slope < 0.0
    # One more Newton step with lambda live: its value is phi (g(phi) ~ 0), its derivative the
    # implicit one, -(dg/dlambda) / (dg/dphi).
    phi = phi - jnp.where(falls, (jnp.sin(phi) - lam * phi) / jnp.where(falls, slope, -1.0), 0.0)
    return phi, jnp.isfinite(phi)


def min_distance_to_tips(
    radius: ArrayLike,
    spin: ArrayLike,
    speed: ArrayLike,
    lateral: ArrayLike,
    offsets: ArrayLike,
    c: Array,
    *,
    samples: int,
    steps: int,
    candidates: int = 3,
) -> Array:
    """Return the minimum over tines and times of |tip(t) - c| for one point c (2,), metres.

    ``offsets`` (N,) are the tine angles at t = 0. Per tine, the ``candidates`` lowest discrete
    local minima of the sampled distance are refined by Newton, so a near tie between two basins
    (a loop passing close to c twice) does not make the result jump by the sampling error.
    """
    R, om, v = jnp.asarray(radius), jnp.asarray(spin), jnp.asarray(speed)
    offsets = jnp.asarray(offsets)
    # Window: when the axis is abeam c every tip is within D = R + |dy| of c; with the axis farther
    # than R + D from c along x a tip is farther than D from c, so it cannot be the closest. For
    # v = 0 the path is periodic and one revolution suffices.
    moving = v > 0.0
    v_safe = jnp.where(moving, v, 1.0)
    t_mid = jnp.where(moving, c[0] / v_safe, 0.0)
    half = jnp.where(moving, (2.0 * R + jnp.abs(c[1] - lateral)) / v_safe, jnp.pi / om)
    offs = offsets[:, None]  # s arrays are (N, M): tine, sample

    def kin(s: Array) -> tuple[Array, Array, Array]:  # (N, M) -> (N, M, 2) each
        t = t_mid + s * half
        p, dp, ddp = tip_kinematics(
            radius_m=R,
            spin_rad_per_s=om,
            forward_speed_m_per_s=v,
            axis_lateral_m=lateral,
            theta_rad=om * t + offs,
            t_s=t,
        )
        return p - c, dp * half, ddp * half**2

    def dist_sq(s: Array) -> Array:
        rel, _, _ = kin(s)
        return jnp.sum(rel * rel, axis=-1)

    def derivs(s: Array) -> tuple[Array, Array]:  # of |p - c|^2 / 2 with respect to s
        rel, dp, ddp = kin(s)
        return jnp.sum(rel * dp, -1), jnp.sum(dp * dp, -1) + jnp.sum(rel * ddp, -1)

    n = offsets.shape[-1]
    grid = jnp.linspace(-1.0, 1.0, samples, dtype=jnp.result_type(half, float))
    d2 = dist_sq(jnp.broadcast_to(grid, (n, samples)))
    inf = jnp.full((n, 1), jnp.inf, d2.dtype)
    left, right = jnp.concatenate([inf, d2[:, :-1]], 1), jnp.concatenate([d2[:, 1:], inf], 1)
    score = jnp.where((d2 <= left) & (d2 <= right), d2, jnp.inf)
    _, idx = jax.lax.top_k(-score, min(candidates, samples))  # (N, K) lowest local minima
    s0 = grid[idx]
    h = 2.0 / (samples - 1)
    lo, hi = jnp.maximum(s0 - h, -1.0), jnp.minimum(s0 + h, 1.0)
    # Envelope theorem: at a stationary s* the value's gradient is the partial one at fixed s*
    # (s is the window coordinate, so the window's own dependence on the parameters drops out).
    s_star = jax.lax.stop_gradient(newton_minimise(derivs, s0, lo, hi, steps))
    best = jnp.minimum(dist_sq(s_star), dist_sq(s0))
    return safe_sqrt(jnp.min(best))


def cutout_boundary_distances(
    radius: ArrayLike, half_angle: ArrayLike, pts: Array
) -> tuple[Array, Array, Array, Array]:
    """Return the distances (...) to the +edge, -edge and solid rim arc, and the inside flag.

    The solid is {rho <= R, |angle| >= half_angle}, angle = atan2(x, y) from the tool +y axis; the
    edges are the segments from the axis to the rim at angles +-half_angle. The arc distance is
    inf where the point's angle is inside the cut-out (there the arc's nearest points are its ends,
    which are the edges' ends).
    """
    R, half = radius, jnp.asarray(half_angle)
    rho = safe_norm(pts)
    ang = jnp.abs(safe_angle(pts[..., 0], pts[..., 1]))
    e_plus = jnp.stack([jnp.sin(half), jnp.cos(half)])
    e_minus = jnp.stack([-jnp.sin(half), jnp.cos(half)])
    on_solid_arc = ang >= half
    d_arc = jnp.where(on_solid_arc, jnp.abs(rho - R), jnp.inf)
    inside = (rho < R) & on_solid_arc
    return segment_distance(pts, e_plus, R), segment_distance(pts, e_minus, R), d_arc, inside


def cutout_signed_distance(radius: ArrayLike, half_angle: ArrayLike, pts: Array) -> Array:
    """Return the signed distance from tool-frame points (..., 2) to a disc minus a sector."""
    d_plus, d_minus, d_arc, inside = cutout_boundary_distances(radius, half_angle, pts)
    d_bnd = jnp.minimum(jnp.minimum(d_plus, d_minus), d_arc)
    return jnp.where(inside, -d_bnd, d_bnd)


def window_minimum(
    f: Callable[[Array], Array],
    pieces: Callable[[Array], Array],
    *,
    samples: int,
    iters: int,
    kink_tol: float = 1e-9,
) -> Array:
    """Return min over s in [-1, 1] of a scalar f(s), differentiable in f's closed-over parameters.

    Dense samples, then golden section in the best sample's bracket (it also converges to minima
    at kinks). Then:

    * smooth minimum: two Newton steps on f'(s) = 0 pin the minimiser to float precision (golden
      section alone gets it only to ~sqrt(eps)) and f is evaluated there with s held fixed
      (envelope theorem);
    * kink minimum, where the two largest of ``pieces(s)`` (K smooth functions whose maximum is f
      near such minima) cross with opposite slopes: the minimiser follows the crossing,
      ds/dtheta = -g_theta / g_s for g = h_a - h_b (implicit function theorem), and f = h_a there.
    """
    sg = jax.lax.stop_gradient
    grid = jnp.linspace(-1.0, 1.0, samples)
    s0 = sg(grid[jnp.argmin(f(grid))])
    h = 2.0 / (samples - 1)
    lo, hi = jnp.maximum(s0 - h, -1.0), jnp.minimum(s0 + h, 1.0)
    s_gold = sg(golden_minimise(f, lo, hi, iters))

    def newton(_: int, s: Array) -> Array:  # derivatives in s only, constants for the caller
        slope, curv = jax.jvp(jax.grad(f), (s,), (jnp.ones_like(s),))
        slope, curv = sg(slope), sg(curv)
        step = jnp.where(curv > 0.0, -slope / jnp.where(curv > 0.0, curv, 1.0), 0.0)
        return jnp.clip(s + step, lo, hi)

    s_new = jax.lax.fori_loop(0, 2, newton, s_gold)
    # Keep the polish unless it made f worse (beyond rounding): at a kink Newton is meaningless.
    f_gold = sg(f(s_gold))
    better = sg(f(s_new)) <= f_gold + 1e-14 * (1.0 + jnp.abs(f_gold))
    s_star = sg(jnp.where(better, s_new, s_gold))

    vals, slopes = jax.jvp(pieces, (s_star,), (jnp.ones_like(s_star),))
    vals, slopes = sg(vals), sg(slopes)
    top, idx = jax.lax.top_k(vals, 2)
    slope_a, slope_b = slopes[idx[0]], slopes[idx[1]]
    kink = (top[0] - top[1] < kink_tol) & (slope_a * slope_b < 0.0)
    gap_slope = jnp.where(kink, slope_a - slope_b, 1.0)

    def gap(s: Array) -> Array:
        p = pieces(s)
        return p[idx[0]] - p[idx[1]]

    s_follow = s_star - (gap(s_star) - sg(gap(s_star))) / gap_slope  # value s*, IFT derivative
    value = jnp.where(kink, pieces(s_follow)[idx[0]], f(s_star))
    return jnp.minimum(value, f(s0))


@eqx.filter_jit
def disc_pass_clearances(
    radius: ArrayLike,
    cutout: ArrayLike,
    spin: ArrayLike,
    speed: ArrayLike,
    lateral: ArrayLike,
    phase: ArrayLike,
    radii: Array,
    *,
    samples: int,
) -> Array:
    """Return the C-disc pass clearance (K,) for stem radii (K,); see disc_stem_clearance_m."""
    R, om, v, lat = (jnp.asarray(a) for a in (radius, spin, speed, lateral))
    cutout = jnp.asarray(cutout)
    moving = v > 0.0
    v_safe = jnp.where(moving, v, 1.0)
    # Pass window (blade docstring): |v t| <= sqrt((R + |d|)^2 - d^2) = sqrt(R^2 + 2 R |d|).
    half = jnp.where(moving, jnp.sqrt(R**2 + 2.0 * R * jnp.abs(lat)) / v_safe, jnp.pi / om)

    def stem_in_tool(s: Array) -> Array:
        t = s * half
        qx, qy = -v * t, -lat + jnp.zeros_like(t)  # the stem (0, 0) relative to the axis, ground
        psi = phase + om * t
        cs, sn = jnp.cos(psi), jnp.sin(psi)
        return jnp.stack([qx * cs - qy * sn, qy * cs + qx * sn], axis=-1)

    def one(r: Array) -> Array:
        def clearance(s: Array) -> Array:
            return cutout_signed_distance(R, 0.5 * cutout, stem_in_tool(s)) - r

        def inside_pieces(s: Array) -> Array:  # the clearance is their max where the stem is cut
            d_plus, d_minus, d_arc, _ = cutout_boundary_distances(R, 0.5 * cutout, stem_in_tool(s))
            return -jnp.stack([d_plus, d_minus, jnp.where(jnp.isfinite(d_arc), d_arc, 1.0)]) - r

        return window_minimum(clearance, inside_pieces, samples=samples, iters=_GOLDEN_ITERS)

    return jax.vmap(one)(radii)


def check_motion(owner: str, tool: Any) -> None:
    """Validate the fields shared by rotors and discs (radius, spin, speed, lateral, phase)."""
    check_field(owner, "radius_m", tool.radius_m, "m", "> 0", lambda a: a > 0)
    check_field(owner, "spin_rad_per_s", tool.spin_rad_per_s, "rad/s", "> 0", lambda a: a > 0)
    speed = tool.forward_speed_m_per_s
    check_field(owner, "forward_speed_m_per_s", speed, "m/s", ">= 0", lambda a: a >= 0)
    check_field(owner, "axis_lateral_m", tool.axis_lateral_m, "m", "finite")
    check_field(owner, "phase_rad", tool.phase_rad, "rad", "finite")


def check_field(
    owner: str,
    field: str,
    value: ArrayLike,
    unit: str,
    need: str,
    ok: Callable[[np.ndarray], np.ndarray] | None = None,
) -> None:
    """Raise ValueError naming owner.field, the requirement, the value and its unit."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}.{field} must be finite, got {value} {unit}")
    if ok is not None and not np.all(ok(arr)):
        raise ValueError(f"{owner}.{field} must be {need}, got {value} {unit}")
