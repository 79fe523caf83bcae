"""Open-path quality and speed of wdopt.plan.local_search against LKH-3 (elkai), on one CPU core.

Instances: n targets uniform over the Xiong 2017 coverage area, 200 mm (x) by 300 mm (y), centred
under a gimbal at h = 0.32 m; servo angles alpha = atan2(y, h), theta = atan2(x, sqrt(h^2 + y^2));
move cost = max(|d alpha|, |d theta|) (Chebyshev), free start and end. Start order: the paper's
segmentation (sort by y, blocks of k targets, each block sorted by x in alternating direction; the
best k). The reference is the best of LKH-3 runs (elkai, on the cycle through a zero-cost dummy
node, costs scaled to integers): a timed call with ``runs=10`` and an untimed one with ``runs=50``.

The process pins itself to one core and asks XLA for one thread before importing jax (override
with --all-cores). Our times are medians over all timed calls after compilation (and the fastest
call, a figure other load on the machine cannot inflate), float32 costs. Gaps are to the reference;
the search starts from the segmentation order and uses the default options unless stated.

    python benchmarks/bench_best_tour.py [--quick] [--all-cores]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

H_M = 0.32


def servo_cost_matrix(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (targets (n, 2) metres, cost (n, n) rad)."""
    xy = np.stack([rng.uniform(-0.1, 0.1, n), rng.uniform(-0.15, 0.15, n)], axis=1)
    x, y = xy[:, 0], xy[:, 1]
    angles = np.stack([np.arctan2(y, H_M), np.arctan2(x, np.hypot(H_M, y))], axis=1)
    return xy, np.max(np.abs(angles[:, None] - angles[None]), axis=2)


def open_path_cost(cost: np.ndarray, order: np.ndarray) -> float:
    return float(cost[order[:-1], order[1:]].sum())


def segmentation_order(xy: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """Return the best segmentation order over every block size k (Xiong 2017 sec. 3.1.2)."""
    n = len(xy)
    by_y = np.argsort(xy[:, 1], kind="stable")
    best, best_cost = by_y, np.inf
    for k in range(1, n + 1):
        blocks = []
        for b, i in enumerate(range(0, n, k)):
            block = by_y[i : i + k]
            block = block[np.argsort(xy[block, 0], kind="stable")]
            blocks.append(block[::-1] if b % 2 else block)
        order = np.concatenate(blocks)
        c = open_path_cost(cost, order)
        if c < best_cost:
            best, best_cost = order, c
    return best


def lkh_open_path(cost: np.ndarray, runs: int) -> np.ndarray:
    """Return LKH-3's open path: its cycle through a dummy node at zero cost, cut at the dummy."""
    import elkai

    n = len(cost)
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = cost
    scaled = np.rint(m * 1e6).astype(int).tolist()
    cycle = elkai.DistanceMatrix(scaled).solve_tsp(runs=runs)[:-1]
    p = cycle.index(n)
    return np.array(cycle[p + 1 :] + cycle[:p])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 instances per size, fewer repeats")
    parser.add_argument("--all-cores", action="store_true", help="do not pin to one core")
    args = parser.parse_args()
    if not args.all_cores:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        os.environ.setdefault(
            "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        )
    import jax
    import jax.numpy as jnp

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    from wdopt.plan.local_search import solve_open_path

    sizes = (20, 40, 80, 140)
    n_inst = 3 if args.quick else 10
    repeats = 5 if args.quick else 21
    print(
        f"cores: {sorted(os.sched_getaffinity(0))}  XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}"
    )
    print(
        f"{n_inst} instances per n, our time = median of {repeats} calls each after compilation\n"
    )

    def run(kicks: int | None, n: int, seeds: range, refs: dict) -> tuple[list, list]:
        """Return our gaps to the reference and all timed calls, s; kicks None: the default."""
        opts = {} if kicks is None else {"kicks": kicks}
        solve = jax.jit(lambda c, o, k: solve_open_path(c, o, k, **opts))
        gaps, times = [], []
        for seed in seeds:
            xy, cost = servo_cost_matrix(np.random.default_rng(seed), n)
            order0 = segmentation_order(xy, cost)
            args_ = (jnp.asarray(cost, jnp.float32), jnp.asarray(order0), jax.random.key(seed))
            order, _ = jax.block_until_ready(solve(*args_))
            for _ in range(repeats):
                t0 = time.perf_counter()
                jax.block_until_ready(solve(*args_))
                times.append(time.perf_counter() - t0)
            gaps.append(open_path_cost(cost, np.asarray(order)) / refs[seed] - 1.0)
        return gaps, times

    print(f"{'n':>4} {'seg gap %':>10} {'gap mean %':>11} {'gap max %':>10}", end="")
    print(f" {'ours ms':>8} {'(min)':>7} {'LKH ms':>8}")
    refs_by_n = {}
    for n in sizes:
        seeds = range(1000 * n, 1000 * n + n_inst)
        refs, seg_gaps, lkh_ms = {}, [], []
        for seed in seeds:
            xy, cost = servo_cost_matrix(np.random.default_rng(seed), n)
            t0 = time.perf_counter()
            timed = lkh_open_path(cost, runs=10)
            lkh_ms.append(1e3 * (time.perf_counter() - t0))
            long = lkh_open_path(cost, runs=50)
            refs[seed] = min(open_path_cost(cost, timed), open_path_cost(cost, long))
            seg_gaps.append(open_path_cost(cost, segmentation_order(xy, cost)) / refs[seed] - 1)
        refs_by_n[n] = (seeds, refs)
        gaps, times = run(None, n, seeds, refs)
        print(
            f"{n:>4} {100 * np.mean(seg_gaps):>10.1f} {100 * np.mean(gaps):>11.2f} "
            f"{100 * np.max(gaps):>10.2f} {1e3 * statistics.median(times):>8.2f} "
            f"{1e3 * min(times):>7.2f} {statistics.median(lkh_ms):>8.1f}"
        )
    if args.quick:
        return
    print("\nkicks trade-off at n = 140 (same instances)")
    print(f"{'kicks':>6} {'gap mean %':>11} {'gap max %':>10} {'ours ms':>8} {'(min)':>7}")
    seeds, refs = refs_by_n[140]
    for kicks in (0, 100, 200, 300, 500, 1000):
        gaps, times = run(kicks, 140, seeds, refs)
        print(
            f"{kicks:>6} {100 * np.mean(gaps):>11.2f} {100 * np.max(gaps):>10.2f} "
            f"{1e3 * statistics.median(times):>8.2f} {1e3 * min(times):>7.2f}"
        )


if __name__ == "__main__":
    main()
