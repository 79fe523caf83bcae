"""Solve a rig's design problem: discrete choices enumerated around the continuous solve.

For every combination of the problem's discrete candidates (``[name.discrete]`` in the problem
file: rig fields such as ``blade.tine_count``, or builder parameters such as ``segment_size``) the
continuous problem is built, compiled and solved; the best converged candidate is the optimum.
A choice that only changes a parameter reuses the compiled solve; a choice of a static rig field
compiles anew. If no candidate converges the result is the best attempt, with its status (for
example ``infeasible``) and every candidate's outcome, never a silently wrong optimum.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np

from wdopt._units import si_name
from wdopt.design import al
from wdopt.design.ipopt import solve_ipopt
from wdopt.design.problem import Compiled, compile_problem, initial_values_si
from wdopt.design.problems import ProblemSpec, build_problem
from wdopt.design.solution import Solution
from wdopt.rigs import Rig

Solver = Literal["al", "ipopt"]
SOLVERS: tuple[str, ...] = ("al", "ipopt")


@dataclass
class Outcome:
    """The optimum of a design problem and how every discrete candidate fared."""

    spec: ProblemSpec
    compiled: Compiled
    solution: Solution
    choice: dict[str, float]
    candidates: list[dict[str, Any]] = field(default_factory=list)


def _choices(spec: ProblemSpec) -> list[dict[str, float]]:
    names = list(spec.discrete)
    combos = itertools.product(*(spec.discrete[n] for n in names))
    return [dict(zip(names, combo, strict=True)) for combo in combos] or [{}]


def start_point(c: Compiled, spec: ProblemSpec, params: Mapping[str, float]) -> np.ndarray:
    """Return the start of the solve: the rig's design, or the best point of the start grid.

    The grid is the product of the ``[name.starts]`` values (other variables at the rig's
    values), evaluated in one vmapped call. The best point is the one with the smallest
    inequality violation (0 = feasible), then the best objective; equalities are left to the
    solver. A grid that is not finite anywhere falls back to the rig's design.
    """
    x0 = initial_values_si(c.problem.rig, c.resolved)
    if not spec.starts:
        return x0
    xs = start_grid(c, spec)
    p = c.params(**params)
    f = np.asarray(jax.jit(jax.vmap(lambda x: c.f(x, p)))(jnp.asarray(xs)))
    g = np.asarray(jax.jit(jax.vmap(lambda x: c.g(x, p)))(jnp.asarray(xs)))
    return best_start(xs, f, g, x0)


def start_grid(c: Compiled, spec: ProblemSpec) -> np.ndarray:
    """The start grid (G, n) SI: the product of the ``[name.starts]`` values, other variables
    at the rig's values (the rig's design alone without a grid)."""
    x0 = initial_values_si(c.problem.rig, c.resolved)
    index = {rv.variable.path: i for i, rv in enumerate(c.resolved)}
    names = list(spec.starts)
    combos = np.array(list(itertools.product(*(spec.starts[n] for n in names))), float)
    xs = np.repeat(x0[None, :], max(len(combos), 1), axis=0)
    for j, n in enumerate(names):
        xs[:, index[n]] = combos[:, j] * c.resolved[index[n]].factor
    return xs


def best_start(xs: np.ndarray, f: np.ndarray, g: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """The grid point with the smallest inequality violation, then the best objective, from its
    objective f (G,) and stacked inequalities g (G, m); ``fallback`` where none is finite."""
    viol = np.max(np.maximum(g, 0.0), axis=1) if g.shape[1] else np.zeros(len(xs))
    ok = np.isfinite(f) & np.isfinite(viol)
    if not np.any(ok):
        return fallback
    return xs[min(np.flatnonzero(ok), key=lambda i: (viol[i], f[i]))]


def _solve(c: Compiled, spec: ProblemSpec, solver: Solver, params: Mapping[str, float]) -> Solution:
    x0 = start_point(c, spec, params)
    if solver == "al":
        return al.solve(c, x0_si=x0, params=params, settings=spec.solver)
    return solve_ipopt(c, x0_si=x0, params=params)


def optimise(
    rig: Rig,
    spec: ProblemSpec,
    *,
    solver: Solver = "al",
    params: Mapping[str, float] | None = None,
    choice: Mapping[str, float] | None = None,
) -> Outcome:
    """Solve a design problem over its discrete candidates (or one fixed ``choice``).

    Args:
        rig: the rig the problem's variables start from.
        spec: the problem as read from the rig's problem file.
        solver: ``"al"`` (augmented Lagrangian on optimistix) or ``"ipopt"`` (CasADi).
        params: parameter overrides, SI names (``forward_speed_m_per_s``).
        choice: fix the discrete choices instead of enumerating them.

    Raises:
        ProblemError: the problem cannot be built (bad paths, bounds, parameters, model NaN at
            the start). Solver failures are reported in the outcome's status, not raised.
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    compiled: dict[tuple[tuple[str, float], ...], Compiled] = {}
    best: Outcome | None = None
    candidates: list[dict[str, Any]] = []
    pnames = _params(spec, rig)
    for ch in [dict(choice)] if choice is not None else _choices(spec):
        rig_part = tuple(sorted((k, v) for k, v in ch.items() if si_name(k)[0] not in pnames))
        param_part = {}
        for k, v in ch.items():
            si, factor = si_name(k)
            if si in pnames:
                param_part[si] = float(v) * factor
        if rig_part not in compiled:
            problem = build_problem(rig, spec, params=params, choice=dict(rig_part))
            compiled[rig_part] = compile_problem(problem)
        c = compiled[rig_part]
        sol = _solve(c, spec, solver, {**(params or {}), **param_part})
        candidates.append(
            {
                "choice": ch,
                "status": sol.status,
                "objective": sol.objective,
                "solve_time_s": sol.solve_time_s,
            }
        )
        here = Outcome(spec, c, sol, ch)
        if best is None or _better(here, best):
            best = here
    assert best is not None
    best.candidates = candidates
    return best


def _params(spec: ProblemSpec, rig: Rig) -> set[str]:
    from wdopt.design.problems import BUILDERS

    return set(BUILDERS[spec.builder].defaults(rig, spec.options))


def _better(a: Outcome, b: Outcome) -> bool:
    """Converged beats not converged; then the better objective in the problem's sense."""
    if a.solution.ok != b.solution.ok:
        return a.solution.ok
    sign = a.compiled.sign
    return sign * a.solution.objective < sign * b.solution.objective
