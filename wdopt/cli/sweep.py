"""``wdopt sweep STUDY.toml``: run a batch study; ``wdopt sweep show DIR``: read one back."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from ._common import CliError, print_json


def run(args: argparse.Namespace) -> int:
    """Run (or resume) a study; exit 0 when every sample succeeded, 1 when some failed."""
    if args.study == "show":
        return show(args)
    if args.dir is not None:
        raise CliError(f"unexpected argument {args.dir!r} (the results folder is --out DIR)")
    from wdopt.sweep.study import load_study

    study = load_study(args.study)  # a StudyError is a user error (exit 2)
    out = Path(args.out) if args.out else Path("out") / Path(args.study).stem
    from wdopt.sweep.runner import run_study

    try:
        s = run_study(study, out, resume=args.resume, workers=args.workers,
                      dask_address=args.dask, progress=not args.quiet)  # fmt: skip
    except KeyboardInterrupt:
        print(f"interrupted: the chunks finished so far are kept in {out}; continue with "
              f"wdopt sweep {args.study} --out {out} --resume", file=sys.stderr)  # fmt: skip
        return 130
    from wdopt.sweep.evaluate import STATUS_NAMES

    counts = ", ".join(f"{STATUS_NAMES.get(k, k)} {n}" for k, n in sorted(s.status_counts.items()))
    print(f"{study.source}: {s.samples} samples on {s.engine}: {s.chunks_run} chunks run, "
          f"{s.chunks_resumed} resumed, {s.wall_s:.1f} s ({counts})")  # fmt: skip
    print(f"results: {s.results}")
    failed = sum(n for k, n in s.status_counts.items() if k != 0)
    if failed:
        errors = out / "errors.jsonl"
        where = f"{errors} and " if errors.is_file() else ""
        print(f"{failed} samples failed: see {where}the status column")
    return 1 if failed else 0


def _fmt(v: Any) -> str:
    return "--" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.6g}"


def show(args: argparse.Namespace) -> int:
    """Print a finished study's summary and write plots of its outputs against its inputs."""
    if args.dir is None:
        raise CliError("sweep show needs the results folder: wdopt sweep show DIR")
    from wdopt.sweep.show import plot_results, summary

    info = summary(args.dir)
    plots = [] if args.no_plots else plot_results(args.dir, args.plots)
    info["plots"] = [str(p) for p in plots]
    if args.json:
        print_json(info)
        return 0
    print(f"{info['study']}: {info['samples']} samples over {', '.join(info['rigs'])}")
    print("inputs: " + ", ".join(info["inputs"]))
    print("status: " + ", ".join(f"{k} {n}" for k, n in info["status"].items()))
    for name, st in info["outputs"].items():
        print(f"  {name:32s} min {_fmt(st.get('min'))}  mean {_fmt(st.get('mean'))}  "
              f"max {_fmt(st.get('max'))}  (n {st['n']})")  # fmt: skip
    prov = info["provenance"]
    print(f"git {prov['git_revision']}, wdopt {prov['wdopt_version']}, jax {prov['jax_version']},"
          f" {prov['created_utc']}")  # fmt: skip
    if plots:
        print(f"plots: {Path(plots[0]).parent} ({len(plots)})")
    return 0
