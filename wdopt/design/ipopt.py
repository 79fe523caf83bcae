"""The independent second solver: the same compiled problem solved by IPOPT through CasADi.

The models are written once, in JAX: CasADi sees them as ``casadi.Callback`` functions whose values
and Jacobians are jitted JAX calls (the Hessian is IPOPT's limited-memory approximation). The
variables are scaled to u in [0, 1] by their bounds (IPOPT's box), the objective and constraint
rows by their gradient norms at the start, as in :mod:`wdopt.design.al`, so both solvers see the
same well-scaled problem but share no solver code.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi
import jax
import jax.numpy as jnp
import numpy as np

from wdopt.design.problem import Compiled, initial_values_si
from wdopt.design.solution import Solution, bound_multipliers


class _JaxCallback(casadi.Callback):
    """A dense R^n -> R^m function for CasADi, with its Jacobian, evaluated by jitted JAX."""

    def __init__(
        self,
        name: str,
        fn: Callable[[np.ndarray], np.ndarray],
        jac: Callable[[np.ndarray], np.ndarray],
        n: int,
        m: int,
    ) -> None:
        casadi.Callback.__init__(self)
        self._fn, self._jac, self._n, self._m = fn, jac, n, m
        self._jac_cb: _JacobianCallback | None = None
        self.construct(name, {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> Any:
        return casadi.Sparsity.dense(self._n, 1)

    def get_sparsity_out(self, i: int) -> Any:
        return casadi.Sparsity.dense(self._m, 1)

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        return [casadi.DM(self._fn(np.asarray(arg[0]).reshape(-1)))]

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames: Any, onames: Any, opts: Any) -> Any:
        self._jac_cb = _JacobianCallback(name, self._jac, self._n, self._m, opts)
        return self._jac_cb


class _JacobianCallback(casadi.Callback):
    """The Jacobian of a _JaxCallback: inputs (x, nominal output), output the (m, n) matrix."""

    def __init__(
        self, name: str, jac: Callable[[np.ndarray], np.ndarray], n: int, m: int, opts: Any
    ) -> None:
        casadi.Callback.__init__(self)
        self._jac, self._n, self._m = jac, n, m
        self.construct(name, opts)

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> Any:
        return casadi.Sparsity.dense(self._n, 1) if i == 0 else casadi.Sparsity.dense(self._m, 1)

    def get_sparsity_out(self, i: int) -> Any:
        return casadi.Sparsity.dense(self._m, self._n)

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        return [casadi.DM(self._jac(np.asarray(arg[0]).reshape(-1)))]


@dataclass(frozen=True)
class _Functions:
    f: Callable[..., jax.Array]
    grad_f: Callable[..., jax.Array]
    cons: Callable[..., jax.Array]
    jac_cons: Callable[..., jax.Array]


_CACHE: dict[int, tuple[Compiled, _Functions]] = {}


def _functions(c: Compiled) -> _Functions:
    """Return the jitted functions of u in [0, 1]^n and params, compiled once per problem."""
    hit = _CACHE.get(id(c))
    if hit is not None and hit[0] is c:
        return hit[1]
    lo, du = jnp.asarray(c.lower), jnp.asarray(c.upper - c.lower)

    def f(u: jax.Array, p: Mapping[str, jax.Array]) -> jax.Array:
        return c.f(lo + du * u, p)

    def cons(u: jax.Array, p: Mapping[str, jax.Array]) -> jax.Array:
        x = lo + du * u
        return jnp.concatenate([c.g(x, p), c.h(x, p)])

    fns = _Functions(jax.jit(f), jax.jit(jax.grad(f)), jax.jit(cons), jax.jit(jax.jacfwd(cons)))
    _CACHE[id(c)] = (c, fns)
    return fns


_STEP_FAILURES = (
    "Error_In_Step_Computation",
    "Search_Direction_Becomes_Too_Small",
    "Restoration_Failed",
    "Maximum_Iterations_Exceeded",
)


def _kkt_residual(
    grad_f: np.ndarray,
    jac: np.ndarray,
    cons: np.ndarray,
    lam_g: np.ndarray,
    lam_x: np.ndarray,
    ng: int,
) -> float:
    """Return the max of stationarity, feasibility and complementarity residuals (scaled)."""
    stationarity = grad_f + jac.T @ lam_g + lam_x
    g, h = cons[:ng], cons[ng:]
    parts = [np.abs(stationarity), np.maximum(g, 0.0), np.abs(h), np.abs(lam_g[:ng] * g)]
    parts.append(np.maximum(-lam_g[:ng], 0.0))  # inequality multipliers must not be negative
    return float(max((np.max(p) for p in parts if p.size), default=0.0))


def solve_ipopt(
    c: Compiled,
    *,
    x0_si: np.ndarray | None = None,
    params: Mapping[str, float] | None = None,
    tol: float = 1e-8,
    max_iter: int = 500,
    kkt_tol: float = 1e-6,
) -> Solution:
    """Solve a compiled problem with IPOPT (CasADi); never raises on solver failure."""
    p = c.params(**(params or {}))
    lo, hi = c.lower, c.upper
    du = jnp.asarray(hi - lo)
    x0 = initial_values_si(c.problem.rig, c.resolved) if x0_si is None else np.asarray(x0_si)
    n = len(lo)
    ng, nh = len(c.g_rows), len(c.h_rows)

    def x_of(u: jax.Array) -> jax.Array:
        return jnp.asarray(lo) + du * u

    fns = _functions(c)
    u0 = np.clip((x0 - lo) / (hi - lo), 0.0, 1.0)
    f_scale = float(np.maximum(np.linalg.norm(np.asarray(fns.grad_f(jnp.asarray(u0), p))), 1e-12))
    jcons0 = np.asarray(fns.jac_cons(jnp.asarray(u0), p)).reshape(ng + nh, n)
    row_scale = np.maximum(np.linalg.norm(jcons0, axis=1), 1e-9) if ng + nh else np.ones(0)
    rs = jnp.asarray(row_scale)
    jax.block_until_ready((fns.f(jnp.asarray(u0), p), fns.cons(jnp.asarray(u0), p)))  # compile

    nonfinite = [0]  # evaluations where the model returned NaN or inf

    def fj(u: np.ndarray) -> np.ndarray:
        value = np.asarray(fns.f(jnp.asarray(u), p)) / f_scale
        nonfinite[0] += int(not np.all(np.isfinite(value)))
        return value

    def gf(u: np.ndarray) -> np.ndarray:
        return np.asarray(fns.grad_f(jnp.asarray(u), p)) / f_scale

    def gj(u: np.ndarray) -> np.ndarray:
        return np.asarray(fns.cons(jnp.asarray(u), p) / rs)

    def jg(u: np.ndarray) -> np.ndarray:
        return np.asarray(fns.jac_cons(jnp.asarray(u), p) / rs[:, None])

    F = _JaxCallback(
        "f",
        lambda u: np.atleast_1d(fj(u)),
        lambda u: gf(u).reshape(1, n),
        n,
        1,
    )
    U = casadi.MX.sym("u", n)
    nlp: dict[str, Any] = {"x": U, "f": F(U)}
    G = None
    if ng + nh:
        G = _JaxCallback(
            "g",
            gj,
            lambda u: jg(u).reshape(ng + nh, n),
            n,
            ng + nh,
        )
        nlp["g"] = G(U)
    opts: dict[str, Any] = {
        "ipopt.tol": tol,
        "ipopt.acceptable_tol": 1e3 * tol,
        "ipopt.max_iter": max_iter,
        "ipopt.hessian_approximation": "limited-memory",
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "show_eval_warnings": False,  # NaN evaluations are counted and reported instead
    }
    solver = casadi.nlpsol("wdopt_ipopt", "ipopt", nlp, opts)
    lbg = np.concatenate([np.full(ng, -np.inf), np.zeros(nh)])
    ubg = np.zeros(ng + nh)
    t0 = time.perf_counter()
    try:
        res = solver(x0=u0, lbx=np.zeros(n), ubx=np.ones(n), lbg=lbg, ubg=ubg)
        stats = solver.stats()
        ipopt_status = str(stats.get("return_status", "unknown"))
        u = np.asarray(res["x"]).reshape(-1)
        lam_g = np.asarray(res["lam_g"]).reshape(-1) if ng + nh else np.zeros(0)
        lam_x = np.asarray(res["lam_x"]).reshape(-1)
        iters = int(stats.get("iter_count", 0))
    except RuntimeError as exc:  # a callback raised or IPOPT aborted
        ipopt_status, u, lam_g, iters = (
            f"error: {exc}",
            np.full(n, np.nan),
            np.full(ng + nh, np.nan),
            0,
        )
    elapsed = time.perf_counter() - t0
    x = np.asarray(x_of(jnp.asarray(u)))
    # IPOPT's multipliers of the scaled rows -> d objective / d constraint of the problem.
    mult = lam_g * f_scale / row_scale if ng + nh else lam_g
    mu, lam = mult[:ng], mult[ng:]
    ok = ipopt_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    finite = bool(np.all(np.isfinite(x)))
    message = f"IPOPT: {ipopt_status}"
    if not ok and finite and ipopt_status in _STEP_FAILURES:
        # IPOPT can stop on a failed step right at the optimum (a kink of a sampled model, a
        # singular limited-memory Hessian): accept the point only if our own check of the KKT
        # conditions of the scaled problem passes.
        kkt = _kkt_residual(gf(u), jg(u) if ng + nh else np.zeros((0, n)), gj(u) if ng + nh
                            else np.zeros(0), lam_g, lam_x, ng)  # fmt: skip
        if kkt <= kkt_tol:
            ok = True
            message += f"; accepted: KKT conditions hold to {kkt:.1e} at the returned point"
        else:
            message += f"; KKT residual {kkt:.1e} > {kkt_tol:.0e}"
    status = (
        "converged"
        if ok and finite
        else (
            "nonfinite"
            if not finite
            else "infeasible"
            if "Infeasible" in ipopt_status
            else "inner_failed"
        )
    )
    if status != "converged" and nonfinite[0]:
        status = "nonfinite"
        message += f"; the model returned NaN or inf at {nonfinite[0]} evaluated points"
    xj = jnp.asarray(x)
    return Solution(
        x_si=x,
        objective=c.sign * float(c.f(xj, p)) if finite else float("nan"),
        g=np.asarray(c.g(xj, p)) if finite else np.full(ng, np.nan),
        h=np.asarray(c.h(xj, p)) if finite else np.full(nh, np.nan),
        mu=np.maximum(mu, 0.0),
        lam=lam,
        bound_multipliers=bound_multipliers(c, x, p, np.maximum(mu, 0.0), lam)
        if finite
        else np.full(n, np.nan),
        status=status,
        message=message,
        outer_iterations=iters,
        inner_steps=iters,
        history={},
        solver="ipopt",
        solve_time_s=elapsed,
        params={k: float(v) for k, v in p.items()},
    )
