"""``wdopt optimise``: list a rig's design problems, or solve one and report it."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ._common import CliError, print_json, start_jax
from ._format import candidate_lines, problem_lines


def param_overrides(items: list[str] | None) -> dict[str, float]:
    """Parse ``--param NAME=NUMBER`` items into SI problem parameters (unit suffix as in rigs)."""
    from wdopt._units import si_name

    out: dict[str, float] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not sep or not key or value != value or value in (float("inf"), float("-inf")):
            raise CliError(
                f"--param expects NAME=NUMBER (e.g. forward_speed_m_per_s=0.3), got {item!r}"
            )
        si, factor = si_name(key)
        out[si] = value * factor
    return out


def run(args: argparse.Namespace) -> int:
    """List or solve; exit 1 when the solve did not converge."""
    start_jax()
    from wdopt import rigs
    from wdopt.design import optimise
    from wdopt.design.problems import load_problem_file, problem_file_for
    from wdopt.report import format_report, jsonable, outcome_report, plots

    rig = rigs.load(args.rig)
    specs = load_problem_file(problem_file_for(args.rig))
    if args.list:
        for entry in problem_lines(specs):
            print(entry)
        return 0
    if args.problem is None:
        raise CliError(f"name a problem with --problem (one of: {', '.join(specs)}) or use --list")
    if args.problem not in specs:
        raise CliError(
            f"{problem_file_for(args.rig)}: no problem {args.problem!r}; known: {', '.join(specs)}"
        )
    outcome = optimise(
        rig, specs[args.problem], solver=args.solver, params=param_overrides(args.param)
    )
    report = outcome_report(outcome)
    data = jsonable(report)
    if args.json == "-":
        print_json(data)
    else:
        print(format_report(report))
        if outcome.candidates and len(outcome.candidates) > 1:
            for line in candidate_lines(outcome.candidates):
                print(line)
    if args.json and args.json != "-":
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    if args.plots:
        for path in plots(outcome.compiled, outcome.solution, Path(args.plots)):
            print(f"wrote {path}", file=sys.stderr if args.json == "-" else sys.stdout)
    return 0 if outcome.solution.ok else 1
