"""What a designer reads: rig reports, solve reports and their figures.

``rig`` (derived design quantities of a rig: `wdopt rig report`), ``solve`` (the report of a
design solve, its text form and plots), ``figures`` (a rig's camera footprint, tool path and
gimbal resolution map), ``claims`` (the papers' numbers beside ours). Everything here presents
numbers the models and solvers compute.

The names are imported on first use (PEP 562), as in :mod:`wdopt.rigs`: ``rig_report`` needs
neither the design engine (CasADi) that ``solve`` imports nor matplotlib, and `wdopt rig report`
should not pay for them at start-up.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from wdopt.report.figures import save_rig_figure as save_rig_figure
    from wdopt.report.rig import ReportError as ReportError
    from wdopt.report.rig import rig_report as rig_report
    from wdopt.report.solve import format_report as format_report
    from wdopt.report.solve import jsonable as jsonable
    from wdopt.report.solve import outcome_report as outcome_report
    from wdopt.report.solve import plots as plots
    from wdopt.report.solve import write_outcome as write_outcome

_LAZY = {
    "save_rig_figure": "figures",
    "ReportError": "rig",
    "rig_report": "rig",
    "format_report": "solve",
    "jsonable": "solve",
    "outcome_report": "solve",
    "plots": "solve",
    "write_outcome": "solve",
}

__all__ = list(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f"wdopt.report.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'wdopt.report' has no attribute {name!r}")
