"""Differentiable JAX models shared by design, studies and runtime: one concept per file.

``camera`` (pinhole over flat ground), ``blade`` (rotating tines and C-blades on a trochoid),
``gimbal`` (2-DOF laser gimbal ground resolution) and ``path_cost`` (route angle and time).
"""

from wdopt.models import blade as blade
from wdopt.models import camera as camera
from wdopt.models import gimbal as gimbal
from wdopt.models import path_cost as path_cost
