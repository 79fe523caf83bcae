"""``wdopt trial``: simulated field trials of a rig (its real vision and controller on simulated
hardware over generated fields), the papers' outcomes per speed with their spread."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from ._common import CliError, print_json, start_jax


def parse_settings(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` trial options (TrialOptions field names, SI) -> keyword arguments."""
    from wdopt.trial.options import TrialOptions

    names = {f.name for f in dataclasses.fields(TrialOptions)}
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or key not in names:
            raise CliError(f"--set {item!r}: expected KEY=VALUE with KEY one of {sorted(names)}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            if key != "raster":
                raise CliError(f"--set {item!r}: VALUE must be a number (or [lo, hi])") from None
            value = text.strip()
        out[key] = tuple(value) if isinstance(value, list) else value
    return out


def _bar(done: int, total: int, run: Any, t0: float) -> str:
    width = 24
    full = round(width * done / total)
    el = time.perf_counter() - t0
    eta = el / done * (total - done)
    return (f"[{'#' * full}{'.' * (width - full)}] {done}/{total} trials  "
            f"v {run.speed_m_per_s:.2f} m/s  {run.real_time_factor:5.1f}x real time  "
            f"{el:5.0f} s, {eta:4.0f} s left")  # fmt: skip


def _fmt(name: str, stat: dict[str, Any]) -> str:
    m, sd = stat["mean"], stat["sd"]
    if m is None:
        return f"  {name:28s} --"
    lo, hi = stat["ci95"] or (math.nan, math.nan)
    if name.endswith("_rate"):
        ci = "" if math.isnan(lo) else f"  (95 % CI {100 * lo:.1f}-{100 * hi:.1f})"
        return f"  {name:28s} {100 * m:6.2f} % +- {100 * sd:.2f}{ci}"
    units = (("_m_per_s", "m/s", 1.0), ("_m", "mm", 1e3), ("_s", "s", 1.0))
    unit, k = next(((u, f) for suffix, u, f in units if name.endswith(suffix)), ("", 1.0))
    ci = "" if math.isnan(lo) else f"  (95 % CI {k * lo:.2f}-{k * hi:.2f})"
    return f"  {name:28s} {k * m:8.2f} {unit} +- {k * sd:.2f}{ci}"


def run(args: argparse.Namespace) -> int:
    """Run the trials; print (or write) the per-speed statistics; exit 0."""
    start_jax()
    from wdopt import rigs
    from wdopt.trial import TrialOptions, run_trials, summarise, trial_kind

    rig = rigs.load(args.rig)
    try:
        trial_kind(rig)
        opts = TrialOptions(**parse_settings(args.set or []))
        if args.length is not None:
            opts = opts.replace(length_m=args.length)
    except (ValueError, TypeError) as exc:
        raise CliError(str(exc)) from None
    live = not args.quiet
    tty = sys.stderr.isatty()
    t0 = time.perf_counter()

    def progress(done: int, total: int, r: Any) -> None:
        if live:
            end = "" if tty and done < total else "\n"
            print(("\r" if tty else "") + _bar(done, total, r, t0), end=end, file=sys.stderr,
                  flush=True)  # fmt: skip

    try:
        runs = run_trials(rig, opts, trials=args.trials, seed=args.seed,
                          speeds_m_per_s=args.speed, keep_first=args.plots is not None,
                          progress=progress)  # fmt: skip
    except ValueError as exc:
        raise CliError(str(exc)) from None
    table = summarise(runs)
    report = {"rig": str(rig.source), "kind": runs[0].kind, "options": opts.to_dict(),
              "seed": args.seed, "trials_per_speed": args.trials, "speeds": table,
              "trials": [r.to_json() for r in runs]}  # fmt: skip
    if args.plots is not None:
        from wdopt.trial.figures import plot_trial

        out = Path(args.plots)
        out.mkdir(parents=True, exist_ok=True)
        report["plots"] = [str(plot_trial(r, out / f"{Path(str(rig.source)).stem}_"
                                          f"{r.speed_m_per_s:.2f}mps_seed{r.seed}.png"))
                           for r in runs if r.trace is not None]  # fmt: skip
    if args.json == "-":
        print_json(report)
        return 0
    if args.json is not None:
        Path(args.json).write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    print(f"{rig.source}: {runs[0].kind} trials, {args.trials} per speed, seeds {args.seed}-"
          f"{args.seed + args.trials - 1}")  # fmt: skip
    for row in table:
        print(f"speed {row['speed_m_per_s']:.2f} m/s: {row['trials']} trials, median "
              f"{row['real_time_factor_median']:.1f}x real time")  # fmt: skip
        for name, stat in row["outcome"].items():
            print(_fmt(name, stat))
    for extra, value in (("json", args.json), ("plots", args.plots)):
        if value is not None:
            print(f"{extra}: {value}")
    return 0
