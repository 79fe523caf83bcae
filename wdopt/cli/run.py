"""``wdopt run``: run a rig's controller on a frame source, simulated or hardware devices;
``wdopt replay``: run a logged run again through the same controller and compare its commands."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from ._common import CliError, print_json, start_jax


def _status(runner: Any) -> str:
    ev = runner.events
    faults = sum(ev.faults.values())
    d, v = runner.distance_m, runner.speed_m_per_s
    dist = "  --  " if math.isnan(d) else f"{d:6.2f}"
    speed = " -- " if math.isnan(v) else f"{v:4.2f}"
    return (
        f"t {runner.clock.now_s():7.2f} s  distance {dist} m  speed {speed} m/s  "
        f"frames {runner.stats.frames}  detections {runner.stats.detections}  "
        f"commands {ev.counts['call']}  faults {faults}"
    )


def _open_devices(args: argparse.Namespace, rig: Any, clock: Any) -> Any:
    if args.serial is None:
        return None
    from wdopt.runtime.hardware import hardware_devices_for

    try:
        return hardware_devices_for(rig, args.serial, clock)
    except (OSError, ValueError) as exc:
        raise CliError(f"--serial {args.serial}: cannot open the port ({exc})") from None


def run(args: argparse.Namespace) -> int:
    """Run the controller until --duration or --distance; exit 1 when faults occurred."""
    start_jax()
    import numpy as np

    from wdopt import rigs
    from wdopt.runtime.clock import MonotonicClock, VirtualClock
    from wdopt.runtime.controllers import controller_kind
    from wdopt.runtime.session import open_session
    from wdopt.runtime.sources import open_source

    rig = rigs.load(args.rig)
    try:
        controller_kind(rig)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    real = args.serial is not None or args.source.startswith(("camera:", "video:"))
    clock = MonotonicClock() if real or args.realtime else VirtualClock()
    try:
        source = open_source(args.source, rig, clock=clock)
    except (OSError, ValueError) as exc:
        raise CliError(f"--source {args.source}: {exc}") from None
    devices = _open_devices(args, rig, clock)
    seed = int(args.source.split(":", 1)[1]) if args.source.startswith("sim:") else 0
    session = open_session(
        rig, source=source, devices=devices, clock=clock, log_path=args.log, seed=seed,
        source_name=args.source,
    )  # fmt: skip
    live = sys.stderr.isatty() and not args.quiet

    def status(runner: Any) -> None:
        if live:
            print("\r" + _status(runner), end="", file=sys.stderr, flush=True)

    duration = args.duration if args.duration is not None or args.distance is not None else 10.0
    try:
        stats = session.runner.run(
            duration_s=duration, distance_m=args.distance, on_status=status,
            until=(lambda: source.is_exhausted) if hasattr(source, "is_exhausted") else None,
        )  # fmt: skip
    except KeyboardInterrupt:
        stats = session.runner.stats
    except RuntimeError as exc:  # the microcontroller did not arm
        if args.serial is None:
            raise
        raise CliError(f"--serial {args.serial}: {exc}") from None
    finally:
        session.close()
    if live:
        print(file=sys.stderr)
    ev = session.events
    work = np.asarray(stats.tick_work_s) * 1e3
    summary = {
        "rig": str(rig.source),
        "source": args.source,
        "devices": "serial " + args.serial if args.serial else "simulated",
        "time_s": session.clock.now_s(),
        "distance_m": None if math.isnan(session.runner.distance_m) else session.runner.distance_m,
        "ticks": stats.ticks,
        "frames": stats.frames,
        "detections": stats.detections,
        "commands": ev.counts["call"],
        "faults": dict(ev.faults),
        "overruns": stats.overruns,
        "tick_ms": {
            "median": float(np.median(work)) if work.size else None,
            "p99": float(np.percentile(work, 99)) if work.size else None,
        },
        "controller": session.controller.summary(),
        "log": args.log,
    }
    if args.json:
        print_json(summary)
    else:
        print(_status(session.runner))
        for key in ("faults", "controller"):
            items = ", ".join(f"{k} {v}" for k, v in summary[key].items())
            print(f"{key}: {items or 'none'}")
        if args.log:
            print(f"log: {args.log}")
    return 1 if ev.faults else 0


def replay(args: argparse.Namespace) -> int:
    """Replay a run log; exit 1 when the replayed commands differ from the logged ones."""
    start_jax()
    from wdopt.runtime.replay import ReplayError
    from wdopt.runtime.replay import replay as replay_log

    try:
        rep = replay_log(args.log, rig_path=args.rig, run=args.run)
    except (ReplayError, OSError) as exc:
        raise CliError(str(exc)) from None
    out = {
        "log": args.log,
        "observations": rep.observations,
        "calls_logged": rep.calls_logged,
        "calls_replayed": rep.calls_replayed,
        "same": rep.same,
        "bad_lines": rep.bad_lines,
        "mismatches": [
            {"index": m.index, "logged": list(m.logged), "replayed": list(m.replayed)}
            for m in rep.mismatches
        ],
    }
    if args.json:
        print_json(out)
    else:
        verdict = "same commands" if rep.same else f"{len(rep.mismatches)} differing command(s)"
        print(
            f"{args.log}: {rep.observations} observations, {rep.calls_logged} calls logged, "
            f"{rep.calls_replayed} replayed: {verdict}"
        )
        for m in rep.mismatches[:5]:
            print(f"  call {m.index}: logged {m.logged}, replayed {m.replayed}")
    return 0 if rep.same else 1
