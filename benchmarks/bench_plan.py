"""Per-frame planning time of each ordering method through the runtime planner, one core.

What a robot pays per image frame: `wdopt.plan.planner.order_targets` (bucket padding, compiled
once per bucket, then one call) for n targets uniform over one Xiong 2017 gimbal's 200 x 300 mm
area. Medians over many calls after compilation; the 'follow-x' method is the baseline the others
are compared with in the same run.

    taskset -c 0 python benchmarks/bench_plan.py [--reps N]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import jax
import numpy as np

from wdopt.models.gimbal import Gimbal
from wdopt.plan.planner import METHODS, Settings, order_targets


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=31)
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    # Xiong 2017 sec. 2.4.1: h = 320 mm, MX-64 servos (0.088 deg, 330 deg/s under load), centred
    # above the 200 x 300 mm area.
    g = Gimbal(height_m=0.32, step_rad=math.radians(0.088), speed_rad_per_s=math.radians(330.0),
               reach_x_min_m=-0.1, reach_x_max_m=0.1, reach_y_min_m=-0.15,
               reach_y_max_m=0.15)  # fmt: skip
    rng = np.random.default_rng(0)
    print(f"{'n':>4} " + " ".join(f"{m:>14}" for m in METHODS) + "   (median ms; x follow-x)")
    for n in (20, 40, 80, 140):
        pts = rng.uniform([-0.1, -0.15], [0.1, 0.15], size=(n, 2))
        med = {}
        for m in METHODS:
            order_targets(g, pts, m, Settings())  # compile
            ts = []
            for _ in range(args.reps):
                t0 = time.perf_counter()
                order_targets(g, pts, m, Settings())
                ts.append(time.perf_counter() - t0)
            med[m] = 1e3 * statistics.median(ts)
        base = med["follow-x"]
        print(f"{n:>4} " + " ".join(f"{med[m]:7.2f} ({med[m] / base:4.1f}x)" for m in METHODS))


if __name__ == "__main__":
    main()
