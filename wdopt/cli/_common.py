"""What the verbs share: the user-facing error, JSON output and the JAX set-up."""

from __future__ import annotations

import json
import sys
from typing import Any

# Errors that mean bad input (exit 2), as (module, class). Named, not imported: importing them
# would import JAX before parsing. An error whose module this run never imported cannot have been
# raised, so :func:`user_error_types` looks only in ``sys.modules``.
_INPUT_ERRORS = (
    ("wdopt.rigs", "RigError"),
    ("wdopt.report.rig", "ReportError"),
    ("wdopt.design.problem", "ProblemError"),
    ("wdopt.plan.targets", "TargetsError"),
    ("wdopt.sweep.study", "StudyError"),
    ("wdopt.vision.separators", "SeparatorUnavailableError"),
)


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


def user_error_types() -> tuple[type[Exception], ...]:
    """Return the exception types that mean bad input, among the modules imported so far."""
    found: list[type[Exception]] = [CliError]
    for module, name in _INPUT_ERRORS:
        if module in sys.modules:
            found.append(getattr(sys.modules[module], name))
    return tuple(found)


def start_jax(*, compiles: bool = True) -> None:
    """Set JAX up for a verb, before its first JAX use: float64, and the compilation cache.

    Design reports and solvers need float64 (round trips to 1e-9 px, finite-difference checks).
    Verbs that compile read and write the persistent cache (:mod:`wdopt._jax_cache`).
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    if compiles:
        from wdopt import _jax_cache

        _jax_cache.enable()


def print_json(data: Any) -> None:
    """Write ``data`` to stdout as indented JSON (no NaN or infinity)."""
    json.dump(data, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")
