"""Design problems: variables taken from a rig by path, an objective and constraints as JAX
functions of the rig, and problem parameters for sensitivities.

A variable path names a rig field in engineering units, e.g. ``camera.tilt_deg``,
``blade.radius_mm`` or ``gimbals.0.height_mm``; it resolves to the SI field (``tilt_rad``,
``radius_m``, ``height_m``) and the unit factor by the same suffix rules as rig files. Bounds and
results are in the path's units; the solvers work on the variables scaled to [0, 1] by their bounds.

Objective and constraint functions are pure JAX functions ``fn(rig, params) -> scalar or vector``
of the rig with the variables substituted (``eqx.tree_at``) and a dict of problem parameters (JAX
scalars: travel speed, plant spacing, latency, ...), so the same models the robot runs are what the
designer optimises and differentiates.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from wdopt._units import si_name
from wdopt.rigs import Rig

ModelFn = Callable[[Rig, Mapping[str, jax.Array]], jax.Array]
Sense = Literal["min", "max"]
Kind = Literal["<=", ">=", "=="]


class ProblemError(ValueError):
    """A design problem is ill-posed: unknown variable path, empty or infeasible bounds, ..."""


@dataclass(frozen=True)
class Variable:
    """A design variable: a rig field by path, with bounds in the path's units."""

    path: str
    lower: float
    upper: float


@dataclass(frozen=True)
class Constraint:
    """``fn(rig, params) <kind> bound`` elementwise; ``unit`` names fn's SI unit for reports."""

    name: str
    fn: ModelFn
    kind: Kind
    bound: float = 0.0
    unit: str = ""


@dataclass(frozen=True)
class Problem:
    """A design problem over one rig.

    Attributes:
        name, title: identifiers for CLI and reports.
        rig: the rig the variables start from (its values are the initial guess).
        variables: the design variables.
        objective: scalar JAX function of (rig, params); minimised or maximised (``sense``).
        constraints: inequality and equality constraints.
        params: problem parameters (SI floats); their sensitivities can be computed.
        objective_unit: SI unit of the objective, for reports.
        notes: what the objective and constraints mean, for reports.
    """

    name: str
    title: str
    rig: Rig
    variables: tuple[Variable, ...]
    objective: ModelFn
    sense: Sense = "min"
    constraints: tuple[Constraint, ...] = ()
    params: Mapping[str, float] = field(default_factory=dict)
    objective_unit: str = ""
    notes: str = ""


@dataclass(frozen=True)
class ResolvedVariable:
    """A variable resolved against the rig: getter path, SI factor, SI bounds."""

    variable: Variable
    where: Callable[[Rig], Any]
    factor: float  # SI per path unit
    lower_si: float
    upper_si: float
    si_name: str


def _suffix_factor(attr: str, fields: set[str]) -> tuple[str, float]:
    """Return (SI field name, factor SI per unit) for an attribute written with a unit suffix."""
    if attr in fields:
        return attr, 1.0
    si, factor = si_name(attr)
    if si not in fields:
        raise KeyError(attr)
    return si, factor


def resolve_variable(rig: Rig, var: Variable) -> ResolvedVariable:
    """Resolve a variable path against a rig.

    Raises:
        ProblemError: the path does not exist, names no number, or the bounds are empty.
    """
    parts = var.path.split(".")
    obj: Any = rig
    getters: list[Callable[[Any], Any]] = []
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(obj, tuple) and part.isdigit():
            k = int(part)
            if k >= len(obj):
                raise ProblemError(f"variable {var.path!r}: index {k} out of range ({len(obj)})")
            getters.append(operator.itemgetter(k))
            obj = obj[k]
            continue
        fields = {f for f in getattr(obj, "__dataclass_fields__", {})}
        try:
            name, factor = _suffix_factor(part, fields) if last else (part, 1.0)
        except KeyError:
            known = ", ".join(sorted(f for f in fields if not f.startswith("_")))
            raise ProblemError(
                f"variable {var.path!r}: no field {part!r}; known: {known}"
            ) from None
        if name not in fields:
            raise ProblemError(f"variable {var.path!r}: no section or field {part!r}")
        if obj.__dataclass_fields__[name].metadata.get("static", False):
            raise ProblemError(
                f"variable {var.path!r} is a discrete (static) field: enumerate "
                "its values instead of optimising it"
            )
        getters.append(operator.attrgetter(name))
        obj = getattr(obj, name)
        if obj is None:
            raise ProblemError(
                f"variable {var.path!r}: {'.'.join(parts[: i + 1])} is not set in the rig"
            )
    if isinstance(obj, bool) or not isinstance(obj, int | float | np.floating | jax.Array):
        raise ProblemError(f"variable {var.path!r} is not a number (got {type(obj).__name__})")
    if not (math.isfinite(var.lower) and math.isfinite(var.upper) and var.lower < var.upper):
        raise ProblemError(
            f"variable {var.path!r}: bounds must be finite with lower < upper, got "
            f"[{var.lower}, {var.upper}]"
        )

    def where(r: Rig) -> Any:
        o: Any = r
        for g in getters:
            o = g(o)
        return o

    return ResolvedVariable(var, where, factor, var.lower * factor, var.upper * factor, name)


def apply_variables(rig: Rig, resolved: tuple[ResolvedVariable, ...], x_si: jax.Array) -> Rig:
    """Return the rig with the variables set to x_si (SI), traceable."""
    for i, rv in enumerate(resolved):
        rig = eqx.tree_at(rv.where, rig, x_si[i])
    return rig


def initial_values_si(rig: Rig, resolved: tuple[ResolvedVariable, ...]) -> np.ndarray:
    """Return the rig's current values of the variables, clipped into the bounds (SI)."""
    x = np.array([float(np.asarray(rv.where(rig))) for rv in resolved])
    lo = np.array([rv.lower_si for rv in resolved])
    hi = np.array([rv.upper_si for rv in resolved])
    return np.clip(x, lo, hi)


@dataclass(frozen=True)
class Compiled:
    """A problem as functions of the SI variable vector x and the parameter dict p.

    ``f`` is the objective to minimise (sign applied), ``g`` the stacked inequalities written as
    g <= 0, ``h`` the stacked equalities h = 0. ``g_rows`` / ``h_rows`` map each stacked row to
    (constraint index, element index).
    """

    problem: Problem
    resolved: tuple[ResolvedVariable, ...]
    lower: np.ndarray
    upper: np.ndarray
    sign: float
    f: Callable[[jax.Array, Mapping[str, jax.Array]], jax.Array]
    g: Callable[[jax.Array, Mapping[str, jax.Array]], jax.Array]
    h: Callable[[jax.Array, Mapping[str, jax.Array]], jax.Array]
    g_rows: tuple[tuple[int, int], ...]
    h_rows: tuple[tuple[int, int], ...]

    def params(self, **overrides: float) -> dict[str, jax.Array]:
        """Return the parameter dict (SI) with overrides, as float arrays."""
        unknown = set(overrides) - set(self.problem.params)
        if unknown:
            raise ProblemError(
                f"{self.problem.name}: unknown parameter(s) {sorted(unknown)}; "
                f"known: {sorted(self.problem.params)}"
            )
        merged = {**self.problem.params, **overrides}
        return {k: jnp.asarray(v, dtype=float) for k, v in merged.items()}


def compile_problem(problem: Problem) -> Compiled:
    """Resolve the variables and stack the constraints (evaluated once at the start to size them).

    Raises:
        ProblemError: bad variable paths or bounds; a model that is not finite at the start.
    """
    if not problem.variables:
        raise ProblemError(f"{problem.name}: a problem needs at least one variable")
    paths = [v.path for v in problem.variables]
    if len(set(paths)) != len(paths):
        raise ProblemError(f"{problem.name}: a variable appears twice in {paths}")
    resolved = tuple(resolve_variable(problem.rig, v) for v in problem.variables)
    lower = np.array([rv.lower_si for rv in resolved])
    upper = np.array([rv.upper_si for rv in resolved])
    sign = 1.0 if problem.sense == "min" else -1.0
    rig0 = problem.rig

    def rig_at(x: jax.Array) -> Rig:
        return apply_variables(rig0, resolved, x)

    def f(x: jax.Array, p: Mapping[str, jax.Array]) -> jax.Array:
        return sign * jnp.reshape(problem.objective(rig_at(x), p), ())

    def rows(kind_set: tuple[str, ...]) -> list[tuple[int, Constraint]]:
        return [(i, c) for i, c in enumerate(problem.constraints) if c.kind in kind_set]

    ineq, eq = rows(("<=", ">=")), rows(("==",))
    for c in problem.constraints:
        if c.kind not in ("<=", ">=", "=="):
            raise ProblemError(f"{problem.name}: constraint {c.name!r} kind must be <=, >= or ==")

    def g(x: jax.Array, p: Mapping[str, jax.Array]) -> jax.Array:
        r = rig_at(x)
        parts = [
            jnp.ravel((c.fn(r, p) - c.bound) * (1.0 if c.kind == "<=" else -1.0)) for _, c in ineq
        ]
        return jnp.concatenate(parts) if parts else jnp.zeros(0)

    def h(x: jax.Array, p: Mapping[str, jax.Array]) -> jax.Array:
        r = rig_at(x)
        parts = [jnp.ravel(c.fn(r, p) - c.bound) for _, c in eq]
        return jnp.concatenate(parts) if parts else jnp.zeros(0)

    # Jitted once here: every eager use (reports, IPOPT callbacks, gradient checks) then runs
    # compiled code; eager op-by-op dispatch of a nested-Jacobian model takes seconds per call.
    f, g, h = jax.jit(f), jax.jit(g), jax.jit(h)
    x0 = jnp.asarray(initial_values_si(rig0, resolved))
    p0 = {k: jnp.asarray(v, dtype=float) for k, v in problem.params.items()}
    sizes: dict[int, int] = {}
    try:
        f0 = float(f(x0, p0))
        for i, c in enumerate(problem.constraints):
            value = np.asarray(jax.jit(lambda x, p, c=c: c.fn(rig_at(x), p))(x0, p0))
            sizes[i] = int(value.size)
            if not np.all(np.isfinite(value)):
                raise ProblemError(
                    f"{problem.name}: constraint {c.name!r} is not finite at the "
                    f"initial design ({value})"
                )
    except ProblemError:
        raise
    except Exception as exc:  # a model that cannot be evaluated at all is a problem error
        raise ProblemError(
            f"{problem.name}: the model failed at the initial design: {exc}"
        ) from exc
    if not math.isfinite(f0):
        raise ProblemError(f"{problem.name}: the objective is not finite at the initial design")
    g_rows = tuple((i, k) for i, _ in ineq for k in range(sizes[i]))
    h_rows = tuple((i, k) for i, _ in eq for k in range(sizes[i]))
    return Compiled(problem, resolved, lower, upper, sign, f, g, h, g_rows, h_rows)
