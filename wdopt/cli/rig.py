"""``wdopt rig show`` and ``wdopt rig report``: a rig file as loaded, and its design quantities."""

from __future__ import annotations

import argparse
from typing import Any

from ._common import print_json, start_jax
from ._format import table


def _read_rig(path: str) -> dict[str, Any]:
    # TEMPORARY stand-in for `wdopt.rigs.read(path)` (the JAX-free loader being added on another
    # branch): replace the body with `return rigs.read(path)` at merge. It imports JAX today.
    start_jax(compiles=False)
    from wdopt import rigs

    return rigs.to_si_dict(rigs.load(path))


def show(args: argparse.Namespace) -> int:
    """Print the rig file ``args.path`` as loaded: SI JSON, or a table in engineering units."""
    data = _read_rig(args.path)
    if args.json:
        print_json(data)
    else:
        print(table(data))
    return 0


def report(args: argparse.Namespace) -> int:
    """Print the derived design quantities of the rig file ``args.path``."""
    start_jax()
    from wdopt import rigs
    from wdopt.design import report

    data = report.rig_report(rigs.load(args.path))
    if args.json:
        print_json(data)
    else:
        print(table(data))
    return 0
