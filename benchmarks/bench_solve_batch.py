"""Batched design solves against a loop of single solves, per-solve ms, ratios in the same run.

For each cheap seed problem (the requirement swept over a range, so members need different
iteration counts and some may be infeasible), B solves four ways, each repeated ``--reps`` times
(median):

* ``loop``: a Python loop of ``al.solve`` (what a script would write; includes building each
  Solution: multipliers of the bounds, g and h at the optimum, eagerly);
* ``core``: a Python loop of the compiled single solve alone (``al.solve``'s ``solve_time_s``
  path: the fair floor of one-by-one solving);
* ``vmap``: the former ``solve_batch``, ``jax.vmap`` of the solve (every member in lock-step
  with the slowest);
* ``batch``: ``al.solve_batch`` now (a compiled loop of single solves over a padded chunk).

It also checks that ``batch`` equals the single solves (max relative difference of x, statuses
equal) and counts compiles over chunks of varying size.

    taskset -c 0 python benchmarks/bench_solve_batch.py [--batch B] [--reps N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_design import compiled

from wdopt.design import al
from wdopt.design.problem import initial_values_si

CASES = (
    ("li2015_intrarow", "camera_tilt", "plant_spacing_max_m", (0.30, 0.60)),
    ("li2015_intrarow", "camera_pose", "plant_spacing_max_m", (0.30, 0.60)),
    # 0.40-0.48 mm is below the finest resolution any height gives (0.483 mm): infeasible members.
    ("xiong2017_laser", "gimbal_height", "resolution_max_m", (0.40e-3, 0.80e-3)),
)


def median_s(fn, reps: int) -> float:
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def case(problem: str, c: al.Compiled, name: str, values: np.ndarray, reps: int) -> None:
    """Time and compare the four ways for one problem and print a row."""
    b = len(values)
    settings = al.ALSettings()
    x0 = jnp.asarray(initial_values_si(c.problem.rig, c.resolved), float)
    core = jax.jit(al.make_core(c, settings))
    ps = [c.params(**{name: float(v)}) for v in values]
    vm = jax.jit(jax.vmap(al.make_core(c, settings), in_axes=(None, 0)))
    pv = {k: jnp.asarray(np.full(b, float(v)), float) for k, v in c.params().items()}
    pv[name] = jnp.asarray(values)
    # Warm every path (compiles).
    singles = [al.solve(c, params={name: float(v)}) for v in values]
    jax.block_until_ready(core(x0, ps[0]))
    jax.block_until_ready(vm(x0, pv))
    out = al.solve_batch(c, {name: values})

    t_loop = median_s(lambda: [al.solve(c, params={name: float(v)}) for v in values], reps)
    t_core = median_s(lambda: [jax.block_until_ready(core(x0, p)) for p in ps], reps)
    t_vmap = median_s(lambda: jax.block_until_ready(vm(x0, pv)), reps)
    t_batch = median_s(lambda: al.solve_batch(c, {name: values}), reps)

    xs = np.stack([s.x_si for s in singles])
    rel = float(np.max(np.abs(out["x"] - xs) / np.maximum(np.abs(xs), 1e-300)))
    same = all(al.STATUS[int(k)] == s.status for k, s in zip(out["status"], singles, strict=True))
    conv = int(np.sum(out["status"] == 0))
    ms = [1e3 * t / b for t in (t_loop, t_core, t_vmap, t_batch)]
    print(
        f"{problem:<16} {ms[0]:7.2f} {ms[1]:7.2f} {ms[2]:7.2f} {ms[3]:7.2f} "
        f"{ms[3] / ms[0]:7.2f} {ms[3] / ms[1]:7.2f} {ms[3] / ms[2]:7.2f} {rel:10.1e} "
        f"{conv:>3}/{b} conv {'same' if same else 'DIFF'}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--reps", type=int, default=7)
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    print(f"B = {args.batch}, median of {args.reps} runs, per-solve ms")
    head = ("problem", "loop", "core", "vmap", "batch", "b/loop", "b/core", "b/vmap")
    print(f"{head[0]:<16} " + " ".join(f"{h:>7}" for h in head[1:]) + "  max rel dx  status")
    for rig_name, problem, name, (lo, hi) in CASES:
        c = compiled(rig_name, problem, {})
        case(problem, c, name, np.linspace(lo, hi, args.batch), args.reps)

    # Compiles over chunks of varying size: one program per (problem, settings, chunk).
    c = compiled("xiong2017_laser", "gimbal_height", {})
    before = len(al._CORES)
    sizes = (1, 7, 64, 300, 3)
    for n in sizes:
        al.solve_batch(c, {"resolution_max_m": np.linspace(0.5e-3, 0.7e-3, n)}, chunk=128)
    print(f"\nchunks of {sizes} members (chunk=128): {len(al._CORES) - before} compile(s)")


if __name__ == "__main__":
    main()
