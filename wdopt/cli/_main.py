"""The `wdopt` entry point: parse, run the verb, map errors to exit statuses."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from ._common import user_error_types
from ._parser import build_parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `wdopt` command; return its exit status (0 ok, 1 a run failed, 2 bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except BrokenPipeError:
        return 1
    except Exception as exc:
        if not isinstance(exc, user_error_types()):
            raise
        print(f"wdopt: error: {exc}", file=sys.stderr)
        return 2
