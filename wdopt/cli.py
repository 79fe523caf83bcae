"""The `wdopt` command.

Every sub-command validates its input at the edge: a bad rig file or argument prints one clear
``wdopt: error: ...`` line naming what was wrong and exits with status 2; nothing half-written is
left.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from wdopt import _display, rigs


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


def _enable_x64() -> None:
    # Design reports and solvers need float64 (round trips to 1e-9 px, finite-difference checks).
    import jax

    jax.config.update("jax_enable_x64", True)


def _print_json(data: Any) -> None:
    json.dump(data, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def _cmd_rig_show(args: argparse.Namespace) -> int:
    rig = rigs.load(args.path)
    data = rigs.to_si_dict(rig)
    if args.json:
        _print_json(data)
    else:
        print(_display.table(data))
    return 0


def _cmd_rig_report(args: argparse.Namespace) -> int:
    from wdopt.design import report

    rig = rigs.load(args.path)
    data = report.rig_report(rig)
    if args.json:
        _print_json(data)
    else:
        print(_display.table(data))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from wdopt.design import demo

    paths = [Path(p) for p in args.rig] if args.rig else rigs.builtin_rig_paths()
    if not paths:
        raise CliError("no rig files found in rigs/; pass --rig PATH")
    loaded = [rigs.load(p) for p in paths]  # validate every rig before writing anything
    demo.run(loaded, Path(args.out), echo=print)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the `wdopt` command."""
    parser = argparse.ArgumentParser(
        prog="wdopt", description="Design, study and run vision-guided weeding machines."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    rig = sub.add_parser("rig", help="inspect rig files")
    rig_sub = rig.add_subparsers(dest="rig_command", required=True, metavar="ACTION")
    show = rig_sub.add_parser("show", help="print a rig as loaded, in SI")
    show.add_argument("path", help="rig TOML file")
    show.add_argument("--json", action="store_true", help="JSON in SI instead of a table")
    show.set_defaults(func=_cmd_rig_show)
    rep = rig_sub.add_parser("report", help="print a rig's derived design quantities")
    rep.add_argument("path", help="rig TOML file")
    rep.add_argument("--json", action="store_true", help="JSON in SI instead of a table")
    rep.set_defaults(func=_cmd_rig_report)

    demo = sub.add_parser("demo", help="the main job: reports and figures of the built-in rigs")
    demo.add_argument("--out", default="out", help="output folder (default: out)")
    demo.add_argument("--rig", action="append", help="rig file (repeatable; default: rigs/*.toml)")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `wdopt` command; return its exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _enable_x64()
    from wdopt.design.report import ReportError

    try:
        return int(args.func(args))
    except (rigs.RigError, ReportError, CliError) as exc:
        print(f"wdopt: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 1


if __name__ == "__main__":
    sys.exit(main())
