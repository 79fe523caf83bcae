"""Design-solve speed: compile time, one solve after compilation, and 1,000-solve batches.

For each seed problem (rigs/*.problems.toml, discrete choice fixed at the optimum's): the first
call's compile time, then the median of repeated AL solves (the target is <= 50 ms) and of IPOPT
solves (jitted JAX callbacks). Then 1,000 solves with different requirements, as one batched call
(``al.solve_batch``) and as a loop of compiled single solves, per-solve time both ways:

* Li camera tilt over the largest plant spacing 0.30-0.60 m (the plants-in-view requirement);
* Xiong gimbal height over the required resolution 0.50-0.80 mm.

    taskset -c 0 python benchmarks/bench_design.py [--reps N] [--batch B]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import jax
import numpy as np

from wdopt import rigs
from wdopt.design import al
from wdopt.design.ipopt import solve_ipopt
from wdopt.design.problem import compile_problem
from wdopt.design.problems import build_problem, load_problem_file, problem_file_for

ROOT = Path(__file__).resolve().parents[1] / "rigs"
CASES = (
    ("li2015_intrarow", "camera_tilt", {}),
    ("li2015_intrarow", "camera_pose", {}),
    ("xiong2017_laser", "gimbal_height", {}),
    ("zhang2025_corn", "tine_design", {"blade.tine_count": 3, "phase_pitch_fraction": 0.5}),
)


def compiled(rig_name: str, problem: str, choice: dict[str, float]) -> al.Compiled:
    path = ROOT / f"{rig_name}.toml"
    spec = load_problem_file(problem_file_for(path))[problem]
    return compile_problem(build_problem(rigs.load(path), spec, choice=choice))


def median_ms(fn, reps: int) -> float:
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=21)
    ap.add_argument("--batch", type=int, default=1000)
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)  # the solvers' tolerances are float64 ones

    print(f"{'problem':<32} {'compile s':>9} {'AL ms':>8} {'IPOPT ms':>9} {'AL iters':>9}")
    for rig_name, problem, choice in CASES:
        c = compiled(rig_name, problem, choice)
        t0 = time.perf_counter()
        first = al.solve(c)
        wall_first = time.perf_counter() - t0
        reps = max(3, args.reps // 5) if rig_name.startswith("zhang") else args.reps
        t_al = median_ms(lambda c=c: al.solve(c), reps)
        solve_ipopt(c)
        t_ip = median_ms(lambda c=c: solve_ipopt(c), reps)
        print(
            f"{rig_name + '/' + problem:<32} {wall_first - first.solve_time_s:9.2f} "
            f"{t_al:8.2f} {t_ip:9.2f} {first.outer_iterations:4d}/{first.inner_steps:<4d}"
        )

    batches = (
        ("li2015_intrarow", "camera_tilt", "plant_spacing_max_m", (0.30, 0.60)),
        ("xiong2017_laser", "gimbal_height", "resolution_max_m", (0.50e-3, 0.80e-3)),
    )
    print(f"\n{args.batch} solves over a requirement: per-solve ms (solve_batch vs loop)")
    for rig_name, problem, name, (lo, hi) in batches:
        c = compiled(rig_name, problem, {})
        values = np.linspace(lo, hi, args.batch)
        t0 = time.perf_counter()
        al.solve_batch(c, {name: values})  # compiles the chunk program (once, any batch size)
        compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = al.solve_batch(c, {name: values})
        batch_s = time.perf_counter() - t0
        al.solve(c, params={name: float(values[0])})
        t0 = time.perf_counter()
        loop = [al.solve(c, params={name: float(v)}) for v in values]
        loop_s = time.perf_counter() - t0
        agree = max(
            float(np.max(np.abs(out["x"][i] - s.x_si) / np.abs(s.x_si))) for i, s in enumerate(loop)
        )
        print(
            f"{rig_name + '/' + problem:<32} over {name}: "
            f"batch {1e3 * batch_s / args.batch:.3f} ms "
            f"(first call {compile_s:.1f} s), loop {1e3 * loop_s / args.batch:.3f} ms; "
            f"converged {int(np.sum(out['status'] == 0))}/{args.batch}; max rel diff {agree:.1e}"
        )


if __name__ == "__main__":
    main()
