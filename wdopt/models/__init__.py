"""Differentiable JAX models shared by design, studies and runtime: one concept per file.

``camera`` (pinhole over flat ground), ``li2015`` (Li 2015's special forms of that camera),
``blade`` (rotating tines and C-blades on a trochoid), ``gimbal`` (2-DOF laser gimbal ground
resolution) and ``path_cost`` (route angle and time). The parameter classes are re-exported here
too; their numeric fields are float JAX arrays from construction on.
"""

from wdopt.models import _li2015 as li2015  # noqa: F401 (the public name of a private module)
from wdopt.models import blade as blade
from wdopt.models import camera as camera
from wdopt.models import gimbal as gimbal
from wdopt.models import path_cost as path_cost
from wdopt.models.blade import CutoutDisc as CutoutDisc
from wdopt.models.blade import TineRotor as TineRotor
from wdopt.models.blade import ToolDrive as ToolDrive
from wdopt.models.camera import PinholeCamera as PinholeCamera
from wdopt.models.gimbal import Gimbal as Gimbal
