"""Expected outcomes of the weeding tools over a stochastic field, differentiable in the design.

Zhang 2025's tine rotor: E[P_C] (weed control) and E[P_D] (seedling damage), eq. (30), under
its controller's spin law (:func:`expected_tine_outcome`). Li 2015's cut-out disc: the
probability that a crop's stem stays clear of the disc's solid part as the disc passes it, given
the crop position error (:func:`cut_probability`; in tail form :func:`log_miss_probability`),
which the camera pose sets (:func:`crop_position_sigma_m`).

The tine outcome is a deterministic quadrature over the row (Gauss-Legendre over the crop
interval, a fixed weed grid, the stem's offset law in closed form), the disc's cut probability a
Monte Carlo average over fixed normal draws from a given key, both through the control law and
the kinematics of :mod:`wdopt.models.blade`; what each approximates is stated in its private
module's docstring (``_outcome_tines``, ``_outcome_disc``, ``_outcome_position``).
:func:`row_stats_from_trial` maps a simulated trial's options to the statistics.
"""

from ._outcome_disc import DiscPass as DiscPass
from ._outcome_disc import clear_extents_m as clear_extents_m
from ._outcome_disc import cut_probability as cut_probability
from ._outcome_disc import log_miss_probability as log_miss_probability
from ._outcome_disc import pass_clearance_m as pass_clearance_m
from ._outcome_field import RowStats as RowStats
from ._outcome_position import PositionNoise as PositionNoise
from ._outcome_position import crop_position_sigma_m as crop_position_sigma_m
from ._outcome_position import row_stats_from_trial as row_stats_from_trial
from ._outcome_tines import SpinLaw as SpinLaw
from ._outcome_tines import expected_tine_outcome as expected_tine_outcome
from ._outcome_tines import spin_law_of as spin_law_of
from ._outcome_tines import synchronous_spin as synchronous_spin
