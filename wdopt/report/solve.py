"""What a designer reads after a solve: optimum in engineering units, constraints with margins and
multipliers, variables at bounds, iterations, time, a gradient check; and two plots.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from wdopt.design import Compiled, Outcome, Solution


def jsonable(data: Any) -> Any:
    """Return data with NaN and inf floats replaced by None (JSON has no NaN)."""
    if isinstance(data, dict):
        return {k: jsonable(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [jsonable(v) for v in data]
    if isinstance(data, float | np.floating):
        return float(data) if np.isfinite(data) else None
    if isinstance(data, np.integer):
        return int(data)
    return data


def _to_unit(c: Compiled, x_si: np.ndarray) -> dict[str, float]:
    return {rv.variable.path: float(x / rv.factor) for rv, x in zip(c.resolved, x_si, strict=True)}


def gradient_check(c: Compiled, x_si: np.ndarray, params: dict[str, Any]) -> dict[str, float]:
    """Compare JAX derivatives of objective and constraints with central differences at x.

    Steps are 1e-6 of each variable's range; the error is relative to the derivative's scale.
    """
    x = jnp.asarray(x_si)
    step = 1e-6 * (c.upper - c.lower)

    def fd(fn: Any) -> np.ndarray:
        cols = []
        for i in range(len(x_si)):
            e = np.zeros_like(x_si)
            e[i] = step[i]
            cols.append((np.asarray(fn(x + e)) - np.asarray(fn(x - e))) / (2 * step[i]))
        return np.stack(cols, axis=-1)

    out = {}
    checks = (
        ("objective", lambda xx: c.f(xx, params)),
        ("constraints", lambda xx: jnp.concatenate([c.g(xx, params), c.h(xx, params)])),
    )
    for name, fn in checks:
        exact = np.asarray(jax.jacfwd(fn)(x))
        approx = fd(fn)
        if exact.size == 0:
            continue
        scale = np.maximum(np.abs(exact), np.abs(approx)).max() + 1e-300
        out[f"{name}_max_rel_error"] = float(np.abs(exact - approx).max() / scale)
    return out


def report(c: Compiled, sol: Solution) -> dict[str, Any]:
    """Return the solve report as JSON-ready data (variables in their paths' units)."""
    p = c.params(**sol.params)
    finite = bool(np.all(np.isfinite(sol.x_si)))
    x = jnp.asarray(sol.x_si)
    rig = None
    if finite:
        from wdopt.design import apply_variables

        rig = apply_variables(c.problem.rig, c.resolved, x)
    constraints: dict[str, Any] = {}
    gi = hi = 0
    for con in c.problem.constraints:
        value = (
            np.ravel(np.asarray(jax.jit(con.fn)(rig, p))) if rig is not None else np.array([np.nan])
        )
        if con.kind == "==":
            n = value.size
            mult = sol.lam[hi : hi + n]
            hi += n
            margin = -np.abs(value - con.bound)
        else:
            n = value.size
            mult = sol.mu[gi : gi + n]
            gi += n
            margin = (con.bound - value) if con.kind == "<=" else (value - con.bound)
        k = int(np.argmin(margin))
        constraints[con.name] = {
            "kind": con.kind,
            "bound": con.bound,
            "unit": con.unit,
            "value": float(value[k]),
            "margin": float(margin[k]),
            "multiplier": float(np.sum(mult)) if len(mult) else 0.0,
            "active": bool(abs(margin[k]) <= 1e-6 * max(1.0, abs(con.bound))),
        }
    u = (sol.x_si - c.lower) / (c.upper - c.lower)
    at_bounds = {
        rv.variable.path: ("lower" if ui <= 1e-6 else "upper")
        for rv, ui in zip(c.resolved, u, strict=True)
        if ui <= 1e-6 or ui >= 1 - 1e-6
    }
    out: dict[str, Any] = {
        "problem": c.problem.name,
        "title": c.problem.title,
        "rig": c.problem.rig.name,
        "solver": sol.solver,
        "status": sol.status,
        "message": sol.message,
        "optimum": _to_unit(c, sol.x_si),
        "objective": sol.objective,
        "objective_unit": c.problem.objective_unit,
        "sense": c.problem.sense,
        "constraints": constraints,
        "at_bounds": at_bounds,
        "bound_multipliers": {
            rv.variable.path: float(b)
            for rv, b in zip(c.resolved, sol.bound_multipliers, strict=True)
        },
        "iterations": {"outer": sol.outer_iterations, "inner": sol.inner_steps},
        "solve_time_s": sol.solve_time_s,
        "compile_time_s": sol.compile_time_s,
        "params": sol.params,
    }
    if finite:
        out["gradient_check"] = gradient_check(c, sol.x_si, p)
    return out


def outcome_report(outcome: Outcome) -> dict[str, Any]:
    """Return the report of an optimisation outcome: :func:`report` with its discrete choice and
    every candidate's outcome."""
    r = report(outcome.compiled, outcome.solution)
    r["discrete"] = outcome.choice
    r["candidates"] = outcome.candidates
    r["rig_file"] = outcome.compiled.problem.rig.source
    return r


def write_outcome(outcome: Outcome, folder: Path) -> list[Path]:
    """Write the report (JSON and text) and the plots of an outcome; return the paths."""
    import json

    folder.mkdir(parents=True, exist_ok=True)
    r = outcome_report(outcome)
    name = f"{outcome.compiled.problem.rig.name}_{outcome.spec.name}"
    paths = [folder / f"{name}.json", folder / f"{name}.txt"]
    paths[0].write_text(json.dumps(jsonable(r), indent=2, allow_nan=False) + "\n")
    paths[1].write_text(format_report(r) + "\n")
    return paths + plots(outcome.compiled, outcome.solution, folder)


def format_report(r: dict[str, Any]) -> str:
    """Render a solve report as text."""
    lines = [
        f"== {r['rig']} / {r['problem']}: {r['title']}",
        f"solver {r['solver']}: {r['status']}" + (f" ({r['message']})" if r["message"] else ""),
        f"objective ({r['sense']}) {r['objective']:.6g} {r['objective_unit']}",
    ]
    for path, v in r["optimum"].items():
        flag = f"  [at {r['at_bounds'][path]} bound]" if path in r["at_bounds"] else ""
        lines.append(f"  {path:<28} {v:.6g}{flag}")
    for name, cinfo in r["constraints"].items():
        lines.append(
            f"  constraint {name:<24} {cinfo['value']:.5g} {cinfo['kind']} {cinfo['bound']:.5g} "
            f"{cinfo['unit']}  margin {cinfo['margin']:.3g}  multiplier {cinfo['multiplier']:.3g}"
            + ("  (active)" if cinfo["active"] else "")
        )
    it = r["iterations"]
    lines.append(
        f"  iterations {it['outer']} outer / {it['inner']} inner, solve "
        f"{1e3 * r['solve_time_s']:.2f} ms (compile {r['compile_time_s']:.2f} s)"
    )
    if "gradient_check" in r:
        lines.append(
            "  gradient check: " + ", ".join(f"{k} {v:.1e}" for k, v in r["gradient_check"].items())
        )
    return "\n".join(lines)


def plots(c: Compiled, sol: Solution, folder: Path, *, points: int = 41) -> list[Path]:
    """Write history.png (objective and violation per outer iteration) and scan.png (objective and
    constraints along each variable through the optimum); return the paths."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    name = f"{c.problem.rig.name}_{c.problem.name}"
    if sol.history:
        fig = Figure(figsize=(8, 3.5), layout="constrained")
        a1, a2 = fig.subplots(1, 2)
        a1.plot(sol.history["f"], "o-")
        a1.set(xlabel="outer iteration", ylabel=f"objective ({c.problem.objective_unit})")
        a2.semilogy(np.maximum(sol.history["viol"], 1e-16), "o-")
        a2.set(xlabel="outer iteration", ylabel="scaled violation")
        fig.suptitle(f"{name}: {sol.solver} history")
        written.append(folder / f"{name}_history.png")
        fig.savefig(written[-1], dpi=100)
    if np.all(np.isfinite(sol.x_si)):
        p = c.params(**sol.params)
        n = len(c.resolved)
        fig = Figure(figsize=(max(7.0, 4.5 * n), 3.8), layout="constrained")
        axes = np.atleast_1d(fig.subplots(1, n))
        f_batch = jax.jit(jax.vmap(lambda xx: c.sign * c.f(xx, p)))
        g_batch = jax.jit(jax.vmap(lambda xx: c.g(xx, p)))
        h_batch = jax.jit(jax.vmap(lambda xx: c.h(xx, p)))
        rows = [(r, "-") for r in c.g_rows] + [(r, "--") for r in c.h_rows]
        for i, (ax, rv) in enumerate(zip(axes, c.resolved, strict=True)):
            grid = np.linspace(c.lower[i], c.upper[i], points)
            xs = np.repeat(sol.x_si[None, :], points, axis=0)
            xs[:, i] = grid
            ax.plot(grid / rv.factor, np.asarray(f_batch(jnp.asarray(xs))), "k-", label="objective")
            ax.axvline(sol.x_si[i] / rv.factor, color="tab:red", ls="--", label="optimum")
            ax.set(xlabel=rv.variable.path, ylabel="objective")
            if rows:
                tw = ax.twinx()
                values = np.concatenate(
                    [np.asarray(g_batch(jnp.asarray(xs))), np.asarray(h_batch(jnp.asarray(xs)))],
                    axis=1,
                )
                for j, ((ci, k), style) in enumerate(rows):
                    kind = "= 0" if style == "--" else "<= 0"
                    tw.plot(
                        grid / rv.factor,
                        values[:, j],
                        style,
                        lw=0.8,
                        alpha=0.8,
                        label=f"{c.problem.constraints[ci].name}[{k}] {kind}",
                    )
                tw.axhline(0.0, color="grey", lw=0.5)
                tw.set_ylabel("constraint g <= 0, h = 0 (SI)")
                if i == 0:
                    tw.legend(fontsize=6, loc="upper right")
            if i == 0:
                ax.legend(fontsize=7, loc="upper left")
        fig.suptitle(f"{name}: objective and constraints through the optimum")
        written.append(folder / f"{name}_scan.png")
        fig.savefig(written[-1], dpi=100)
    return written
