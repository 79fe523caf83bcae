"""Constrained minimisation on optimistix: an augmented Lagrangian outer loop around BFGS.

optimistix minimises without constraints, so:

* bounds are removed by the reparameterisation u = (1 + sin z) / 2, x = lower + (upper - lower) u:
  every z is feasible for the bounds, and a bound is reached exactly (at z = +- pi / 2 the map is
  stationary, so an optimum on a bound is a smooth minimum in z, which BFGS finds quadratically);
* inequalities g(x) <= 0 and equalities h(x) = 0 enter the Powell-Hestenes-Rockafellar augmented
  Lagrangian  f + sum (max(0, mu + rho g)^2 - mu^2) / (2 rho) + lambda h + rho h^2 / 2,
  minimised over z by ``optx.BFGS`` (``throw=False``); then mu <- max(0, mu + rho g),
  lambda <- lambda + rho h, and rho grows by ``rho_growth`` when the violation did not fall to a
  quarter.

Objective and constraint rows are scaled by their gradient norms at the start (in u-space), so the
penalty weighs them alike. The whole solve is one jittable, vmappable function (``lax.while_loop``
over the outer iterations), so a study can run thousands of solves in one compiled call.

Status codes: 0 converged, 1 outer iteration limit, 2 inner solver failed (optimistix's result
message is kept), 3 model not finite, 4 infeasible (the violation stopped falling while rho grew:
``stall_outer`` outer iterations in a row, or rho at its limit).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from wdopt.design.problem import Compiled
from wdopt.design.solution import STATUS, Solution, bound_multipliers


@dataclass(frozen=True)
class ALSettings:
    """Augmented-Lagrangian settings (tolerances on the scaled problem)."""

    max_outer: int = 30
    rho0: float = 10.0
    rho_growth: float = 10.0
    rho_max: float = 1e9
    feas_tol: float = 1e-9
    opt_tol: float = 1e-12
    inner_rtol: float = 1e-11
    inner_atol: float = 1e-13
    inner_max_steps: int = 400
    stall_outer: int = 4  # outer iterations with < 10 % less violation (rho growing) = infeasible


def _x_of(z: jax.Array, lo: jax.Array, hi: jax.Array) -> jax.Array:
    return lo + (hi - lo) * 0.5 * (1.0 + jnp.sin(z))


def _z_of(x: jax.Array, lo: jax.Array, hi: jax.Array) -> jax.Array:
    u = jnp.clip((x - lo) / (hi - lo), 1e-6, 1.0 - 1e-6)  # off the stationary bound points
    return jnp.arcsin(2.0 * u - 1.0)


def make_core(c: Compiled, settings: ALSettings) -> Any:
    """Return the jittable solve ``core(x0, params) -> dict`` of a compiled problem."""
    lo, hi = jnp.asarray(c.lower), jnp.asarray(c.upper)
    s = settings
    ng, nh = len(c.g_rows), len(c.h_rows)
    solver: Any = optx.BFGS(rtol=s.inner_rtol, atol=s.inner_atol)

    def fz(z: jax.Array, p: Mapping[str, jax.Array]) -> jax.Array:
        return c.f(_x_of(z, lo, hi), p)

    def gz(z: jax.Array, p: Mapping[str, jax.Array]) -> jax.Array:
        return c.g(_x_of(z, lo, hi), p)

    def hz(z: jax.Array, p: Mapping[str, jax.Array]) -> jax.Array:
        return c.h(_x_of(z, lo, hi), p)

    def core(x0: jax.Array, p: Mapping[str, jax.Array]) -> dict[str, Any]:
        z0 = _z_of(jnp.asarray(x0, float), lo, hi)
        # Scales: gradient norms w.r.t. u (dx/du = hi - lo), floored to avoid division by 0.
        du = hi - lo
        f_scale = jnp.maximum(
            jnp.linalg.norm(jax.grad(lambda x: c.f(x, p))(_x_of(z0, lo, hi)) * du), 1e-12
        )
        f_scale = jnp.where(jnp.isfinite(f_scale), f_scale, 1.0)
        x_start = _x_of(z0, lo, hi)
        if ng:
            jg = jax.jacfwd(lambda x: c.g(x, p))(x_start) * du
            g_scale = jnp.maximum(jnp.linalg.norm(jg, axis=1), 1e-9)
            g_scale = jnp.where(jnp.isfinite(g_scale), g_scale, 1.0)
        else:
            g_scale = jnp.ones(0)
        if nh:
            jh = jax.jacfwd(lambda x: c.h(x, p))(x_start) * du
            h_scale = jnp.maximum(jnp.linalg.norm(jh, axis=1), 1e-9)
            h_scale = jnp.where(jnp.isfinite(h_scale), h_scale, 1.0)
        else:
            h_scale = jnp.ones(0)

        def lagrangian(z: jax.Array, args: tuple[jax.Array, ...]) -> jax.Array:
            mu, lam, rho = args
            val = fz(z, p) / f_scale
            if ng:
                gs = gz(z, p) / g_scale
                val = val + jnp.sum(jnp.maximum(0.0, mu + rho * gs) ** 2 - mu**2) / (2.0 * rho)
            if nh:
                hs = hz(z, p) / h_scale
                val = val + jnp.dot(lam, hs) + 0.5 * rho * jnp.sum(hs**2)
            return val

        def violation(z: jax.Array) -> jax.Array:
            v = jnp.zeros(())
            if ng:
                v = jnp.maximum(v, jnp.max(jnp.maximum(gz(z, p) / g_scale, 0.0)))
            if nh:
                v = jnp.maximum(v, jnp.max(jnp.abs(hz(z, p) / h_scale)))
            return v

        hist0 = {k: jnp.full(s.max_outer, jnp.nan) for k in ("f", "viol", "rho")}
        hist0["steps"] = jnp.zeros(s.max_outer, jnp.int32)
        init: dict[str, Any] = {
            "z": z0,
            "mu": jnp.zeros(ng),
            "lam": jnp.zeros(nh),
            "rho": jnp.asarray(s.rho0),
            "k": jnp.asarray(0),
            "viol": violation(z0),
            "f": fz(z0, p),
            "done": jnp.asarray(False),
            "inner_ok": jnp.asarray(True),
            "result": optx.RESULTS.successful,
            "steps": 0,
            "stall": jnp.asarray(0),
            "hist": hist0,
        }

        def cond(st: dict[str, Any]) -> jax.Array:
            return (st["k"] < s.max_outer) & ~st["done"]

        def body(st: dict[str, Any]) -> dict[str, Any]:
            sol: Any = optx.minimise(
                lagrangian,
                solver,
                st["z"],
                args=(st["mu"], st["lam"], st["rho"]),
                max_steps=s.inner_max_steps,
                throw=False,
            )
            z = sol.value
            inner_ok = sol.result == optx.RESULTS.successful
            rho = st["rho"]
            mu, lam = st["mu"], st["lam"]
            if ng:
                mu = jnp.maximum(0.0, mu + rho * gz(z, p) / g_scale)
            if nh:
                lam = lam + rho * hz(z, p) / h_scale
            viol = violation(z)
            f = fz(z, p)
            stalled = viol > 0.25 * st["viol"]
            rho_new = jnp.where(
                stalled & (viol > s.feas_tol), jnp.minimum(rho * s.rho_growth, s.rho_max), rho
            )
            small_step = jnp.abs(f - st["f"]) <= s.opt_tol * (1.0 + jnp.abs(f))
            finite = jnp.isfinite(f) & jnp.all(jnp.isfinite(z))
            stuck = (viol > s.feas_tol) & (viol > 0.9 * st["viol"])
            stall = jnp.where(stuck, st["stall"] + 1, 0)
            done = (
                (~finite)
                | (inner_ok & (viol <= s.feas_tol) & small_step)
                | (stall >= s.stall_outer)
            )
            k = st["k"]
            hist = {
                "f": st["hist"]["f"].at[k].set(f),
                "viol": st["hist"]["viol"].at[k].set(viol),
                "rho": st["hist"]["rho"].at[k].set(rho),
                "steps": st["hist"]["steps"].at[k].set(sol.stats["num_steps"]),
            }
            return {
                "z": z,
                "mu": mu,
                "lam": lam,
                "rho": rho_new,
                "k": k + 1,
                "viol": viol,
                "f": f,
                "done": done,
                "inner_ok": inner_ok,
                "result": sol.result,
                "steps": st["steps"] + sol.stats["num_steps"],
                "stall": stall,
                "hist": hist,
            }

        st: dict[str, Any] = jax.lax.while_loop(cond, body, init)
        x = _x_of(st["z"], lo, hi)
        finite = jnp.isfinite(st["f"]) & jnp.all(jnp.isfinite(x))
        is_stalled = st["stall"] >= s.stall_outer
        converged = st["done"] & finite & ~is_stalled
        status = jnp.where(
            ~finite,
            3,
            jnp.where(
                converged,
                0,
                jnp.where(
                    is_stalled | ((st["viol"] > s.feas_tol) & (st["rho"] >= s.rho_max)),
                    4,
                    jnp.where(~st["inner_ok"], 2, 1),
                ),
            ),
        )
        # Multipliers of the unscaled problem (d f / d constraint).
        mu = st["mu"] * f_scale / g_scale if ng else st["mu"]
        lam = st["lam"] * f_scale / h_scale if nh else st["lam"]
        return {
            "x": x,
            "f": st["f"],
            "mu": mu,
            "lam": lam,
            "status": status,
            "outer": st["k"],
            "steps": st["steps"],
            "hist": st["hist"],
            "result": st["result"],
            "viol": st["viol"],
        }

    return core


# Compiled solves, most recently used last; bounded so that a long study or a test session that
# builds many problems does not keep every executable (and its problem) alive.
_CORE_CACHE_SIZE = 32
_CORES: OrderedDict[tuple[Any, ...], tuple[Compiled, Any]] = OrderedDict()


def _compiled_core(c: Compiled, key: tuple[Any, ...], build: Any, *args: Any) -> tuple[Any, float]:
    """Return the ahead-of-time compiled solve for (problem, key) and its compile time, s.

    The compile time is that of ``jit(core).lower(*args).compile()`` (NaN when it came from the
    cache). An entry is reused only for the very same compiled problem object.
    """
    full = (id(c), *key)
    hit = _CORES.get(full)
    if hit is not None and hit[0] is c:
        _CORES.move_to_end(full)
        return hit[1], float("nan")
    t0 = time.perf_counter()
    exe = jax.jit(build()).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    _CORES[full] = (c, exe)
    while len(_CORES) > _CORE_CACHE_SIZE:
        _CORES.popitem(last=False)
    return exe, compile_s


def solve(
    c: Compiled,
    *,
    x0_si: np.ndarray | None = None,
    params: Mapping[str, float] | None = None,
    settings: ALSettings | None = None,
) -> Solution:
    """Solve a compiled problem with the augmented Lagrangian; never raises on solver failure.

    The solve is compiled ahead of time once per (problem, settings) and kept in a bounded
    cache; the compile time is reported apart from the solve time (``compile_time_s``, NaN when
    the compiled solve was reused).
    """
    from wdopt.design.problem import initial_values_si

    settings = settings or ALSettings()
    p = c.params(**(params or {}))
    x0 = initial_values_si(c.problem.rig, c.resolved) if x0_si is None else np.asarray(x0_si)
    x0j = jnp.asarray(x0, float)
    core, compile_s = _compiled_core(c, (settings,), lambda: make_core(c, settings), x0j, p)
    t0 = time.perf_counter()
    out = jax.block_until_ready(core(x0j, p))
    elapsed = time.perf_counter() - t0
    return _solution(c, out, p, elapsed, compile_s)


def _solution(
    c: Compiled, out: dict[str, Any], p: Mapping[str, jax.Array], elapsed: float, compile_s: float
) -> Solution:
    x = np.asarray(out["x"])
    mu, lam = np.asarray(out["mu"]), np.asarray(out["lam"])
    status = STATUS[int(out["status"])]
    message = ""
    if status == "inner_failed":
        results: Any = optx.RESULTS
        message = f"optimistix: {results[out['result']]}"
    elif status == "infeasible":
        message = (
            f"constraints still violated by {float(out['viol']):.3g} (scaled) after the "
            "penalty grew without reducing it"
        )
    elif status == "nonfinite":
        message = "the model returned NaN or inf during the solve"
    elif status == "max_iterations":
        message = f"no convergence in {int(out['outer'])} outer iterations"
    xj = jnp.asarray(x)
    g = np.asarray(c.g(xj, p))
    h = np.asarray(c.h(xj, p))
    finite = bool(np.all(np.isfinite(x)))
    bm = bound_multipliers(c, x, p, mu, lam) if finite else np.full_like(x, np.nan)
    k = int(out["outer"])
    hist = {name: np.asarray(v)[:k] for name, v in out["hist"].items()}
    hist["f"] = c.sign * hist["f"]
    objective = c.sign * float(c.f(xj, p)) if finite else float("nan")
    return Solution(
        x_si=x,
        objective=objective,
        g=g,
        h=h,
        mu=mu,
        lam=lam,
        bound_multipliers=bm,
        status=status,
        message=message,
        outer_iterations=k,
        inner_steps=int(out["steps"]),
        history=hist,
        solve_time_s=elapsed,
        compile_time_s=compile_s,
        params={k2: float(v) for k2, v in p.items()},
    )


# Chunk capacity of solve_batch: one compiled program serves every batch size (smaller batches
# leave the tail unused, larger ones run in chunks of it).
BATCH_CHUNK = 256


def solve_batch(
    c: Compiled,
    params: Mapping[str, np.ndarray],
    *,
    x0_si: np.ndarray | None = None,
    settings: ALSettings | None = None,
    chunk: int = BATCH_CHUNK,
    exact: bool = False,
) -> dict[str, np.ndarray]:
    """Solve the problem for a batch of parameter values, each member with its own iterations.

    One compiled program per (problem, settings, chunk) solves up to ``chunk`` members in a
    loop of single solves (see :mod:`wdopt.design._batch`: no member waits for the slowest, and
    each runs its own iterations, as :func:`solve` from the same start); any batch size B >= 1
    reuses it, in chunks of ``chunk``, so memory is flat in B beyond one chunk.

    The chunk program's rounding is not bit-for-bit that of the single solve's program (XLA
    compiles the solve inside a loop), so where the optimum is flat (an interior minimum, x
    fixed to about sqrt(opt_tol)) x may differ from :func:`solve`'s by ~1e-8 relative. A
    member's result does not depend on its chunk, its position or B. ``exact=True`` calls
    :func:`solve`'s own compiled program once per member instead (bit-identical to it, no
    compile of its own, 10-20 % slower per solve).

    Args:
        c: the compiled problem.
        params: parameter name -> (B,) values (others keep the problem's values).
        x0_si: start, (n,) common to all or (B, n) per member (default: the rig's design).
        settings: solver settings.
        chunk: members per compiled call (the padded length; a new value compiles once more).
        exact: solve member by member with :func:`solve`'s compiled program.

    Returns:
        ``x`` (B, n) SI, ``objective`` (B,), ``status`` (B,) codes into STATUS, ``outer`` (B,)
        outer iterations, ``inner_steps`` (B,) BFGS steps in all, ``violation`` (B,) the scaled
        constraint violation at the end.

    Raises:
        ValueError: for unknown parameters, batches of different or zero length, a start of the
            wrong shape, or ``chunk`` < 1.
    """
    from wdopt.design import _batch
    from wdopt.design.problem import initial_values_si

    if chunk < 1:
        raise ValueError(f"solve_batch: chunk = {chunk} members; must be >= 1")
    settings = settings or ALSettings()
    x0 = initial_values_si(c.problem.rig, c.resolved) if x0_si is None else np.asarray(x0_si)
    b, values, x0s = _batch.batch_inputs(c.params(), params, x0, "solve_batch")
    if exact:
        one = {k: jnp.asarray(v[0]) for k, v in values.items()}
        single, _ = _compiled_core(
            c, (settings,), lambda: make_core(c, settings), jnp.asarray(x0s[0]), one
        )
        out = _batch.run_singles(single, b, values, x0s)
    else:
        out = _chunked(c, settings, chunk, b, values, x0s)
    return {
        "x": out["x"],
        "objective": c.sign * out["f"],
        "status": out["status"],
        "outer": out["outer"],
        "inner_steps": out["steps"],
        "violation": out["viol"],
    }


def _chunked(
    c: Compiled,
    settings: ALSettings,
    chunk: int,
    b: int,
    values: Mapping[str, np.ndarray],
    x0s: np.ndarray,
) -> dict[str, np.ndarray]:
    from wdopt.design import _batch

    args = (
        jnp.zeros((chunk, x0s.shape[1])),
        {k: jnp.zeros(chunk) for k in values},
        jnp.asarray(chunk),
    )
    exe, _ = _compiled_core(
        c,
        (settings, "chunk", chunk),
        lambda: _batch.chunked_core(make_core(c, settings), chunk),
        *args,
    )
    return _batch.run_chunks(exe, chunk, b, values, x0s)
