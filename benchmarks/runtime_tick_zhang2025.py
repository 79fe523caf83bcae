"""Tick work and start-up of the inter-plant tine controller (Zhang 2025) on one core.

Run: ``python benchmarks/runtime_tick_zhang2025.py [--plants N] [--scale S]``. The process pins
itself to one core (OpenCV to one thread). It measures:

- start-up: ``open_session`` + ``controller.start()`` (the clearance table, the compiled plan and
  record laws, the vision pipeline) in a fresh process with an empty cache folder (cold: JAX's
  compilation cache and the tine clearance table), then in a second fresh process on the folder
  the first filled (warm); and each process's whole time to that point, imports included;
- tick work: the run loop's ``stats.tick_work_s`` (vision excluded) over a row of N plants at
  +-20 % around 0.25 m at 0.45 m/s, the rig's 10 ms tick, with a run log and without, on the wall
  clock and (without a log) on the process's CPU clock, which leaves out other processes taking
  the core on a shared machine. The ticks that dispatch or collect a plan and those that retire a
  stem (its pass clearance) are shown apart: a plan is dispatched in one tick and collected in
  the next, and JAX computes it in between; on a virtual clock nothing separates the two ticks,
  so its compute lands in one of them (on the robot's clock it runs while the loop waits).

- the same on the machine's clock (``--realtime`` seconds): the loop sleeps to each tick, and the
  plan JAX computes after a dispatch runs in that time, as it would on the robot.

Frames: a warm-up run renders the frames the controller asks for (SimCamera at the true distance,
``--scale`` of the camera's size); the timed runs are served the same frames from memory at the
same ticks (the controller is deterministic), so the tick work holds what a robot's tick holds:
a camera driver hands over a buffer, rendering is the simulation's cost.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _runtime_startup import one_core, startup

ROOT = Path(__file__).resolve().parents[1]
RIG_PATH = ROOT / "rigs" / "zhang2025_corn.toml"


class Recorded:
    """Frames served from memory at the ticks they were first taken (``frames``: t -> Frame)."""

    def __init__(self, frames: dict[float, Any]) -> None:
        self.frames = frames

    def read(self, t_s: float, distance_m: float) -> Any:
        return self.frames.get(round(t_s, 6))

    def close(self) -> None:
        pass


def _stats(xs: list[float]) -> str:
    import numpy as np

    a = np.asarray(xs) * 1e6
    if not len(a):
        return "none"
    return (f"median {np.median(a):7.1f}  p90 {np.percentile(a, 90):7.1f}  p99 "
            f"{np.percentile(a, 99):7.1f}  max {a.max():8.1f} us  (n={len(a)})")  # fmt: skip


def ticks(plants: int, scale: float) -> None:
    import cv2
    import jax

    jax.config.update("jax_enable_x64", True)
    cv2.setNumThreads(1)
    from wdopt import rigs
    from wdopt.runtime.field import FieldLayout
    from wdopt.runtime.session import open_session
    from wdopt.runtime.sources import SimCamera

    rig = rigs.load(RIG_PATH)
    layout = FieldLayout.from_rig(rig, seed=3, n_per_row=plants)
    duration = (max(p.x_m for p in layout.crops) + 0.4) / float(rig.travel.speed_m_per_s)
    opts = {"frame_scale": scale}
    cam = SimCamera(rig.camera, layout, period_s=float(rig.runtime.tick_s), scale=scale, seed=1)
    shape = (round(rig.camera.image_height_px * scale), round(rig.camera.image_width_px * scale))
    s = open_session(rig, source=cam, options=opts, timer=lambda: 0.0, frame_shape=shape)
    frames: dict[float, Any] = {}
    src = s.runner.source
    read = src.read

    def keep(t: float, d: float) -> Any:
        f = read(t, d)
        if f is not None:
            frames[round(t, 6)] = f
        return f

    src.read = keep
    st = s.runner.run(duration_s=duration)
    summ = s.controller.summary()
    print(
        f"row: {plants} plants, {duration:.1f} s at 0.45 m/s, {st.ticks} ticks, {len(frames)} "
        f"frames at {scale:g} x the camera size"
    )
    print(f"      stems {summ['passes']}, least-damage {summ['least_damage']}, pass clearance min "
          f"{summ['clearance_min_m'] * 1e3:.1f} mm, median {summ['clearance_median_m'] * 1e3:.1f} "
          "mm")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        for label, timer, log in (
            ("wall, no log ", time.perf_counter, None),
            ("CPU,  no log ", time.process_time, None),
            ("wall, run log", time.perf_counter, Path(tmp) / "run.jsonl"),
        ):
            s = open_session(rig, source=Recorded(frames), options=opts, timer=timer,
                             log_path=log, frame_shape=shape)  # fmt: skip
            c = s.controller
            marks: dict[int, set[str]] = {}
            for name, tag in (("_dispatch", "plan"), ("_install", "plan"), ("_retire", "pass")):
                f = getattr(c, name)

                def mark(*a: Any, _f: Any = f, _tag: str = tag, _m: Any = marks,
                         _st: Any = s.runner.stats, **k: Any) -> Any:  # fmt: skip
                    _m.setdefault(_st.ticks, set()).add(_tag)
                    return _f(*a, **k)

                setattr(c, name, mark)
            st = s.runner.run(duration_s=duration)
            s.close()
            work = st.tick_work_s
            plain = [w for i, w in enumerate(work) if i not in marks]
            plan = [w for i, w in enumerate(work) if "plan" in marks.get(i, ())]
            passed = [w for i, w in enumerate(work) if "pass" in marks.get(i, ())]
            vision = sorted(st.vision_s)[len(st.vision_s) // 2] * 1e3 if st.vision_s else 0.0
            print(
                f"{label}: all ticks   {_stats(work)}; overruns {st.overruns}; vision "
                f"median {vision:.1f} ms/frame (not in tick work)"
            )
            print(f"               other ticks {_stats(plain)}")
            print(f"               plan ticks  {_stats(plan)} (dispatch or collect)")
            print(f"               pass ticks  {_stats(passed)}")


def realtime(seconds: float, scale: float) -> None:
    """A run on the machine's clock: between ticks the loop sleeps, and the plans JAX computes
    after a tick's dispatch run then (as on the robot). Rendering and vision are not tick work."""
    import cv2
    import jax

    jax.config.update("jax_enable_x64", True)
    cv2.setNumThreads(1)
    from wdopt import rigs
    from wdopt.runtime.clock import MonotonicClock
    from wdopt.runtime.field import FieldLayout
    from wdopt.runtime.session import open_session
    from wdopt.runtime.sources import SimCamera

    rig = rigs.load(RIG_PATH)
    layout = FieldLayout.from_rig(rig, seed=3, n_per_row=100)
    cam = SimCamera(rig.camera, layout, period_s=float(rig.runtime.tick_s), scale=scale, seed=1)
    # Start a controller once so that this run's start-up is short: the simulated machine drives
    # from the session's creation on, and the first plants should not pass during it.
    open_session(rig, source=None, options={"frame_scale": scale}).controller.start()
    shape = (round(rig.camera.image_height_px * scale), round(rig.camera.image_width_px * scale))
    s = open_session(rig, source=cam, clock=MonotonicClock(), options={"frame_scale": scale},
                     frame_shape=shape)  # fmt: skip
    st = s.runner.run(duration_s=seconds)
    s.close()
    summ = s.controller.summary()
    print(
        f"real clock, {seconds:g} s: {st.ticks} ticks, overruns {st.overruns}, stems passed "
        f"{summ['passes']} (unplanned {summ['passed_unplanned']}), faults {summ['faults']}, "
        f"tracking errors {summ['tracking']}"
    )
    print(f"               all ticks   {_stats(st.tick_work_s)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=40)
    ap.add_argument("--scale", type=float, default=0.5)
    ap.add_argument("--realtime", type=float, default=15.0,
                    help="seconds of a run on the real clock (0: none)")  # fmt: skip
    args = ap.parse_args()
    print(f"pinned to {one_core()}")
    cold, warm = startup(RIG_PATH)
    for name, r in (("cold", cold), ("warm", warm)):
        print(
            f"start-up {name}: session + start {r['start_s']:.2f} s (process total "
            f"{r['total_s']:.2f} s, imports and rig {r['imports_s']:.2f} s)"
        )
    ticks(args.plants, args.scale)
    if args.realtime > 0:
        realtime(args.realtime, args.scale)


if __name__ == "__main__":
    main()
