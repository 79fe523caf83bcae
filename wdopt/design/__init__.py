"""The design engine: problems over rig paths, constrained solvers, sensitivities, enumeration.

``problem`` (variables by rig path, constraints as JAX functions of the rig), ``al`` (augmented
Lagrangian on optimistix, vmappable), ``ipopt`` (the same problem through CasADi/IPOPT, the
cross-check), ``solution`` (what a solve returns), ``sensitivity`` (d optimum / d parameter by
implicit differentiation of the KKT conditions), ``optimise`` (discrete choices enumerated around
the continuous solve), ``problems`` (the builders and the rigs' problem files). Reports and
figures of a solve live in :mod:`wdopt.report`.
"""

from __future__ import annotations

from wdopt.design.al import ALSettings as ALSettings
from wdopt.design.al import solve as solve
from wdopt.design.al import solve_batch as solve_batch
from wdopt.design.ipopt import solve_ipopt as solve_ipopt
from wdopt.design.optimise import SOLVERS as SOLVERS
from wdopt.design.optimise import Outcome as Outcome
from wdopt.design.optimise import optimise as optimise
from wdopt.design.problem import Compiled as Compiled
from wdopt.design.problem import Constraint as Constraint
from wdopt.design.problem import Problem as Problem
from wdopt.design.problem import ProblemError as ProblemError
from wdopt.design.problem import Variable as Variable
from wdopt.design.problem import apply_variables as apply_variables
from wdopt.design.problem import compile_problem as compile_problem
from wdopt.design.problem import initial_values_si as initial_values_si
from wdopt.design.sensitivity import Sensitivity as Sensitivity
from wdopt.design.sensitivity import sensitivities as sensitivities
from wdopt.design.solution import STATUS as STATUS
from wdopt.design.solution import Solution as Solution
