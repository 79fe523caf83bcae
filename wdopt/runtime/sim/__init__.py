"""Simulated sensors and actuators on an injected clock: they model the device's limits, record
every command with its time, and can be told to fail (STYLE.md section 9).

``devices_for(rig, clock, seed)`` builds the set a rig's data calls for.
"""

from wdopt.runtime.sim._base import CommandRecord as CommandRecord
from wdopt.runtime.sim._base import SimActuator as SimActuator
from wdopt.runtime.sim._gimbal import SimGimbal as SimGimbal
from wdopt.runtime.sim._gimbal import quantise_angles as quantise_angles
from wdopt.runtime.sim._laser_platform import SimLaser as SimLaser
from wdopt.runtime.sim._laser_platform import SimPlatform as SimPlatform
from wdopt.runtime.sim._motors import SimDiscs as SimDiscs
from wdopt.runtime.sim._motors import SimHitch as SimHitch
from wdopt.runtime.sim._motors import SimTineMotor as SimTineMotor
from wdopt.runtime.sim._odometry import FAULTS as ODOMETRY_FAULTS
from wdopt.runtime.sim._odometry import SimOdometry as SimOdometry
from wdopt.runtime.sim._rig import SimDevices as SimDevices
from wdopt.runtime.sim._rig import devices_for as devices_for

__all__ = [
    "ODOMETRY_FAULTS",
    "CommandRecord",
    "SimActuator",
    "SimDevices",
    "SimDiscs",
    "SimGimbal",
    "SimHitch",
    "SimLaser",
    "SimOdometry",
    "SimPlatform",
    "SimTineMotor",
    "devices_for",
    "quantise_angles",
]
