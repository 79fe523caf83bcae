"""Sensitivities of an optimum to the problem parameters, by implicit differentiation.

At a regular optimum the active constraints and the stationarity of the Lagrangian hold:

    grad_x L(x, mu_A, lambda; p) = 0 on the free variables,   g_A(x; p) = 0,   h(x; p) = 0,

with L = f + mu_A . g_A + lambda . h and the variables on a bound held there. Differentiating
this system in p gives a linear system in (dx/dp, dmu/dp, dlambda/dp) whose matrix is the KKT
matrix [[H, J^T], [J, 0]]; the optimal objective's derivative is the envelope theorem's
dL/dp. Both are checked against finite differences of re-solved problems in the tests.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from wdopt.design.problem import Compiled
from wdopt.design.solution import Solution


@dataclass(frozen=True)
class Sensitivity:
    """d optimum / d parameter (SI per SI) for each parameter, and d objective / d parameter."""

    dx_dp: dict[str, np.ndarray]
    dobjective_dp: dict[str, float]
    active_constraints: tuple[int, ...]  # rows of g held active
    bound_active: tuple[int, ...]  # variables held on a bound


def active_sets(c: Compiled, sol: Solution, *, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Return the active inequality rows and the variables on a bound at a solution."""
    g_scale = np.maximum(np.abs(sol.g), 1.0) if len(sol.g) else sol.g
    active = (
        np.flatnonzero((sol.g > -tol * g_scale) | (sol.mu > tol))
        if len(sol.g)
        else np.zeros(0, int)
    )
    u = (sol.x_si - c.lower) / (c.upper - c.lower)
    on_bound = np.flatnonzero((u <= tol) | (u >= 1.0 - tol))
    return active, on_bound


def _independent_rows(
    name: str, jac: np.ndarray, jp: np.ndarray, *, rtol: float = 1e-9
) -> list[int]:
    """Return a maximal set of active rows with linearly independent gradients in x.

    Several active rows can be one constraint in effect: a builder that writes a constraint per
    crop row (``latency_lead`` of ``camera_accuracy``) has identical rows when the rows see the
    same geometry. Their multipliers are then not unique, yet d optimum / d parameter is, and the
    rows kept give it (the Hessian of the Lagrangian still holds every active row's multiplier).
    A row dependent in x but not in (x, p) would leave the active set as p moves: not regular.

    Raises:
        ValueError: a row dependent in x moves independently with the parameters.
    """
    keep: list[int] = []
    scale = max(float(np.abs(jac).max(initial=0.0)), 1e-300)
    both = np.hstack([jac, jp])
    both_scale = max(float(np.abs(both).max(initial=0.0)), 1e-300)
    for i in range(jac.shape[0]):
        trial = [*keep, i]
        if np.linalg.matrix_rank(jac[trial], tol=rtol * scale) == len(trial):
            keep.append(i)
            continue
        if np.linalg.matrix_rank(both[trial], tol=rtol * both_scale) == len(trial):
            raise ValueError(
                f"{name}: active constraint rows are dependent in the variables but move apart "
                f"with the parameters at the optimum: the optimum is not regular"
            )
    return keep


def sensitivities(
    c: Compiled, sol: Solution, names: list[str] | None = None, *, tol: float = 1e-6
) -> Sensitivity:
    """Return the sensitivities of ``sol`` (a converged solution of ``c``) to its parameters.

    Active rows with linearly dependent gradients (one constraint written once per crop row,
    all rows alike) are reduced to an independent set first (:func:`_independent_rows`).

    Raises:
        ValueError: the solution did not converge, or the KKT matrix is singular (the optimum is
            not regular: degenerate active set), so the derivative is not defined.
    """
    if not sol.ok:
        raise ValueError(
            f"{c.problem.name}: sensitivities need a converged solution, got {sol.status}"
        )
    names = list(c.problem.params) if names is None else names
    p0 = c.params()
    pvec0 = jnp.asarray([p0[k] for k in names]) if names else jnp.zeros(0)

    def pdict(pv: jax.Array) -> Mapping[str, jax.Array]:
        d = dict(p0)
        for i, k in enumerate(names):
            d[k] = pv[i]
        return d

    act, on_bound = active_sets(c, sol, tol=tol)
    free = np.setdiff1d(np.arange(len(sol.x_si)), on_bound)
    x = jnp.asarray(sol.x_si)
    mu_a = jnp.asarray(sol.mu[act])
    lam = jnp.asarray(sol.lam)

    def lagrangian(xf: jax.Array, pv: jax.Array) -> jax.Array:
        xx = x.at[free].set(xf)
        p = pdict(pv)
        val = c.f(xx, p)
        if len(act):
            val = val + jnp.dot(mu_a, c.g(xx, p)[act])
        if len(lam):
            val = val + jnp.dot(lam, c.h(xx, p))
        return val

    def cons(xf: jax.Array, pv: jax.Array) -> jax.Array:
        xx = x.at[free].set(xf)
        p = pdict(pv)
        parts = [c.g(xx, p)[act]] if len(act) else []
        if len(lam):
            parts.append(c.h(xx, p))
        return jnp.concatenate(parts) if parts else jnp.zeros(0)

    xf0 = x[free]
    nf = len(free)
    hess = np.asarray(jax.hessian(lagrangian, argnums=0)(xf0, pvec0)).reshape(nf, nf)
    cross = np.asarray(jax.jacfwd(jax.grad(lagrangian, argnums=0), argnums=1)(xf0, pvec0))
    jac = np.asarray(jax.jacfwd(cons, argnums=0)(xf0, pvec0)).reshape(-1, nf)
    jp = np.asarray(jax.jacfwd(cons, argnums=1)(xf0, pvec0)).reshape(-1, len(names))
    keep = _independent_rows(c.problem.name, jac, jp)
    jac, jp = jac[keep], jp[keep]
    m = jac.shape[0]
    kkt = np.block([[hess, jac.T], [jac, np.zeros((m, m))]])
    rhs = -np.vstack([cross.reshape(nf, len(names)), jp])
    if kkt.size and np.linalg.cond(kkt) > 1e12:
        raise ValueError(
            f"{c.problem.name}: the KKT matrix is singular at the optimum (condition "
            f"{np.linalg.cond(kkt):.2g}): the optimum is not regular"
        )
    dsol = np.linalg.solve(kkt, rhs) if kkt.size else np.zeros((0, len(names)))
    dx = np.zeros((len(sol.x_si), len(names)))
    dx[free] = dsol[:nf]
    denv = np.asarray(jax.grad(lagrangian, argnums=1)(xf0, pvec0))
    sign = c.sign  # f is the minimised (sign-applied) objective
    return Sensitivity(
        dx_dp={k: dx[:, i] for i, k in enumerate(names)},
        dobjective_dp={k: float(sign * denv[i]) for i, k in enumerate(names)},
        active_constraints=tuple(int(i) for i in act),
        bound_active=tuple(int(i) for i in on_bound),
    )
