"""``wdopt rig show`` and ``wdopt rig report``: a rig file as loaded, and its design quantities."""

from __future__ import annotations

import argparse

from ._common import print_json, start_jax
from ._format import table


def show(args: argparse.Namespace) -> int:
    """Print the rig file ``args.path`` as validated: SI JSON, or a table in engineering units.

    Reads with :func:`wdopt.rigs.read`, which validates as fully as a load and imports no JAX.
    """
    from wdopt import rigs

    data = rigs.read(args.path)
    if args.json:
        print_json(data)
    else:
        print(table(data))
    return 0


def report(args: argparse.Namespace) -> int:
    """Print the derived design quantities of the rig file ``args.path``."""
    start_jax()
    from wdopt import rigs
    from wdopt.report import rig_report

    data = rig_report(rigs.load(args.path))
    if args.json:
        print_json(data)
    else:
        print(table(data))
    return 0
