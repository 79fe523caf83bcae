"""The laser gimbal of Xiong et al. 2017, for the tests that reproduce the paper's numbers.

Xiong Y., Ge Y., Liang Y., Blackmore S. (2017) "Development of a prototype robot and fast
path-planning algorithm for static laser weeding", Computers and Electronics in Agriculture,
sec. 2.4.1 and 3.1.2 (seed text ../shared/seeds/001_67b52c3873d14516.txt): two Dynamixel MX-64
servos, rated resolution 0.088 deg, 330 deg/s at 0.9 N m load; the laser rotation centre 320 mm
above the ground and above the centre of its 200 mm (x) by 300 mm (y) coverage area. No
acceleration limit (the paper's route times ignore acceleration).

Shared code holds no paper data; the rig file rigs/xiong2017_laser.toml carries the same numbers
for the package itself.
"""

import math
from typing import Any

from wdopt.models.gimbal import Gimbal

XIONG2017_GIMBAL = {
    "height_m": 0.320,
    "step_rad": math.radians(0.088),
    "speed_rad_per_s": math.radians(330.0),
    "reach_x_min_m": -0.100,
    "reach_x_max_m": 0.100,
    "reach_y_min_m": -0.150,
    "reach_y_max_m": 0.150,
}


def xiong2017_gimbal(**changes: Any) -> Gimbal:
    """Return the paper's gimbal, centred on the machine origin, with any fields changed."""
    return Gimbal(**{**XIONG2017_GIMBAL, **changes})
