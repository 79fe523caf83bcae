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
    demo.run(loaded, Path(args.out), echo=print, design=not args.no_design)
    return 0


def _param_overrides(items: list[str] | None) -> dict[str, float]:
    from wdopt.design.problems._builder import si_name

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


def _cmd_optimise(args: argparse.Namespace) -> int:
    from wdopt.design.optimise import optimise
    from wdopt.design.problems import load_problem_file, problem_file_for
    from wdopt.design.solve_report import format_report, jsonable, plots

    rig = rigs.load(args.rig)
    specs = load_problem_file(problem_file_for(args.rig))
    if args.list:
        for name, spec in specs.items():
            paths = ", ".join(v.path for v in spec.variables)
            extra = f"; enumerates {', '.join(spec.discrete)}" if spec.discrete else ""
            print(f"{name:<16} {spec.title}\n{'':<16} builder {spec.builder}: {paths}{extra}")
        return 0
    if args.problem is None:
        raise CliError(f"name a problem with --problem (one of: {', '.join(specs)}) or use --list")
    if args.problem not in specs:
        raise CliError(
            f"{problem_file_for(args.rig)}: no problem {args.problem!r}; known: {', '.join(specs)}"
        )
    outcome = optimise(
        rig, specs[args.problem], solver=args.solver, params=_param_overrides(args.param)
    )
    data = jsonable(outcome.report())
    if args.json == "-":
        _print_json(data)
    else:
        print(format_report(outcome.report()))
        if outcome.candidates and len(outcome.candidates) > 1:
            for cand in outcome.candidates:
                value = cand["objective"]
                print(f"  candidate {cand['choice']}: {cand['status']}, objective {value:.6g}")
    if args.json and args.json != "-":
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    if args.plots:
        for path in plots(outcome.compiled, outcome.solution, Path(args.plots)):
            print(f"wrote {path}", file=sys.stderr if args.json == "-" else sys.stdout)
    return 0 if outcome.solution.ok else 1


def _cmd_plan(args: argparse.Namespace) -> int:
    import numpy as np

    from wdopt.plan import allocation, planner, targets

    rig = rigs.load(args.rig)
    if not rig.gimbals:
        raise CliError(f"{args.rig}: the rig has no [[gimbal]] section to plan for")
    if rig.laser is None:
        raise CliError(f"{args.rig}: the rig has no [laser] section (dwell per target)")
    if args.gimbals > len(rig.gimbals):
        raise CliError(f"--gimbals {args.gimbals}: {args.rig} has {len(rig.gimbals)} gimbal(s)")
    specs = rig.gimbals[: args.gimbals]
    gimbals = [rigs.gimbal_model(s) for s in specs]
    names = [s.name or f"gimbal {i + 1}" for i, s in enumerate(specs)]
    settings = planner.Settings(
        split_axis=args.split_axis,
        direction=args.direction,
        size_is=args.size_is,
        objective=args.objective,
        seed=args.seed,
        kicks=args.kicks if args.kicks is not None else planner.Settings().kicks,
    )
    frames: list[tuple[str, np.ndarray, np.ndarray | None]] = []
    if args.targets:
        for path in args.targets:
            xy, file_lines = targets.read_targets_table(path)
            frames.append((path, xy, file_lines))
    else:
        rng = np.random.default_rng(args.seed)
        for k in range(args.instances):
            frames.append((f"random #{k + 1}", targets.random_targets(gimbals, args.random, rng),
                           None))  # fmt: skip
    for source, xy, lines in frames:  # validate every frame before planning any
        if not args.skip_unreachable:
            reach = planner.reach_matrix(gimbals, xy)
            targets.check_reachable(xy, reach, source=source, lines=lines)
    results = []
    for source, xy, _ in frames:
        plan = allocation.allocate(gimbals, names, xy, args.method, settings,
                                   dwell_s=rig.laser.dwell_s, strategy=args.allocation)  # fmt: skip
        results.append({"source": source, **plan.to_json()})
    if args.json:
        _print_json(results if len(results) > 1 else results[0])
    else:
        for r in results:
            print(f"== {r['source']}: {len(r['targets_m'])} targets, method {r['method']}")
            for i, name in enumerate(r["gimbals"]):
                extra = f", segment size {r['segment_size'][i]}" if "segment_size" in r else ""
                print(f"  {name:<8} {len(r['order'][i]):>4} targets  route "
                      f"{r['route_angle_deg'][i]:8.1f} deg  travel {r['travel_s'][i]:6.2f} s  "
                      f"dwell {r['dwell_s'][i]:6.2f} s{extra}")  # fmt: skip
            print(
                f"  makespan {r['total_s']['makespan']:.2f} s"
                + (f"  unreachable: {r['unreachable']}" if r["unreachable"] else "")
            )
    return 0


def _draw_overlay(frame: Any, result: dict[str, Any]) -> Any:
    import cv2

    out = frame.copy()
    for p in result.get("plants", []):
        colour = (0, 200, 0) if p["class"] == "crop" else (0, 0, 255)
        centre = (round(p["u_px"]), round(p["v_px"]))
        cv2.circle(out, centre, 8, colour, 2)
        cv2.putText(out, f"{p['x_m']:.3f},{p['y_m']:.3f}", (centre[0] + 10, centre[1]),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1)  # fmt: skip
    cv2.putText(out, result["status"], (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2)
    return out


def _cmd_detect(args: argparse.Namespace) -> int:
    import time
    import warnings

    import cv2
    import numpy as np

    from wdopt.vision import build_pipeline

    rig = rigs.load(args.rig)
    if rig.camera is None:
        raise CliError(f"{args.rig}: the rig has no [camera] section")
    try:
        pipe = build_pipeline(rig)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    stems = [Path(p).stem for p in args.images]
    if (args.overlay or args.masks) and len(set(stems)) != len(stems):
        raise CliError("--overlay/--masks name outputs after the images: two images share a name")
    for folder in (args.overlay, args.masks):
        if folder:
            Path(folder).mkdir(parents=True, exist_ok=True)
    results: list[dict[str, Any]] = []
    failed = 0
    for path, stem in zip(args.images, stems, strict=True):
        frame = cv2.imread(path, cv2.IMREAD_COLOR) if Path(path).is_file() else None
        if frame is None:
            failed += 1
            why = "not an image OpenCV can read" if Path(path).is_file() else "no such file"
            results.append({"image": path, "status": "unreadable", "message": why, "plants": []})
            continue
        times = []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                res = pipe.process(frame)
                times.append(1e3 * (time.perf_counter() - t0))
        entry = {"image": path, **res.to_json()}
        messages = sorted({str(w.message) for w in caught})
        if messages:
            entry["warnings"] = messages
        if args.repeat > 1:
            entry["timing_ms"] = {"median": float(np.median(times)),
                                  "p95": float(np.percentile(times, 95))}  # fmt: skip
        if res.status == "bad_frame":
            failed += 1
        if args.masks and res.status != "bad_frame":
            cv2.imwrite(str(Path(args.masks) / f"{stem}.png"), pipe.plant_mask(frame))
        if args.overlay:
            cv2.imwrite(str(Path(args.overlay) / f"{stem}.png"), _draw_overlay(frame, entry))
        results.append(entry)
    if args.json:
        _print_json(results)
    else:
        for r in results:
            line = f"{r['image']}: {r['status']}, {len(r['plants'])} plants"
            if "lateral_offset_m" in r:
                line += f", lateral offset {1e3 * r['lateral_offset_m']:.1f} mm"
            if r.get("plant_spacing_m"):
                line += ", spacing " + ", ".join(f"{1e3 * s:.0f}" for s in r["plant_spacing_m"])
                line += " mm"
            if "timing_ms" in r:
                line += f", {r['timing_ms']['median']:.2f} ms median"
            if r.get("message"):
                line += f" ({r['message']})"
            print(line)
            for w in r.get("warnings", []):
                print(f"  warning: {w}", file=sys.stderr)
    return 1 if failed else 0


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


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

    plan = sub.add_parser("plan", help="order laser targets for a frame (Xiong 2017 planning)")
    plan.add_argument("--rig", required=True, help="rig TOML file with [[gimbal]] and [laser]")
    source = plan.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--targets",
        nargs="+",
        metavar="CSV",
        help="CSV file(s) with columns x_m,y_m (machine frame); one plan each",
    )
    source.add_argument(
        "--random",
        type=_positive_int,
        metavar="N",
        help="draw N targets uniformly over the reachable area",
    )
    plan.add_argument(
        "--instances",
        type=_positive_int,
        default=1,
        metavar="K",
        help="with --random: K independent seeded instances",
    )
    plan.add_argument(
        "--method", choices=["random", "follow-x", "segmentation", "best"], default="segmentation"
    )
    plan.add_argument(
        "--gimbals",
        type=int,
        choices=[1, 2],
        default=2,
        help="treat with the first gimbal only, or both in parallel",
    )
    plan.add_argument("--seed", type=int, default=0)
    plan.add_argument(
        "--split-axis",
        choices=["x", "y"],
        default="y",
        help="machine axis of the paper's x (default y, the image's long side)",
    )
    plan.add_argument("--direction", choices=["alternate", "same"], default="alternate")
    plan.add_argument("--size-is", choices=["targets", "blocks"], default="targets")
    plan.add_argument("--objective", choices=["angle", "time"], default="angle")
    plan.add_argument("--allocation", choices=["makespan", "position"], default="makespan")
    plan.add_argument(
        "--kicks", type=_positive_int, default=None, help="perturbation rounds of --method best"
    )
    plan.add_argument(
        "--skip-unreachable",
        action="store_true",
        help="plan the reachable targets and list the others instead of failing",
    )
    plan.add_argument("--json", action="store_true")
    plan.set_defaults(func=_cmd_plan)

    det = sub.add_parser("detect", help="run the rig's vision pipeline on images")
    det.add_argument("--rig", required=True, help="rig TOML file with [camera] and [vision]")
    det.add_argument("images", nargs="+", metavar="IMAGE", help="images, processed in order")
    det.add_argument("--json", action="store_true")
    det.add_argument("--overlay", metavar="DIR", help="write images with the detections drawn")
    det.add_argument("--masks", metavar="DIR", help="write plant masks (PNG, 255 = plant)")
    det.add_argument(
        "--repeat",
        type=_positive_int,
        default=1,
        metavar="N",
        help="time the pipeline N times per image (adds timing_ms)",
    )
    det.set_defaults(func=_cmd_detect)

    opt = sub.add_parser(
        "optimise",
        help="solve a rig's design problem (exit 1 if the solve did not converge)",
    )
    opt.add_argument("rig", help="rig TOML file; its problems are in <rig>.problems.toml")
    opt.add_argument("--problem", help="problem name (see --list)")
    opt.add_argument("--list", action="store_true", help="list the rig's design problems")
    opt.add_argument("--solver", choices=["al", "ipopt"], default="al")
    opt.add_argument("--json", metavar="OUT", help="write the report as JSON to OUT (- = stdout)")
    opt.add_argument("--plots", metavar="DIR", help="write history and scan plots to DIR")
    opt.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="override a problem parameter, unit suffix as in rig files (repeatable)",
    )
    opt.set_defaults(func=_cmd_optimise)

    demo = sub.add_parser("demo", help="the main job: reports and figures of the built-in rigs")
    demo.add_argument("--out", default="out", help="output folder (default: out)")
    demo.add_argument("--rig", action="append", help="rig file (repeatable; default: rigs/*.toml)")
    demo.add_argument(
        "--no-design", action="store_true", help="skip the design problems (rig reports only)"
    )
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `wdopt` command; return its exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _enable_x64()
    from wdopt.design.problem import ProblemError
    from wdopt.design.report import ReportError
    from wdopt.plan.targets import TargetsError

    try:
        return int(args.func(args))
    except (rigs.RigError, ReportError, CliError, TargetsError, ProblemError) as exc:
        print(f"wdopt: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 1


if __name__ == "__main__":
    sys.exit(main())
