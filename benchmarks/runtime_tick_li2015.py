"""Tick work and start-up of the intra-row blade controller (Li 2015) on one core.

Run: ``python benchmarks/runtime_tick_li2015.py [--km-per-h 2.0] [--scale 1.0]``. The process
pins itself to one core. It measures:

- start-up: ``open_session`` + ``controller.start()`` (the Li 2015 pipeline built, the pass
  designed with the blade model, the law compiled) in a fresh process, first with an empty
  compilation cache (cold), then again with the cache that run filled (warm); and the process's
  whole time to that point, imports included;
- tick work: the run loop's ``stats.tick_work_s`` (vision excluded; the controller's compiled law
  call, its Python, the device calls and the observation record included) over the issue's
  scenario (60 crops over 3 rows at the paper's 0.4-0.5 m spacing, rows offset and drifting) at
  the rig's 10 ms tick, without and with a run log; and the law call alone. Timed on the wall
  clock (what the deadline sees) and, without a log, on this thread's CPU clock too: on a shared
  machine the wall clock's tail is other processes taking the core.

Frames: a warm-up run renders the simulated camera's frames at the machine's true distance and
keeps them; the timed runs are served those frames from memory at their capture times (the same
odometry seed, so the same times): the run loop leaves the camera's time out of the tick work
anyway, this only keeps the benchmark short.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _runtime_startup import one_core, startup

ROOT = Path(__file__).resolve().parents[1]
RIG_PATH = ROOT / "rigs" / "li2015_intrarow.toml"
sys.path.insert(0, str(ROOT / "tests" / "runtime"))  # the tests' field and truth


class Recorded:
    """Frames of an earlier run, served at their capture times (a camera handing buffers over)."""

    def __init__(self, frames: list) -> None:
        self.frames, self.i = frames, 0

    def read(self, t_s: float, distance_m: float):
        out = None
        while self.i < len(self.frames) and self.frames[self.i].t_s <= t_s + 1e-12:
            out, self.i = self.frames[self.i], self.i + 1
        return out

    def close(self) -> None:
        pass


class Timed:
    """Wrap the controller's law and time each call (wall clock)."""

    def __init__(self, law) -> None:
        self.law, self.s = law, []

    def __call__(self, buf):
        t0 = time.perf_counter()
        out = self.law(buf)
        out.block_until_ready()  # the dispatch returns at once; the tick waits for the result
        self.s.append(time.perf_counter() - t0)
        return out


def _stats(xs) -> dict[str, float]:
    import numpy as np

    a = np.asarray(xs) * 1e3
    return {"median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()), "n": int(a.size)}  # fmt: skip


def ticks(km_per_h: float, scale: float) -> dict[str, object]:
    import warnings

    import jax

    jax.config.update("jax_enable_x64", True)
    warnings.simplefilter("ignore", UserWarning)  # frames at another scale than the rig's
    from _blades_world import make_field, passes, run_blades

    from wdopt import rigs

    rig = rigs.load(RIG_PATH)
    layout, crops = make_field(n_per_row=20, weeds_per_m2=float(rig.field.weed_density_per_m2))
    first = run_blades(rig, layout, crops, km_per_h=km_per_h, scale=scale)
    frames = first.source.frames
    out: dict[str, object] = {"frames": len(frames), "crops": len(crops)}
    with tempfile.TemporaryDirectory() as tmp:
        for name, timer, log in (("wall", time.perf_counter, None),
                                 ("wall_logged", time.perf_counter, Path(tmp) / "run.jsonl"),
                                 ("thread_cpu", time.thread_time, None)):  # fmt: skip
            law_times: list[Timed] = []

            def wrap(s, t, law_times=law_times):
                c = s.controller
                if c._law is not None and not isinstance(c._law, Timed):
                    c._law = Timed(c._law)
                    law_times.append(c._law)

            run = run_blades(rig, layout, crops, km_per_h=km_per_h, source=Recorded(frames),
                             scale=scale, timer=timer, log_path=log, each_tick=wrap)  # fmt: skip
            st = run.session.runner.stats
            out[name] = {**_stats(st.tick_work_s), "overruns": st.overruns,
                         "faults": dict(run.summary["faults"])}  # fmt: skip
            if law_times:
                out[f"{name}_law"] = _stats(law_times[0].s)
            p = passes(rig, run)
            out[f"{name}_cut"] = int(p.hit().sum())
            out[f"{name}_lifted"] = int(p.lifted.any(axis=1).sum())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--km-per-h", type=float, default=2.0)
    ap.add_argument("--scale", type=float, default=1.0, help="frame scale (1: the rig's 640x480)")
    args = ap.parse_args()
    where = one_core()
    cold, warm = startup(RIG_PATH)
    print(f"blade controller (Li 2015), {where}")
    print(f"start-up: cold {cold['start_s']:.2f} s ({cold['total_s']:.2f} s with imports), "
          f"warm {warm['start_s']:.2f} s ({warm['total_s']:.2f} s with imports)")  # fmt: skip
    res = ticks(args.km_per_h, args.scale)
    print(f"scenario: {res['crops']} crops, {res['frames']} frames at scale {args.scale}, "
          f"{args.km_per_h} km/h")  # fmt: skip
    for name in ("wall", "wall_logged", "thread_cpu"):
        r = res[name]
        cut, lifted = res[name + "_cut"], res[name + "_lifted"]
        print(f"tick work ({name}): median {r['median_ms']:.3f} ms, p99 {r['p99_ms']:.3f} ms, "
              f"max {r['max_ms']:.2f} ms over {r['n']} ticks, {r['overruns']} overruns, "
              f"faults {r['faults']}; stems cut {cut}, crops passed lifted {lifted}")  # fmt: skip
        if f"{name}_law" in res:
            law = res[f"{name}_law"]
            print(f"  law call: median {law['median_ms']:.3f} ms, p99 {law['p99_ms']:.3f} ms")
    print(json.dumps({"startup": {"cold": cold, "warm": warm}, **res}))


if __name__ == "__main__":
    main()
