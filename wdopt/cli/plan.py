"""``wdopt plan``: order laser targets and split them between the rig's gimbals."""

from __future__ import annotations

import argparse

from ._common import CliError, print_json, start_jax
from ._format import plan_lines


def run(args: argparse.Namespace) -> int:
    """Plan each targets file, or each random instance, after validating all of them."""
    start_jax()
    import numpy as np

    from wdopt import rigs
    from wdopt.plan import allocation, planner, targets

    rig = rigs.load(args.rig)
    if not rig.gimbals:
        raise CliError(f"{args.rig}: the rig has no [[gimbal]] section to plan for")
    if rig.laser is None:
        raise CliError(f"{args.rig}: the rig has no [laser] section (dwell per target)")
    if args.gimbals > len(rig.gimbals):
        raise CliError(f"--gimbals {args.gimbals}: {args.rig} has {len(rig.gimbals)} gimbal(s)")
    gimbals = list(rig.gimbals[: args.gimbals])
    names = [g.name or f"gimbal {i + 1}" for i, g in enumerate(gimbals)]
    settings = planner.Settings(
        split_axis=args.split_axis,
        direction=args.direction,
        size_is=args.size_is,
        objective=args.objective,
        seed=args.seed,
        kicks=args.kicks if args.kicks is not None else planner.Settings().kicks,
    )
    frames: list[tuple[str, np.ndarray, np.ndarray | None]] = []  # source, targets, file lines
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
        print_json(results if len(results) > 1 else results[0])
    else:
        for line in plan_lines(results):
            print(line)
    return 0
