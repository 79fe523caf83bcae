"""What a designer reads: rig reports, solve reports and their figures.

``rig`` (derived design quantities of a rig: `wdopt rig report`), ``solve`` (the report of a
design solve, its text form and plots), ``figures`` (a rig's camera footprint, tool path and
gimbal resolution map). Everything here presents numbers the models and solvers compute.
"""

from __future__ import annotations

from wdopt.report.figures import save_rig_figure as save_rig_figure
from wdopt.report.rig import ReportError as ReportError
from wdopt.report.rig import rig_report as rig_report
from wdopt.report.solve import format_report as format_report
from wdopt.report.solve import jsonable as jsonable
from wdopt.report.solve import outcome_report as outcome_report
from wdopt.report.solve import plots as plots
from wdopt.report.solve import write_outcome as write_outcome
