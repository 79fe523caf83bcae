"""Render time of the simulated camera per frame, against ``vision.synthetic.render``.

Run: ``taskset -c 0 python benchmarks/bench_sim_camera.py [--repeats N]``. For each seed rig, the
rig's default field (``FieldLayout.from_rig``, seed 0; the Li field with and without its 126
weeds/m2) is rendered at full size (640x480) and at scale 0.5, at distances that fill the view;
the baseline is ``synthetic.render`` of the same plants (those near the view, machine frame)
with the same precomputed ground grid, at full size. Median milliseconds per frame.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from wdopt import rigs
from wdopt.runtime.field import FieldLayout
from wdopt.runtime.sources import SimCamera
from wdopt.vision import synthetic as syn

ROOT = Path(__file__).resolve().parents[1]


def _ms(f, repeats: int) -> float:
    f()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    cases = [
        ("li2015_intrarow", {}, 2.5),
        ("li2015_intrarow", {"weeds_per_m2": 0.0}, 2.5),
        ("zhang2025_corn", {}, 1.0),
        ("xiong2017_laser", {}, 0.4),
    ]
    print(f"{'rig':32s} {'plants':>6s} {'full ms':>8s} {'0.5 ms':>7s} {'synthetic ms':>12s}")
    for name, kw, d in cases:
        rig = rigs.load(ROOT / "rigs" / f"{name}.toml")
        layout = FieldLayout.from_rig(rig, **kw)
        full = SimCamera.from_rig(rig, layout)
        half = SimCamera.from_rig(rig, layout, scale=0.5)
        near = [p for _, p in full.plants_in_machine_frame(d)]
        grid = full._renderer.ground_m
        t_full = _ms(lambda: full.render_at(d), args.repeats)  # noqa: B023
        t_half = _ms(lambda: half.render_at(d), args.repeats)  # noqa: B023
        reps = max(1, min(args.repeats, 3))
        t_syn = _ms(lambda: syn.render(full.camera, near, ground=grid, texture=20.0), reps)  # noqa: B023
        label = name + (" (no weeds)" if kw else "")
        print(f"{label:32s} {len(near):6d} {t_full:8.1f} {t_half:7.1f} {t_syn:12.1f}")


if __name__ == "__main__":
    main()
