"""Zhang 2025 ``tine_design``: model cost, compile and solve times, optimum against the reference.

Before and after in the same run, all computing the same numbers: "vmapped" (``--vmapped``, slow)
is the soft minimum as first written, a vmap over band points of ``logsumexp(-safe_norm(tips -
q) / s)``; "block" the broadcast (Q, K) block differentiated by autodiff; "jvp" the block with
its written-out derivative (``wdopt.models._blade_smooth._soft_min_distance``), with the default
AL settings; "jvp+file" the same with the problem file's ``[tine_design.solver]`` settings. For
each form, at the rig's three tines and both symmetric phases: one objective evaluation, one
gradient, the
AL core's compile time, the median AL solve time over ``--reps`` solves and IPOPT's, and the
optimum's relative difference from the reference (the AL optimum computed before any change,
``REFERENCE`` below; the problem file's parameters and start grid).

    taskset -c 0 python benchmarks/bench_tine_design.py [--reps N] [--skip-before] [--vmapped]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import jax
import jax.numpy as jnp
import numpy as np

from wdopt import rigs
from wdopt.design import al
from wdopt.design.ipopt import solve_ipopt
from wdopt.design.optimise import start_point
from wdopt.design.problem import Compiled, compile_problem
from wdopt.design.problems import build_problem, load_problem_file, problem_file_for
from wdopt.models import _blade_smooth
from wdopt.models import _trochoid as tr

RIG = Path(__file__).resolve().parents[1] / "rigs" / "zhang2025_corn.toml"
# AL optimum (radius m, spin rad/s, swept fraction) of the converged candidates, computed with
# the code before the change (commit 6b62799); IPOPT agrees to 3e-10. Tine counts 2 and 4 are
# infeasible at 0.45 m/s (synchronous spin 54 and 27 rpm outside 30-40 rpm): no optimum.
REFERENCE = {
    (3, 0.0): (0.11567146234822079, 3.769911184274686, 0.24121780080546448),
    (3, 0.5): (0.10169869840728386, 3.7699111843837967, 0.25241587963658846),
}


def vmapped_soft_min(points: jax.Array, tips: jax.Array, softness: jax.Array) -> jax.Array:
    """The soft minimum as it was written first: a vmap over points of a logsumexp."""

    def one(q: jax.Array) -> jax.Array:
        return -softness * jax.nn.logsumexp(-tr.safe_norm(tips - q) / softness)

    return jax.vmap(one)(points)


def block_soft_min(points: jax.Array, tips: jax.Array, softness: jax.Array) -> jax.Array:
    """The broadcast (Q, K) block differentiated by autodiff (the form before the custom JVP)."""
    dx = points[:, None, 0] - tips[None, :, 0]
    dy = points[:, None, 1] - tips[None, :, 1]
    d = tr.safe_sqrt(dx * dx + dy * dy)
    nearest = jax.lax.stop_gradient(jnp.min(d, axis=1))
    total = jnp.sum(jnp.exp((nearest[:, None] - d) / softness), axis=1)
    return nearest - softness * jnp.log(total)


def median_s(fn: Callable[[], Any], reps: int) -> float:
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def compiled() -> tuple[Compiled, Any]:
    spec = load_problem_file(problem_file_for(RIG))["tine_design"]
    problem = build_problem(rigs.load(RIG), spec, choice={"blade.tine_count": 3})
    return compile_problem(problem), spec


def run(label: str, reps: int, *, file_settings: bool = False) -> None:
    c, spec = compiled()
    settings = spec.solver if file_settings else al.ALSettings()
    for phase in (0.5, 0.0):
        one_phase(label, c, spec, phase, reps, settings)


def one_phase(
    label: str, c: Compiled, spec: Any, phase: float, reps: int, settings: al.ALSettings
) -> None:
    p = {"phase_pitch_fraction": phase}
    x0 = start_point(c, spec, p)
    pj, xj = c.params(**p), jnp.asarray(x0)
    f = jax.jit(lambda x, q: c.f(x, q))
    grad = jax.jit(jax.value_and_grad(lambda x, q: c.f(x, q)))
    jax.block_until_ready(f(xj, pj))
    jax.block_until_ready(grad(xj, pj))
    t_f = median_s(lambda: jax.block_until_ready(f(xj, pj)), 5)
    t_g = median_s(lambda: jax.block_until_ready(grad(xj, pj)), 5)
    first = al.solve(c, x0_si=x0, params=p, settings=settings)
    t_al = median_s(lambda: al.solve(c, x0_si=x0, params=p, settings=settings), reps)
    ip = solve_ipopt(c, x0_si=x0, params=p)
    t_ip = median_s(lambda: solve_ipopt(c, x0_si=x0, params=p), reps)
    ref = np.asarray(REFERENCE[(3, phase)])
    rel = float(np.max(np.abs(np.array([*first.x_si, first.objective]) - ref) / np.abs(ref)))
    rel_ip = float(np.max(np.abs(np.array([*ip.x_si, ip.objective]) - ref) / np.abs(ref)))
    print(
        f"{label:<9} {phase:5.1f} {1e3 * t_f:8.1f} {1e3 * t_g:9.1f} {first.compile_time_s:9.2f} "
        f"{t_al:8.2f} {t_ip:8.2f} {first.outer_iterations:3d}/{first.inner_steps:<4d} "
        f"{rel:9.1e} {rel_ip:9.1e}  {first.status}",
        flush=True,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=3, help="solves per median (each takes seconds)")
    ap.add_argument("--skip-before", action="store_true", help="only the current model")
    ap.add_argument("--vmapped", action="store_true", help="also the first, vmapped form (slow)")
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    print(
        f"{'model':<9} {'phase':>5} {'f ms':>8} {'grad ms':>9} {'compile s':>9} "
        f"{'AL s':>8} {'IPOPT s':>8} {'AL it':>8} {'AL rel':>9} {'IPOPT rel':>9}"
    )
    after = _blade_smooth._soft_min_distance
    before = [("block", block_soft_min)] + ([("vmapped", vmapped_soft_min)] if args.vmapped else [])
    for label, form in [] if args.skip_before else before:
        _blade_smooth._soft_min_distance = form  # type: ignore[assignment]
        try:
            run(label, args.reps)
        finally:
            _blade_smooth._soft_min_distance = after  # type: ignore[assignment]
    run("jvp", args.reps)
    run("jvp+file", args.reps, file_settings=True)


if __name__ == "__main__":
    main()
