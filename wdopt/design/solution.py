"""The result of a design solve, whichever solver produced it, and the bounds' multipliers."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from wdopt.design.problem import Compiled

STATUS = ("converged", "max_iterations", "inner_failed", "nonfinite", "infeasible")


@dataclass
class Solution:
    """Result of one solve, SI units (reports convert to the variables' units).

    Attributes:
        x_si: optimum (n,).
        objective: objective value (the problem's sense, not negated).
        g, h: inequality (as g <= 0) and equality residuals at the optimum.
        mu, lam: their multipliers in the problem's units (d objective / d constraint).
        bound_multipliers: (n,) multipliers of active bounds (0 where inactive).
        status: one of STATUS; message: details (e.g. optimistix's).
        outer_iterations, inner_steps: iteration counts.
        history: per outer iteration objective, violation, rho, inner steps.
        solve_time_s: wall time of the compiled solve call; compile_time_s: time to lower and
            compile it (NaN when a compiled solve was reused).
    """

    x_si: np.ndarray
    objective: float
    g: np.ndarray
    h: np.ndarray
    mu: np.ndarray
    lam: np.ndarray
    bound_multipliers: np.ndarray
    status: str
    message: str
    outer_iterations: int
    inner_steps: int
    history: dict[str, np.ndarray]
    solver: str = "al"
    solve_time_s: float = float("nan")
    compile_time_s: float = float("nan")
    params: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "converged"


def bound_multipliers(
    c: Compiled,
    x: np.ndarray,
    p: Mapping[str, jax.Array],
    mu: np.ndarray,
    lam: np.ndarray,
    *,
    tol: float = 1e-7,
) -> np.ndarray:
    """Return the multipliers of the active bounds: minus the Lagrangian gradient there (SI)."""

    def lagr(xx: jax.Array) -> jax.Array:
        val = c.f(xx, p)
        if len(mu):
            val = val + jnp.dot(jnp.asarray(mu), c.g(xx, p))
        if len(lam):
            val = val + jnp.dot(jnp.asarray(lam), c.h(xx, p))
        return val

    grad = np.asarray(jax.grad(lagr)(jnp.asarray(x)))
    u = (x - c.lower) / (c.upper - c.lower)
    at_lower, at_upper = u <= tol, u >= 1.0 - tol
    # At a lower bound the gradient points inwards (>= 0): multiplier = grad; at an upper, -grad.
    return np.where(at_lower, grad, np.where(at_upper, -grad, 0.0))
