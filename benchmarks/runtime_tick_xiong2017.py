"""Tick work and start-up of the laser gimbal controller (Xiong 2017) on one core.

Run: ``python benchmarks/runtime_tick_xiong2017.py [--trays N]``. The process pins itself to one
core (OpenCV to one thread). It measures:

- start-up: ``open_session`` + ``controller.start()`` (the plan law compiled for its buckets, the
  vision pipeline built) in a fresh process, first with an empty compilation cache (cold), then
  again with the cache that run filled (warm); and the process's whole time to that point,
  imports included;
- tick work: the run loop's ``stats.tick_work_s`` (vision excluded, the controller's compiled
  plan call included) over whole tray runs (the issue's 1.2 m, 36 weeds, 200 mm steps) at the
  rig's 10 ms tick, without and with a run log; the plan calls (one per stop) apart. Timed on
  the wall clock (what the deadline sees) and, without a log, on this thread's CPU clock too:
  on a shared machine the wall clock's tail is other processes taking the core, which the
  thread's CPU time leaves out.

Frames: the simulated camera renders each stop's view once, in a warm-up run, at the machine's
true distance; the timed runs are served those views from memory (a view not rendered yet, after
a stop that an overrun cut short, is rendered then and counted), so the tick work holds what a
robot's tick holds (a camera driver hands over a buffer; rendering is the simulation's cost).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _runtime_startup import one_core, startup

ROOT = Path(__file__).resolve().parents[1]
RIG_PATH = ROOT / "rigs" / "xiong2017_laser.toml"
PAPER_TRAY_S = 41.31  # Xiong 2017 Table 1, one tray of 36 weeds


class CachedCamera:
    """The simulated camera at the machine's true distance, each view rendered once: a stop
    seen again (the next tray run) is served from memory, stamped with the read's time."""

    def __init__(self, camera, truth) -> None:
        self.camera, self.truth = camera, truth
        self.views: dict[int, object] = {}
        self.rendered = 0
        self.index = 0
        self._next_s = -1.0

    def read(self, t_s: float, distance_m: float):
        from wdopt.runtime.frames import Frame

        if t_s < self._next_s - 1e-9:
            return None
        self._next_s = t_s + self.camera.period_s
        d = self.truth()
        key = round(d * 1e4)  # 0.1 mm
        image = self.views.get(key)
        if image is None:
            image, _ = self.camera.render_at(d, seed=key)
            self.views[key] = image
            self.rendered += 1
        self.index += 1
        return Frame(image, t_s, self.index, d, name=f"cached:{key}")

    def close(self) -> None:
        pass


class Timed:
    """Wrap the controller's plan law and time each call (wall clock)."""

    def __init__(self, law) -> None:
        self.law, self.s = law, []

    def __call__(self, m):
        t0 = time.perf_counter()
        out = self.law(m)
        self.s.append(time.perf_counter() - t0)
        return out


def ticks(trays: int) -> dict[str, dict[str, list]]:
    import cv2
    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    cv2.setNumThreads(1)
    from wdopt import rigs
    from wdopt.runtime.field import FieldLayout
    from wdopt.runtime.session import open_session
    from wdopt.runtime.sources import SimCamera

    rig = rigs.load(RIG_PATH)
    results: dict[str, dict[str, list]] = {}
    for seed in range(trays):
        layout = FieldLayout.from_rig(rig, seed=seed, start_m=-0.1)
        camera = SimCamera.from_rig(rig, layout, seed=seed)
        views: dict[int, object] = {}
        runs = (
            ("warm-up", None),
            ("no log, wall", time.perf_counter),
            ("no log, thread CPU", time.thread_time),
            ("log, wall", time.perf_counter),
        )
        for name, timer in runs:
            log = name.startswith("log")
            with tempfile.TemporaryDirectory() as tmp:
                s = open_session(rig, source=None, options={"step_m": 0.2},
                                 log_path=Path(tmp) / "run.jsonl" if log else None,
                                 timer=timer or (lambda: 0.0))  # fmt: skip
                cached = CachedCamera(camera, s.hardware.odometry.true_distance_m)
                cached.views = views
                s.runner.source = cached
                s.controller.start()
                timed = Timed(s.controller._law)
                s.controller._law = timed  # type: ignore[assignment]
                s.runner.run(duration_s=60.0, until=lambda s=s: s.controller.finished)
                s.close()
            if timer is None:
                continue
            c = s.controller
            entry = results.setdefault(name, {"work": [], "plan": [], "trays": []})
            entry["work"].append(np.array(s.runner.stats.tick_work_s))
            entry["plan"] += timed.s
            entry["trays"].append((c.finished_t_s, c.summary()["treated"],
                                   s.runner.stats.overruns, cached.rendered))  # fmt: skip
    return results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trays", type=int, default=3, help="tray runs (seeds) to time")
    args = ap.parse_args()
    import numpy as np

    where = one_core()
    print(f"laser controller (Xiong 2017), {where}, tick 10 ms, step 200 mm")
    cold, warm = startup(RIG_PATH, {"step_m": 0.2})
    for name, r in (("cold cache", cold), ("warm cache", warm)):
        print(f"start-up, {name}: controller {r['start_s']:.2f} s (plan law + pipeline); "
              f"process {r['total_s']:.2f} s incl. imports {r['imports_s']:.2f} s")  # fmt: skip
    for key, entry in ticks(args.trays).items():
        w = np.concatenate(entry["work"]) * 1e3
        plan = np.array(entry["plan"]) * 1e3
        print(f"tick work ({key}), {len(w)} ticks: median {np.median(w):.3f} ms, "
              f"p99 {np.percentile(w, 99):.3f} ms, max {w.max():.2f} ms; plan call (one per "
              f"stop, {len(plan)}): median {np.median(plan):.3f} ms, "
              f"max {plan.max():.3f} ms")  # fmt: skip
        for t_tray, treated, overruns, rendered in entry["trays"]:
            print(f"  tray: {treated} weeds treated in {t_tray:.2f} s (paper: {PAPER_TRAY_S} s), "
                  f"{overruns} ticks over the 10 ms deadline, {rendered} views rendered in "
                  "the timed run")  # fmt: skip


if __name__ == "__main__":
    main()
