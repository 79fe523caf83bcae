"""Route cost of one gimbal visiting ground targets in a given order (Xiong 2017, sec. 3.1.2).

Both servos of a move start together, so the slower one sets its time: the paper accumulates, per
move, the larger of the two servo angle changes into the "total route angle" and converts it to time
at the loaded servo speed (330 deg/s), ignoring acceleration. Here the move cost is
max(|d alpha|, |d theta|), the Chebyshev distance in angle space, so route angles obey the triangle
inequality. :func:`move_time_s` adds an optional trapezoidal speed profile; because both servos
share speed and acceleration and the move time grows with the angle, the time of a move is the time
of its larger angle.

Targets are a fixed-size (N, 2) array with an optional boolean ``absent`` (N,) that marks padded or
absent targets (True = absent), so studies can vmap over varying target counts; ``order`` (N,) holds
target indices and visits to absent targets are skipped (the path goes from the previous present
target straight to the next). ``smoothing_rad > 0`` replaces |.| by sqrt(x^2 + s^2) and max by
s logsumexp(./s), both upper bounds (by at most s and s log 2 per move), for gradient-based design;
``smoothing_rad = 0`` is exact. Everything is jit-, vmap- and grad-safe for a fixed order.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from .gimbal import Gimbal, Model, angles_from_ground


def _abs(x: Array, smoothing_rad: ArrayLike) -> Array:
    s = jnp.asarray(smoothing_rad)
    is_smooth = s > 0.0
    s_safe = jnp.where(is_smooth, s, 1.0)  # double-where: no 0/0 in the unused branch's gradient
    return jnp.where(is_smooth, jnp.sqrt(x * x + s_safe * s_safe), jnp.abs(x))


def _max(x: Array, smoothing_rad: ArrayLike) -> Array:
    s = jnp.asarray(smoothing_rad)
    is_smooth = s > 0.0
    s_safe = jnp.where(is_smooth, s, 1.0)
    soft = s_safe * jax.nn.logsumexp(x / s_safe[..., None], axis=-1)
    return jnp.where(is_smooth, soft, jnp.max(x, axis=-1))


def move_angles_rad(angles_in_order: ArrayLike, *, smoothing_rad: ArrayLike = 0.0) -> Array:
    """Return the servo angle changes (..., N - 1, 2), rad, of consecutive moves.

    Args:
        angles_in_order: (..., N, 2) servo angles [alpha, theta] in visiting order, rad.
        smoothing_rad: 0 for |change|; > 0 for the smooth sqrt(change^2 + s^2).
    """
    a = jnp.asarray(angles_in_order)
    return _abs(a[..., 1:, :] - a[..., :-1, :], smoothing_rad)


def move_cost_rad(move_angles: ArrayLike, *, smoothing_rad: ArrayLike = 0.0) -> Array:
    """Return the cost (...,), rad, of moves (..., 2): the larger servo angle change.

    ``smoothing_rad > 0`` uses s logsumexp(angles / s), which exceeds the max by at most s log 2.
    """
    return _max(jnp.asarray(move_angles), smoothing_rad)


def move_time_s(
    angle_rad: ArrayLike, speed_rad_per_s: ArrayLike, accel_rad_per_s2: ArrayLike = jnp.inf
) -> Array:
    """Return the time, s, of a servo move through angle_rad (>= 0) from rest to rest.

    Without an acceleration limit (accel = inf) this is angle / speed (Xiong 2017 sec. 3.1.2). With
    a trapezoidal profile of acceleration a and top speed v, a move of at least v^2 / a takes
    angle / v + v / a, a shorter one never reaches v and takes 2 sqrt(angle / a) (triangular). The
    two branches meet with equal slope at v^2 / a. The derivative at angle = 0 with a finite
    acceleration is +inf in truth; it is returned as 0 so zero-length moves (padding) keep
    gradients finite.
    """
    angle = jnp.asarray(angle_rad)
    v = jnp.asarray(speed_rad_per_s)
    a = jnp.asarray(accel_rad_per_s2)
    is_limited = jnp.isfinite(a)
    a_safe = jnp.where(is_limited, a, 1.0)  # double-where: v / inf and sqrt(. / inf) stay out
    ramp_s = jnp.where(is_limited, v / a_safe, 0.0)  # extra time of accelerating and braking
    is_triangular = is_limited & (angle < v * ramp_s)
    is_tri_moving = is_triangular & (angle > 0.0)
    tri_s = 2.0 * jnp.sqrt(jnp.where(is_tri_moving, angle, 1.0) / a_safe)
    trapezoid_s = angle / v + ramp_s
    return jnp.where(is_triangular, jnp.where(is_tri_moving, tri_s, 0.0), trapezoid_s)


def _route_moves(
    g: Gimbal,
    targets_m: ArrayLike,
    order: ArrayLike,
    *,
    model: Model,
    start_angles: ArrayLike | None,
    absent: ArrayLike | None,
    smoothing_rad: ArrayLike,
) -> tuple[Array, Array, Array]:
    """Return per visit (N,): move cost (0 where no move), is_move and is_visited."""
    targets = jnp.asarray(targets_m)
    order = jnp.asarray(order)
    n = order.shape[0]
    is_present = (
        jnp.ones(targets.shape[0], dtype=bool)
        if absent is None
        else ~jnp.asarray(absent, dtype=bool)
    )
    is_visited = is_present[order]
    # Padding may hold NaN; park absent targets under the gimbal so no NaN reaches any gradient.
    centre = jnp.stack(jnp.broadcast_arrays(g.x_m, g.y_m)).astype(targets.dtype)
    safe_targets = jnp.where(is_present[:, None], targets, centre)
    angles = angles_from_ground(g, safe_targets[order], model=model)  # (n, 2)

    position = jnp.arange(n)
    last_visited = jax.lax.cummax(jnp.where(is_visited, position, -1), axis=0)
    previous = jnp.concatenate([jnp.full((1,), -1, dtype=last_visited.dtype), last_visited[:-1]])
    has_previous = previous >= 0
    previous_angles = angles[jnp.maximum(previous, 0)]
    if start_angles is not None:
        start = jnp.broadcast_to(jnp.asarray(start_angles, dtype=angles.dtype), angles.shape)
        previous_angles = jnp.where(has_previous[:, None], previous_angles, start)
        has_previous = jnp.ones_like(has_previous)
    is_move = is_visited & has_previous
    delta = jnp.where(is_move[:, None], angles - previous_angles, 0.0)
    cost = move_cost_rad(_abs(delta, smoothing_rad), smoothing_rad=smoothing_rad)
    return jnp.where(is_move, cost, 0.0), is_move, is_visited


def route_angle_rad(
    g: Gimbal,
    targets_m: ArrayLike,
    order: ArrayLike,
    *,
    model: Model = "exact",
    start_angles: ArrayLike | None = None,
    absent: ArrayLike | None = None,
    smoothing_rad: ArrayLike = 0.0,
) -> Array:
    """Return the total route angle, rad: the sum of move costs of the open path (Xiong sec. 3.1.2).

    Args:
        g: the gimbal.
        targets_m: (N, 2) ground targets, machine (x, y), metres.
        order: (N,) int target indices in visiting order.
        model: kinematic model converting targets to servo angles.
        start_angles: optional (2,) [alpha, theta] the gimbal starts from; the move from there to
            the first visited target then counts. None: the path starts at its first target.
        absent: optional (N,) bool per target index, True = absent (padding); visits are skipped.
        smoothing_rad: 0 exact; > 0 smooth abs and max (module docstring).
    """
    cost, _, _ = _route_moves(
        g,
        targets_m,
        order,
        model=model,
        start_angles=start_angles,
        absent=absent,
        smoothing_rad=smoothing_rad,
    )
    return jnp.sum(cost)


def route_time_s(
    g: Gimbal,
    targets_m: ArrayLike,
    order: ArrayLike,
    *,
    dwell_s: ArrayLike,
    model: Model = "exact",
    start_angles: ArrayLike | None = None,
    absent: ArrayLike | None = None,
    smoothing_rad: ArrayLike = 0.0,
) -> Array:
    """Return the time, s, to visit the targets in order: moves plus a laser dwell per target.

    Each move takes :func:`move_time_s` of its cost at the gimbal's speed and acceleration limit;
    without a limit the total is route angle / speed + dwell per present target, the paper's
    conversion (Xiong 2017 sec. 3.1.2). Args as :func:`route_angle_rad`, plus ``dwell_s``: exposure
    time per target, s, a scalar or (N,) per target index. A target visited twice dwells twice.
    """
    cost, is_move, is_visited = _route_moves(
        g,
        targets_m,
        order,
        model=model,
        start_angles=start_angles,
        absent=absent,
        smoothing_rad=smoothing_rad,
    )
    n_targets = jnp.shape(targets_m)[0]
    dwell = jnp.broadcast_to(jnp.asarray(dwell_s), (n_targets,))[jnp.asarray(order)]
    moves_s = jnp.where(is_move, move_time_s(cost, g.speed_rad_per_s, g.accel_rad_per_s2), 0.0)
    return jnp.sum(moves_s) + jnp.sum(jnp.where(is_visited, dwell, 0.0))


def move_cost_matrix_rad(
    g: Gimbal, targets_m: ArrayLike, *, model: Model = "exact", smoothing_rad: ArrayLike = 0.0
) -> Array:
    """Return the (N, N) matrix of move costs between every pair of targets, rad.

    Entry (i, j) is the cost of the move from target i to target j: the larger servo angle change
    (Xiong sec. 3.1.2). Symmetric with a zero diagonal; with the Chebyshev cost it obeys the
    triangle inequality, so ordering solvers may treat it as a metric.
    """
    angles = angles_from_ground(g, jnp.asarray(targets_m), model=model)
    delta = _abs(angles[:, None, :] - angles[None, :, :], smoothing_rad)
    return move_cost_rad(delta, smoothing_rad=smoothing_rad)


def move_time_matrix_s(g: Gimbal, targets_m: ArrayLike, *, model: Model = "exact") -> Array:
    """Return the (N, N) matrix of move times, s, at the gimbal's speed and acceleration limit."""
    cost = move_cost_matrix_rad(g, targets_m, model=model)
    return move_time_s(cost, g.speed_rad_per_s, g.accel_rad_per_s2)
