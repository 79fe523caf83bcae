"""The tine controller's control law (Zhang 2025): pass phases by dynamic programming, an
accel-limited spin profile through them, and the stem clearance of that profile by the blade model.

Conventions of :mod:`wdopt.models.blade`: tine 0 at angle Phi points along (sin Phi, cos Phi) from
the axis, the spin is dPhi/dt > 0; a stem "passes" when the tine axis is abeam it, and its
*pass phase* is Phi then. For a rotor at constant spin the clearance of a stem at lateral offset y
depends only on lambda = v / (omega R), the pass phase modulo one tine pitch 2 pi / N, and y
(the trochoid is scale-free in time): :func:`clearance_table` tabulates it once at start-up with
:func:`wdopt.models.blade.stem_clearance_m`.

Plan (:func:`plan`), in plan time tau (0 at the plan's start, where the phase is phi0 and the
spin w0), for up to K stems passing at tau_i:

1. Each stem's pass is a DP stage with states (spin level q, pass phase bin g): Q spin levels in
   the drive's range, G bins per tine pitch. A stage costs exp(-clearance / sigma), clearance
   from the table at (lambda_q, g, y_i): summed, this is a soft version of "maximise the smallest
   clearance" (the least predicted damage), which also prefers more clearance for the others.
2. Between two passes (T apart) the phase may advance by any I in [I_min, I_max]: the integrals of
   the spin profiles from w_a to w_b in T that ramp at +-accel to a plateau p and stay in the range
   (I(p) is increasing in p, so every value between is reached). A transition from bin g to g'
   is allowed when (g' - g) dpsi + n 2 pi / N lies in that interval widened by half a bin; the
   minimum over the allowed sources is a circular range minimum, answered from a sparse table.
3. Back-tracking gives (q_i, g_i); the unwrapped pass phases follow, each increment clipped to
   its interval (so the pass phase lies within half a bin of its bin), and each interval's
   plateau p solves I(p) = increment (bisection). After the last stem the spin ramps to the tail
   spin (the rig's nominal spin) and holds.

The result is a piecewise constant-acceleration profile: segment start times, phases, spins and
accelerations (3 per stem interval, 2 for the tail), which the controller follows by distance.
:func:`plan_clearances` is the clearance of each stem under a profile and :func:`record_clearance`
the clearance of a stem under the commands actually sent (phase against distance), both from
:func:`wdopt.models.blade.tine_tip_positions` over the stem's pass window.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from wdopt.models import blade as bl


class LawConsts(NamedTuple):
    """The law's constant arrays (SI), built once by the controller.

    Attributes:
        rotor: the rig's tine rotor (its radius, tine width, count).
        table: clearance (L, G, Y) at lambda_grid x phase bins x y_grid, metres.
        lam0, dlam: first lambda of the table and its step.
        y0, dy: first lateral offset of the table and its step, metres.
        spins: the DP's spin levels (Q,), rad/s.
        accel: the planned acceleration limit, rad/s^2.
        lo, hi: the planned spin range, rad/s.
        tail_spin: spin after the last stem, rad/s.
        sigma: damage scale of the stage cost, metres.
        reach: how far beyond the tip radius a tip can matter to a stem (window half width - R), m.
        stem_clear: stem radius + half the tine width, metres.
    """

    rotor: Any
    table: Array
    lam0: Array
    dlam: Array
    y0: Array
    dy: Array
    spins: Array
    accel: Array
    lo: Array
    hi: Array
    tail_spin: Array
    sigma: Array
    reach: Array
    stem_clear: Array


class Plan(NamedTuple):
    """A planned spin profile (plan time, phases relative to the start's phase input).

    Attributes:
        seg_t, seg_phi, seg_w, seg_acc: segment start times (s), phases (rad), spins (rad/s) and
            accelerations (rad/s^2), (3 K + 2,), non-decreasing in time.
        pass_phi, pass_w: phase and spin at each stem's pass (K,).
        clearance: each stem's clearance under the profile (K,), metres (NaN where not valid).
        cost: the DP's total cost (inf: infeasible).
    """

    seg_t: Array
    seg_phi: Array
    seg_w: Array
    seg_acc: Array
    pass_phi: Array
    pass_w: Array
    clearance: Array
    cost: Array


# -- the clearance table ---------------------------------------------------------------------------


def clearance_table(
    rotor: bl.TineRotor,
    lam: Array,
    phases: Array,
    ys: Array,
    stem_radius_m: float,
    *,
    samples: int,
) -> Array:
    """Return the clearance (L, G, Y) of a stem at (0, y) for each lambda, pass phase and y, m.

    Built with :func:`wdopt.models.blade.stem_clearance_m` at the rotor's spin, the forward speed
    that gives each lambda (the clearance depends on lambda only).
    """
    radius = jnp.asarray(rotor.radius_m)
    w = jnp.asarray(rotor.spin_rad_per_s)

    def one(lam_k: Array, phase: Array) -> Array:
        r = eqx.tree_at(lambda t: (t.forward_speed_m_per_s, t.phase_rad), rotor,
                        (lam_k * w * radius, phase))  # fmt: skip
        stems = jnp.stack([jnp.zeros_like(ys), ys], axis=-1)
        return bl.stem_clearance_m(r, stems, stem_radius_m, samples=samples)

    return jax.vmap(lambda lk: jax.vmap(lambda p: one(lk, p))(phases))(lam)


def _table_at(c: LawConsts, lam: Array, y: Array) -> Array:
    """Bilinear look-up: clearance (K, Q, G) for lambda (Q,) and y (K,)."""
    n_lam, _, n_y = c.table.shape
    fl = jnp.clip((lam - c.lam0) / c.dlam, 0.0, n_lam - 1.0 - 1e-9)
    fy = jnp.clip((y - c.y0) / c.dy, 0.0, n_y - 1.0 - 1e-9)
    il, iy = jnp.floor(fl).astype(int), jnp.floor(fy).astype(int)
    wl, wy = (fl - il)[None, :, None], (fy - iy)[:, None, None]
    g = jnp.arange(c.table.shape[1])[None, None, :]

    def at(a: Array, b: Array) -> Array:
        return c.table[a[None, :, None], g, b[:, None, None]]

    return ((1 - wl) * (1 - wy) * at(il, iy) + wl * (1 - wy) * at(il + 1, iy)
            + (1 - wl) * wy * at(il, iy + 1) + wl * wy * at(il + 1, iy + 1))  # fmt: skip


# -- reachable phase increments ------------------------------------------------------------------


def _integral(p: Array, wa: Array, wb: Array, t: Array, a: Array) -> Array:
    """Phase turned in t when the spin ramps at +-a from wa to plateau p, then to wb."""
    return (
        t * p
        - jnp.sign(p - wa) * (p - wa) ** 2 / (2 * a)
        - jnp.sign(p - wb) * (p - wb) ** 2 / (2 * a)
    )


def increment_range(c: LawConsts, wa: Array, wb: Array, t: Array) -> tuple[Array, Array, Array]:
    """Return (I_min, I_max, feasible) of the phase turned in t going from spin wa to wb."""
    a = c.accel
    feasible = jnp.abs(wa - wb) <= a * t + 1e-12
    p_lo, p_hi = _plateau_bounds(c, wa, wb, t)
    return _integral(p_lo, wa, wb, t, a), _integral(p_hi, wa, wb, t, a), feasible


def _plateau_bounds(c: LawConsts, wa: Array, wb: Array, t: Array) -> tuple[Array, Array]:
    """Lowest and highest plateau of a profile from wa to wb in t, in the spin range."""
    a = c.accel
    p_hi = jnp.maximum(jnp.minimum(c.hi, 0.5 * (wa + wb + a * t)), jnp.maximum(wa, wb))
    p_lo = jnp.minimum(jnp.maximum(c.lo, 0.5 * (wa + wb - a * t)), jnp.minimum(wa, wb))
    return p_lo, p_hi


def _plateau(c: LawConsts, wa: Array, wb: Array, t: Array, target: Array, iters: int = 32) -> Array:
    """The plateau spin whose profile turns ``target`` in t (bisection; I(p) is increasing)."""
    a = c.accel
    p_lo, p_hi = _plateau_bounds(c, wa, wb, t)

    def body(_: int, bounds: tuple[Array, Array]) -> tuple[Array, Array]:
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        below = _integral(mid, wa, wb, t, a) < target
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iters, body, (p_lo, p_hi))
    return 0.5 * (lo + hi)


# -- the DP --------------------------------------------------------------------------------------


def _range_min(v: Array, start: Array, length: Array) -> Array:
    """Min of v[q, start : start + length] (circular in g) for every (q, q', g').

    A sparse table (level j: minima over windows of 2^j) answers each window with two look-ups.

    Args:
        v: values (Q, G).
        start: (Q, Q, G) first source bin, in [0, G).
        length: (Q, Q) window lengths, in [1, G].
    """
    n_q, n_g = v.shape
    width = 2 * n_g
    level = jnp.concatenate([v, v, jnp.full((n_q, n_g), jnp.inf, v.dtype)], axis=1)
    levels = [level[:, :width]]
    h = 1
    while 2 * h <= n_g:
        level = jnp.minimum(level[:, : level.shape[1] - h], level[:, h:])
        levels.append(level[:, :width])
        h *= 2
    table = jnp.stack(levels).reshape(-1)
    j = jnp.floor(jnp.log2(length.astype(v.dtype)) + 1e-6).astype(int)[:, :, None]
    base = (j * n_q + jnp.arange(n_q)[:, None, None]) * width + start
    both = jnp.take(table, jnp.stack([base, base + length[:, :, None] - 2**j]))  # one gather
    return jnp.min(both, axis=0)


def _windows(c: LawConsts, t: Array, n_g: int) -> tuple[Array, Array, Array]:
    """Bin-step windows [k_lo, k_hi] (..., Q, Q) of the increments between spin levels in
    intervals t (...), and whether each pair is feasible."""
    dpsi = 2 * jnp.pi / (c.rotor.tine_count * n_g)
    t = t[..., None, None]
    lo, hi, feas = increment_range(c, c.spins[:, None], c.spins[None, :], t)
    k_lo = jnp.ceil(lo / dpsi - 0.5).astype(int)
    k_hi = jnp.floor(hi / dpsi + 0.5).astype(int)
    return k_lo, jnp.minimum(k_hi, k_lo + n_g - 1), feas


def _best_path(c: LawConsts, phi0: Array, w0: Array, tau: Array, cost: Array,
               valid: Array) -> tuple[Array, Array, Array]:  # fmt: skip
    """Forward DP and back-tracking: the (q_i, g_i) of least total cost, and that cost."""
    n_g = cost.shape[2]
    dpsi = 2 * jnp.pi / (c.rotor.tine_count * n_g)
    pitch = n_g * dpsi
    # Stage 0, from the start state.
    i_min, i_max, ok = increment_range(c, w0, c.spins, tau[0])
    psi = jnp.arange(n_g) * dpsi
    off = jnp.mod(psi[None, :] - phi0 - (i_min[:, None] - 0.5 * dpsi), pitch)
    v0 = jnp.where(ok[:, None] & (off <= (i_max - i_min)[:, None] + dpsi), cost[0], jnp.inf)
    g_all = jnp.arange(n_g)
    k_lo, k_hi, feas = _windows(c, tau[1:] - tau[:-1], n_g)  # (K - 1, Q, Q): stage i from i - 1
    starts = jnp.mod(g_all[None, None, None, :] - k_hi[..., None], n_g)
    stages = (cost[1:], valid[1:], starts, k_hi - k_lo + 1, feas)

    def forward(v: Array, xs: tuple[Array, ...]) -> tuple[Array, Array]:
        cost_i, valid_i, start, length, feas_i = xs
        w = jnp.where(feas_i[:, :, None], _range_min(v, start, length), jnp.inf)
        return jnp.where(valid_i, cost_i + jnp.min(w, axis=0), v), v

    v_last, v_before = jax.lax.scan(
        forward, v0, stages, unroll=True
    )  # v_before[i - 1]: stage i - 1
    flat = jnp.argmin(v_last)
    total = v_last.reshape(-1)[flat]

    # Per stage and target spin level: (window start, window span, feasible) of each source.
    cols = jnp.stack([k_lo, k_hi - k_lo, feas.astype(k_lo.dtype)], axis=1)  # (K - 1, 3, Q, Q)

    def back(state: tuple[Array, Array], xs: tuple[Array, ...]):
        q1, g1 = state  # the state at stage i; find its best source at stage i - 1
        v_prev, valid_i, cols_i = xs
        lo_q, span_q, feas_q = cols_i[:, :, q1]  # (Q,) each: sources into spin level q1
        rel = jnp.mod(g1 - g_all[None, :] - lo_q[:, None], n_g)
        allowed = (feas_q[:, None] > 0) & (rel <= span_q[:, None])
        src = jnp.argmin(jnp.where(allowed, v_prev, jnp.inf))
        prev = (jnp.where(valid_i, src // n_g, q1), jnp.where(valid_i, src % n_g, g1))
        return prev, (q1, g1)

    (q0, g0), (qs, gs) = jax.lax.scan(back, (flat // n_g, flat % n_g),
                                      (v_before, valid[1:], cols), reverse=True,
                                      unroll=True)  # fmt: skip
    return jnp.concatenate([q0[None], qs]), jnp.concatenate([g0[None], gs]), total


def plan(c: LawConsts, phi0: Array, w0: Array, v: Array, tau: Array, y: Array,
         valid: Array, *, window_samples: int) -> Plan:  # fmt: skip
    """Plan the spin profile for the stems passing at tau (module docstring, steps 1-3).

    Args:
        c: the constants.
        phi0, w0: phase (rad, any value) and spin (rad/s, inside [lo, hi]) at tau = 0.
        v: forward speed, m/s (> 0).
        tau: pass times (K,), s, increasing over the valid stems, valid stems first, each at least
            a short interval after the previous one.
        y: the stems' lateral offsets from the tine axis (K,), metres.
        valid: which entries are stems (K,).
        window_samples: samples per stem of the clearance check (static).
    """
    radius = c.rotor.radius_m
    n_k = tau.shape[0]
    n_g = c.table.shape[1]
    dpsi = 2 * jnp.pi / (c.rotor.tine_count * n_g)
    pitch = n_g * dpsi
    lam = v / (c.spins * radius)
    clear = _table_at(c, lam, y)
    cost = jnp.exp(-clear / c.sigma)
    any_valid = jnp.any(valid)
    tau_safe = jnp.where(valid, tau, jnp.max(jnp.where(valid, tau, 0.0)) + 1.0)
    qs, gs, total = _best_path(c, phi0, w0, tau_safe, cost, valid)

    def forward(carry: tuple[Array, Array, Array], i: Array):
        phi_p, w_p, t_p = carry
        wb, t = c.spins[qs[i]], tau_safe[i] - t_p
        lo, hi, _ = increment_range(c, w_p, wb, t)
        pref = jnp.clip(0.5 * (w_p + wb) * t, lo, hi)
        rel = gs[i] * dpsi - phi_p
        i0 = rel + pitch * jnp.ceil((lo - 0.5 * dpsi - rel) / pitch)
        i1 = i0 + pitch
        use1 = (i1 <= hi + 0.5 * dpsi) & (jnp.abs(i1 - pref) < jnp.abs(i0 - pref))
        inc = jnp.clip(jnp.where(use1, i1, i0), lo, hi)
        out = (phi_p, w_p, t_p, wb, t, inc)
        new = (phi_p + inc, wb, tau_safe[i])
        keep = valid[i]
        return jax.tree.map(lambda a, b: jnp.where(keep, a, b), new, carry), out

    start = (jnp.asarray(phi0, tau.dtype), jnp.asarray(w0, tau.dtype), jnp.zeros((), tau.dtype))
    (phi_e, w_e, t_e), (phi_a, wa, ta, wb, tt, inc) = jax.lax.scan(forward, start, jnp.arange(n_k))
    p = _plateau(c, wa, wb, tt, inc)
    a = c.accel
    r1, r2 = jnp.abs(p - wa) / a, jnp.abs(p - wb) / a
    valid_f = valid.astype(tau.dtype)
    # Three segments per interval; an invalid interval is three empty ones at the last pass.
    t1, t2 = ta + r1 * valid_f, ta + (tt - r2) * valid_f
    phi1 = phi_a + r1 * (wa + p) / 2 * valid_f
    phi2 = phi1 + (tt - r1 - r2) * p * valid_f
    t0 = jnp.where(valid, ta, t_e)
    seg_t = jnp.stack([t0, jnp.where(valid, t1, t_e), jnp.where(valid, t2, t_e)], 1).reshape(-1)
    seg_phi = jnp.stack([jnp.where(valid, phi_a, phi_e), jnp.where(valid, phi1, phi_e),
                         jnp.where(valid, phi2, phi_e)], 1).reshape(-1)  # fmt: skip
    seg_w = jnp.stack([jnp.where(valid, wa, w_e), jnp.where(valid, p, w_e),
                       jnp.where(valid, p, w_e)], 1).reshape(-1)  # fmt: skip
    seg_acc = jnp.stack([jnp.sign(p - wa) * a * valid_f, jnp.zeros_like(p),
                         jnp.sign(wb - p) * a * valid_f], 1).reshape(-1)  # fmt: skip
    r_tail = jnp.abs(c.tail_spin - w_e) / a
    seg_t = jnp.concatenate([seg_t, jnp.stack([t_e, t_e + r_tail])])
    seg_phi = jnp.concatenate(
        [seg_phi, jnp.stack([phi_e, phi_e + r_tail * (w_e + c.tail_spin) / 2])]
    )
    seg_w = jnp.concatenate([seg_w, jnp.stack([w_e, c.tail_spin])])
    seg_acc = jnp.concatenate([seg_acc, jnp.stack([jnp.sign(c.tail_spin - w_e) * a, 0.0 * a])])
    pass_phi = phi_a + inc
    prof = (seg_t, seg_phi, seg_w, seg_acc)
    clearance = plan_clearances(c, prof, v, tau_safe, y, samples=window_samples)
    clearance = jnp.where(valid, clearance, jnp.nan)
    total = jnp.where(any_valid, total, 0.0)
    return Plan(seg_t, seg_phi, seg_w, seg_acc, pass_phi, wb, clearance, total)


# -- clearances from tip positions ---------------------------------------------------------------


def profile_phase(prof: tuple[Array, Array, Array, Array], t: Array) -> Array:
    """Phase of a segment profile at plan times t (any shape); before the start: segment 0."""
    seg_t, seg_phi, seg_w, seg_acc = prof
    k = jnp.searchsorted(seg_t, t, side="right", method="compare_all") - 1
    k = jnp.clip(k, 0, seg_t.shape[0] - 1)
    dt = t - seg_t[k]
    return seg_phi[k] + seg_w[k] * dt + 0.5 * seg_acc[k] * dt * dt


def tip_positions(rotor: bl.TineRotor, phase: Array, axis_x: Array) -> Array:
    """Tine tips (..., N, 2) with tine 0 at ``phase`` and the axis at (axis_x, axis_lateral), m.

    :func:`wdopt.models.blade.tine_tip_positions` of the rotor frozen at each phase (spin 0) and
    moved to each axis position (unit forward speed, "time" = the axis position).
    """
    frozen = eqx.tree_at(
        lambda r: (r.spin_rad_per_s, r.forward_speed_m_per_s, r.phase_rad),
        rotor,
        (jnp.zeros((), phase.dtype), jnp.ones((), phase.dtype), phase[..., None]),
    )
    return bl.tine_tip_positions(frozen, axis_x)


def _clearance_at(c: LawConsts, phase: Array, axis_x: Array, y: Array) -> Array:
    """Clearance of a stem at (0, y) to the tips at the sampled (phase, axis_x) (..., S), m.

    Tine 0 from :func:`tip_positions`; the others are it turned by 2 pi k / N about the axis
    (one sine and cosine per sample instead of N).
    """
    one = bl.TineRotor(radius_m=c.rotor.radius_m, spin_rad_per_s=jnp.zeros((), phase.dtype),
                       forward_speed_m_per_s=jnp.ones((), phase.dtype),
                       axis_lateral_m=c.rotor.axis_lateral_m, phase_rad=phase[..., None],
                       tine_count=1)  # fmt: skip
    tip0 = bl.tine_tip_positions(one, axis_x)[..., 0, :]  # tine 0 (..., S, 2)
    axis = jnp.stack([axis_x, jnp.broadcast_to(c.rotor.axis_lateral_m, axis_x.shape)], -1)
    arm = tip0 - axis
    turn = 2 * jnp.pi * jnp.arange(c.rotor.tine_count) / c.rotor.tine_count
    cs, sn = jnp.cos(turn), jnp.sin(turn)  # constants: clockwise turn by 2 pi k / N
    arm_x = arm[..., 0:1] * cs + arm[..., 1:2] * sn
    arm_y = arm[..., 1:2] * cs - arm[..., 0:1] * sn
    rel_x = axis[..., 0:1] + arm_x
    rel_y = axis[..., 1:2] + arm_y - y[..., None, None]
    d2 = jnp.min(rel_x * rel_x + rel_y * rel_y, axis=(-2, -1))
    return jnp.sqrt(d2) - c.stem_clear


def window_m(c: LawConsts) -> Array:
    """Half width of a stem's pass window in axis travel, metres (tips beyond cannot matter)."""
    return c.rotor.radius_m + c.reach


def plan_clearances(c: LawConsts, prof: tuple[Array, Array, Array, Array], v: Array,
                    tau: Array, y: Array, *, samples: int) -> Array:  # fmt: skip
    """Clearance (K,) of stems passing at tau (lateral y) under a profile at speed v, metres."""
    d = jnp.linspace(-1.0, 1.0, samples) * window_m(c)  # axis x relative to the stem
    t = tau[:, None] + d[None, :] / v
    phase = profile_phase(prof, t)
    return _clearance_at(c, phase, jnp.broadcast_to(d, t.shape), y)


def record_clearance(c: LawConsts, phase: Array, y: Array) -> Array:
    """Clearance of one stem from the commanded phases over its pass window, metres.

    Args:
        c: the constants.
        phase: the commanded phase (S,) at axis positions ``window_m(c) * linspace(-1, 1, S)``
            relative to the stem (the caller interpolates its command record), rad.
        y: the stem's lateral offset, metres.
    """
    d = jnp.linspace(-1.0, 1.0, phase.shape[-1]) * window_m(c)
    return _clearance_at(c, phase, d, y)


def lambda_grid(speed_min: float, speed_max: float, spin_min: float, spin_max: float,
                radius: float, n: int) -> tuple[float, float]:  # fmt: skip
    """(first lambda, step) of a table covering the speeds and spins with a 10 % margin."""
    lo = 0.9 * speed_min / (spin_max * radius)
    hi = 1.1 * speed_max / (spin_min * radius)
    return lo, (hi - lo) / (n - 1)


__all__ = [
    "LawConsts",
    "Plan",
    "clearance_table",
    "increment_range",
    "lambda_grid",
    "plan",
    "plan_clearances",
    "profile_phase",
    "record_clearance",
    "tip_positions",
    "window_m",
]
