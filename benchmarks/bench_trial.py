"""Field trial speed: simulated time per wall second, one core, and where the time goes.

Run: ``python benchmarks/bench_trial.py [--rig li|zhang|xiong ...] [--trials N] [--length M]``.
The process pins itself to one core (OpenCV to one thread). Per rig: one warm-up trial (start-up
compiles; the persistent cache is on), then N timed trials (seeds 1..N) at the rig's defaults
(Li 1.5 km/h at the rig's 126 weeds/m2, Zhang 0.45 m/s at 40 weeds/m2, Xiong the tray). Each
trial's wall time is split by timers wrapped around the simulated camera's capture (render),
the controller's ``detect`` (vision), the run loop (the rest of it: control, devices, log) and the
scoring after the run; the real-time factor is simulated seconds over the trial's wall seconds
(start-up included) and over the run loop's (start-up excluded). Medians over the N trials; the
issue's target is 20x real time for Li and Zhang.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _runtime_startup import one_core

ROOT = Path(__file__).resolve().parents[1]
RIGS = {
    "li": ("li2015_intrarow.toml", {"speed_m_per_s": 1.5 / 3.6}),
    "zhang": ("zhang2025_corn.toml", {"weeds_per_m2": 40.0}),
    "xiong": ("xiong2017_laser.toml", {}),
}


class Timers:
    """Accumulating timers around named callables (monkey-patched methods)."""

    def __init__(self) -> None:
        self.s: dict[str, float] = {}

    def wrap(self, owner: Any, name: str, key: str) -> None:
        fn = getattr(owner, name)

        def timed(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.s[key] = self.s.get(key, 0.0) + time.perf_counter() - t0

        setattr(owner, name, timed)


def bench(rig_key: str, trials: int, length_m: float) -> dict[str, Any]:
    from wdopt import rigs
    from wdopt.runtime.controllers.blades import BladeController
    from wdopt.runtime.controllers.laser import LaserController
    from wdopt.runtime.controllers.tines import TineController
    from wdopt.runtime.runner import Runner
    from wdopt.runtime.sources._sim import SimCamera
    from wdopt.trial import TrialOptions, run_trial

    path, kw = RIGS[rig_key]
    rig = rigs.load(ROOT / "rigs" / path)
    opts = TrialOptions(length_m=length_m, **kw)
    t0 = time.perf_counter()
    run_trial(rig, opts, 0)
    first_s = time.perf_counter() - t0
    tm = Timers()
    tm.wrap(SimCamera, "_capture", "render")
    for c in (BladeController, TineController, LaserController):
        tm.wrap(c, "detect", "vision")
    tm.wrap(Runner, "run", "loop")
    rows = []
    for seed in range(1, trials + 1):
        tm.s = {}
        r = run_trial(rig, opts, seed)
        s = dict(tm.s)
        loop = s.get("loop", 0.0)
        rows.append({
            "wall_s": r.wall_s, "sim_s": r.sim_time_s, "distance_m": r.distance_m,
            "render_s": s.get("render", 0.0), "vision_s": s.get("vision", 0.0),
            "control_s": loop - s.get("render", 0.0) - s.get("vision", 0.0),
            "outside_loop_s": r.wall_s - loop, "rtf": r.sim_time_s / r.wall_s,
            "rtf_loop": r.sim_time_s / loop if loop else float("nan"),
        })  # fmt: skip
    med = {k: statistics.median(row[k] for row in rows) for k in rows[0]}
    return {"rig": path, "first_trial_s": first_s, "median": med, "trials": trials}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rig", nargs="+", default=["zhang", "li", "xiong"], choices=list(RIGS))
    p.add_argument("--trials", type=int, default=5)
    p.add_argument("--length", type=float, default=5.0, help="row length, m (rows only)")
    a = p.parse_args()
    one_core()
    import jax

    jax.config.update("jax_enable_x64", True)
    from wdopt import _jax_cache

    _jax_cache.enable()
    print("| rig | sim s | wall s | render | vision | control+devices | outside loop | "
          "x real time | x real time, loop only | first trial (start-up) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for key in a.rig:
        b = bench(key, a.trials, a.length)
        m = b["median"]
        print(
            f"| {key} | {m['sim_s']:.1f} | {m['wall_s']:.2f} | {m['render_s']:.2f} | "
            f"{m['vision_s']:.2f} | {m['control_s']:.2f} | {m['outside_loop_s']:.2f} | "
            f"{m['rtf']:.1f} | {m['rtf_loop']:.1f} | {b['first_trial_s']:.1f} s |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
