"""Design problems that live with the rigs: builders, and the ``<rig>.problems.toml`` files.

A rig's problems sit beside it, ``rigs/li2015_intrarow.problems.toml`` for
``rigs/li2015_intrarow.toml``. Each table names a builder (:data:`BUILDERS`), its variables with
bounds, and optionally parameters (unit suffixes as in rig files), options and discrete choices
to enumerate. See :mod:`wdopt.design.problems._files` for the format.
"""

from __future__ import annotations

from wdopt.design.problems._builder import Builder as Builder
from wdopt.design.problems._files import BUILDERS as BUILDERS
from wdopt.design.problems._files import ProblemFileError as ProblemFileError
from wdopt.design.problems._files import ProblemSpec as ProblemSpec
from wdopt.design.problems._files import build_problem as build_problem
from wdopt.design.problems._files import load_problem_file as load_problem_file
from wdopt.design.problems._files import problem_file_for as problem_file_for
