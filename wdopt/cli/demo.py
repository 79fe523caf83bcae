"""``wdopt demo``: the main job, reports, figures and design solves of the built-in rigs."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import CliError, start_jax


def run(args: argparse.Namespace) -> int:
    """Validate every rig, then write the demo outputs to ``args.out``."""
    start_jax()
    from wdopt import demo, rigs

    paths = [Path(p) for p in args.rig] if args.rig else rigs.builtin_rig_paths()
    if not paths:
        raise CliError("no rig files found in rigs/; pass --rig PATH")
    loaded = [rigs.load(p) for p in paths]  # validate every rig before writing anything
    demo.run(
        loaded, Path(args.out), echo=print, design=not args.no_design, learned=not args.no_learned
    )
    return 0
