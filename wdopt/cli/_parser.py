"""The argument parser of the `wdopt` command: the verb tree and argument types, nothing else.

Each verb's handler is the ``run``-style function of its module (:mod:`.rig`, :mod:`.plan`, ...);
those modules import their heavy dependencies inside the handler, so building the parser is cheap.
"""

from __future__ import annotations

import argparse

from . import demo, detect, optimise, plan, rig, run, sweep, train_segmenter, trial

_EPILOG = (
    "Compiled JAX programs are cached in $WDOPT_CACHE_DIR/jax (default "
    "$XDG_CACHE_HOME/wdopt/jax or ~/.cache/wdopt/jax), so a second run skips compilation."
)


def positive_int(text: str) -> int:
    """Parse a whole number >= 1 (argparse type)."""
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
        prog="wdopt",
        description="Design, study and run vision-guided weeding machines.",
        epilog=_EPILOG,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_rig(sub)
    _add_plan(sub)
    _add_detect(sub)
    _add_optimise(sub)
    _add_demo(sub)
    _add_run(sub)
    _add_trial(sub)
    _add_sweep(sub)
    _add_train_segmenter(sub)
    return parser


def _add_rig(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rig", help="inspect rig files")
    rig_sub = p.add_subparsers(dest="rig_command", required=True, metavar="ACTION")
    show = rig_sub.add_parser("show", help="print a rig as loaded, in SI")
    show.add_argument("path", help="rig TOML file")
    show.add_argument("--json", action="store_true", help="JSON in SI instead of a table")
    show.set_defaults(func=rig.show)
    rep = rig_sub.add_parser("report", help="print a rig's derived design quantities")
    rep.add_argument("path", help="rig TOML file")
    rep.add_argument("--json", action="store_true", help="JSON in SI instead of a table")
    rep.set_defaults(func=rig.report)


def _add_plan(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="order laser targets for a frame (Xiong 2017 planning)")
    p.add_argument("--rig", required=True, help="rig TOML file with [[gimbal]] and [laser]")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--targets",
        nargs="+",
        metavar="CSV",
        help="CSV file(s) with columns x_m,y_m (machine frame); one plan each",
    )
    source.add_argument(
        "--random",
        type=positive_int,
        metavar="N",
        help="draw N targets uniformly over the reachable area",
    )
    p.add_argument(
        "--instances",
        type=positive_int,
        default=1,
        metavar="K",
        help="with --random: K independent seeded instances",
    )
    p.add_argument(
        "--method", choices=["random", "follow-x", "segmentation", "best"], default="segmentation"
    )
    p.add_argument(
        "--gimbals",
        type=int,
        choices=[1, 2],
        default=2,
        help="treat with the first gimbal only, or both in parallel",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--split-axis",
        choices=["x", "y"],
        default="y",
        help="machine axis of the paper's x (default y, the image's long side)",
    )
    p.add_argument("--direction", choices=["alternate", "same"], default="alternate")
    p.add_argument("--size-is", choices=["targets", "blocks"], default="targets")
    p.add_argument("--objective", choices=["angle", "time"], default="angle")
    p.add_argument("--allocation", choices=["makespan", "position"], default="makespan")
    p.add_argument(
        "--kicks", type=positive_int, default=None, help="perturbation rounds of --method best"
    )
    p.add_argument(
        "--skip-unreachable",
        action="store_true",
        help="plan the reachable targets and list the others instead of failing",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=plan.run)


def _add_detect(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("detect", help="run the rig's vision pipeline on images")
    p.add_argument("--rig", required=True, help="rig TOML file with [camera] and [vision]")
    p.add_argument("images", nargs="+", metavar="IMAGE", help="images, processed in order")
    p.add_argument("--json", action="store_true")
    p.add_argument("--overlay", metavar="DIR", help="write images with the detections drawn")
    p.add_argument("--masks", metavar="DIR", help="write plant masks (PNG, 255 = plant)")
    p.add_argument(
        "--class-masks",
        metavar="DIR",
        help="write class masks (PNG, same size: 0 soil, 1 weed, 2 crop) by the rig's separator",
    )
    p.add_argument(
        "--separator",
        metavar="NAME",
        help="crop/weed separator instead of the rig's: xiong2017, zhang2025 or learned",
    )
    p.add_argument(
        "--repeat",
        type=positive_int,
        default=1,
        metavar="N",
        help="time the pipeline N times per image (adds timing_ms)",
    )
    p.set_defaults(func=detect.run)


def _add_optimise(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "optimise",
        help="solve a rig's design problem (exit 1 if the solve did not converge)",
    )
    p.add_argument("rig", help="rig TOML file; its problems are in <rig>.problems.toml")
    p.add_argument("--problem", help="problem name (see --list)")
    p.add_argument("--list", action="store_true", help="list the rig's design problems")
    p.add_argument("--solver", choices=["al", "ipopt"], default="al")
    p.add_argument("--json", metavar="OUT", help="write the report as JSON to OUT (- = stdout)")
    p.add_argument("--plots", metavar="DIR", help="write history and scan plots to DIR")
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="override a problem parameter, unit suffix as in rig files (repeatable)",
    )
    p.set_defaults(func=optimise.run)


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job: reports and figures of the built-in rigs")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--rig", action="append", help="rig file (repeatable; default: rigs/*.toml)")
    p.add_argument(
        "--no-design", action="store_true", help="skip the design problems (rig reports only)"
    )
    p.add_argument("--no-learned", action="store_true",
                   help="skip the learned-vs-classical crop/weed separators on carrotweed "
                   "photos (the first run trains the default segmenter into the user's cache)",
                   )  # fmt: skip
    p.set_defaults(func=demo.run)


def positive_float(text: str) -> float:
    """Parse a finite number > 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0.0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a rig's controller (simulated or on hardware)")
    p.add_argument("--rig", required=True, help="rig TOML file")
    p.add_argument(
        "--source",
        default="sim",
        metavar="SRC",
        help="frames from sim[:SEED] (a simulated field), folder:DIR (images + timestamps.csv), "
        "video:FILE or camera:N (default: sim)",
    )
    p.add_argument("--serial", metavar="PORT", help="drive the microcontroller on this port")
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--duration", type=positive_float, metavar="S", help="seconds to run")
    stop.add_argument("--distance", type=positive_float, metavar="M", help="metres to travel")
    p.add_argument("--log", metavar="FILE", help="write the run log (JSON lines) here")
    p.add_argument("--realtime", action="store_true", help="pace a simulation to the wall clock")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    p.set_defaults(func=run.run)
    r = sub.add_parser("replay", help="run a run log again through the same controller")
    r.add_argument("log", help="run log written by wdopt run --log")
    r.add_argument("--rig", help="rig file (default: the one the log names)")
    r.add_argument(
        "--run",
        type=positive_int,
        metavar="N",
        help="the Nth run of a log several runs appended to (default: the last)",
    )
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=run.replay)


def _add_trial(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trial", help="simulated field trials of a rig: the papers' outcomes")
    p.add_argument("--rig", required=True, help="rig TOML file")
    p.add_argument("--trials", type=positive_int, default=3, metavar="N",
                   help="trials per speed (default 3)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="first seed; trial i uses S + i at every speed (default 0)")  # fmt: skip
    p.add_argument("--speed", type=positive_float, nargs="+", metavar="V",
                   help="forward speeds, m/s (default: the rig's travel speed)")  # fmt: skip
    p.add_argument("--length", type=positive_float, metavar="M",
                   help="row length of the test area, metres (default 10)")  # fmt: skip
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="a trial option (wdopt.trial.TrialOptions field, SI), repeatable: "
                   "weeds_per_m2=40, gap_rate=0.05, height_vibration_m=0.01 ...")  # fmt: skip
    p.add_argument("--json", metavar="OUT", help="write the report as JSON here ('-': stdout)")
    p.add_argument("--plots", metavar="DIR", help="write a figure of each speed's first trial")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=trial.run)


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a batch study (a study file), or `sweep show DIR` to read one back",
        description="wdopt sweep STUDY.toml [--out DIR] [--resume] [--workers N | --dask ADDR]; "
        "wdopt sweep show DIR [--plots DIR] [--json]",
    )
    p.add_argument("study", metavar="STUDY.toml|show", help="the study file, or `show`")
    p.add_argument("dir", nargs="?", metavar="DIR", help="with `show`: the results folder")
    p.add_argument("--out", metavar="DIR", help="results folder (default out/<study name>)")
    p.add_argument("--resume", action="store_true",
                   help="finish the study in --out from its last completed chunk")  # fmt: skip
    engine = p.add_mutually_exclusive_group()
    engine.add_argument("--workers", type=positive_int, metavar="N",
                        help="run the chunks on a local Dask cluster of N processes")  # fmt: skip
    engine.add_argument("--dask", metavar="ADDR",
                        help="run the chunks on the Dask scheduler at ADDR")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--plots", metavar="DIR", help="show: write the plots here (default DIR/plots)")
    p.add_argument("--no-plots", action="store_true", help="show: summary only")
    p.add_argument("--json", action="store_true", help="show: the summary as JSON")
    p.set_defaults(func=sweep.run)


def _add_train_segmenter(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train-segmenter",
        help="train the learned crop/weed segmenter on labelled images",
        description="Train the learned segmenter (wdopt.vision.learned) on a carrotweed folder "
        "(images/*.png BGR, class_masks/*.png 0 soil / 1 weed / 2 crop: a natural-colour model) "
        "or a cwfid folder (images/, masks/, annotations/: a false-colour R/NIR/R model); write "
        "MODEL, MODEL.json (its config) and MODEL.curve.png (the learning curve). The default "
        "model lives in $WDOPT_CACHE_DIR/segmenter/carrotweed.pt.",
    )
    p.add_argument("--data", required=True, metavar="DIR",
                   help="a carrotweed or cwfid folder (found by its layout)")  # fmt: skip
    p.add_argument("--out", required=True, metavar="MODEL", help="weights file to write (.pt)")
    p.add_argument("--epochs", type=positive_int, default=60,
                   help="epochs of --steps-per-epoch batches (default 60: ~6 min on one CPU "
                   "core, the default model's length)")  # fmt: skip
    p.add_argument("--threads", type=positive_int, default=1,
                   help="torch CPU threads (default 1: on a busy 2-core machine more threads "
                   "stall on each other)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same model)")
    p.add_argument("--width", type=positive_int, default=8,
                   help="UNet first-level channels (default 8)")  # fmt: skip
    p.add_argument("--steps-per-epoch", type=positive_int, default=20,
                   help="batches of 8 crops per epoch (default 20)")  # fmt: skip
    p.add_argument("--balanced", action="store_true",
                   help="class-balanced crops (each centred on a pixel of a class drawn "
                   "uniformly): for sets with a rare class, like cwfid's carrots")  # fmt: skip
    p.add_argument("--crop-px", type=positive_int, default=128,
                   help="side of the training crops at network resolution (half the frame's "
                   "pixels; default 128)")  # fmt: skip
    p.add_argument("--folds-out", metavar="DIR",
                   help="hold out one image fold (listed in DIR/fold0.txt) and score it "
                   "after each epoch")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=train_segmenter.run)
