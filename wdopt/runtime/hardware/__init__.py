"""Hardware sensors and actuators: every device protocol over one serial link to the
microcontroller (:mod:`wdopt.runtime.serial`), beside the simulated ones (STYLE.md section 9).

:class:`SerialBus` owns the link and its set-point channels; each device sends set-points without
waiting, reads back an open-loop estimate (its simulated twin driven by what the microcontroller
acknowledged) or the microcontroller's encoder stream, and answers with an Ack that is the link's
verdict so far (see :mod:`._bus`). ``hardware_devices_for(rig, port_or_link, clock)`` builds the
set a rig's data calls for; ``safe_setpoints(rig)`` is what its microcontroller holds when safe.
"""

from wdopt.runtime.hardware._bus import BusStats as BusStats
from wdopt.runtime.hardware._bus import SerialBus as SerialBus
from wdopt.runtime.hardware._gimbal_laser import LINK_LOST as LINK_LOST
from wdopt.runtime.hardware._gimbal_laser import HardwareGimbal as HardwareGimbal
from wdopt.runtime.hardware._gimbal_laser import HardwareLaser as HardwareLaser
from wdopt.runtime.hardware._motion import ODOMETRY_MAX_AGE_S as ODOMETRY_MAX_AGE_S
from wdopt.runtime.hardware._motion import HardwareOdometry as HardwareOdometry
from wdopt.runtime.hardware._motion import HardwarePlatform as HardwarePlatform
from wdopt.runtime.hardware._motors import PHASE_FREE as PHASE_FREE
from wdopt.runtime.hardware._motors import HardwareDiscs as HardwareDiscs
from wdopt.runtime.hardware._motors import HardwareHitch as HardwareHitch
from wdopt.runtime.hardware._motors import HardwareTineMotor as HardwareTineMotor
from wdopt.runtime.hardware._rig import HardwareDevices as HardwareDevices
from wdopt.runtime.hardware._rig import hardware_devices_for as hardware_devices_for
from wdopt.runtime.hardware._rig import safe_setpoints as safe_setpoints

__all__ = [
    "LINK_LOST",
    "ODOMETRY_MAX_AGE_S",
    "PHASE_FREE",
    "BusStats",
    "HardwareDevices",
    "HardwareDiscs",
    "HardwareGimbal",
    "HardwareHitch",
    "HardwareLaser",
    "HardwareOdometry",
    "HardwarePlatform",
    "HardwareTineMotor",
    "SerialBus",
    "hardware_devices_for",
    "safe_setpoints",
]
