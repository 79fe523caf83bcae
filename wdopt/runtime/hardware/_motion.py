"""Hardware odometry and stop-and-go platform: both read the microcontroller's encoder stream.

The microcontroller sends ``ODO,<distance_m>,<speed_m_per_s>`` lines on its own (every 10 ms in
the emulator); the bus keeps the last one, its distance continued across reboots. A reading
older than ``max_age_s`` is not trusted: the odometry reports it not ok, and the platform's
motion is then unknown, which stops a step and the laser (``is_stopped`` is False).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from wdopt.runtime.devices import Ack, OdometryReading
from wdopt.runtime.hardware._bus import SerialBus
from wdopt.runtime.serial.emulator import PLATFORM_STEP

if TYPE_CHECKING:
    from wdopt.rigs import Rig

ODOMETRY_MAX_AGE_S = 0.1
"""Oldest encoder reading trusted, seconds: ten periods of the 10 ms stream (our choice), well
under the link's 250 ms down time and the 0.5 s odometry stall check of the seed rigs."""

STOPPED_SPEED_M_PER_S = 1e-6
"""Below this reported speed the platform stands still (the encoder's own zero)."""


class HardwareOdometry:
    """The microcontroller's encoder: the last ODO line the bus received.

    Args:
        bus: the serial bus.
        max_age_s: a reading older than this is reported not ok, seconds (> 0).

    Attributes:
        reads: number of readings taken.
    """

    def __init__(self, bus: SerialBus, *, max_age_s: float = ODOMETRY_MAX_AGE_S) -> None:
        if not (math.isfinite(max_age_s) and max_age_s > 0.0):
            raise ValueError(f"HardwareOdometry: max_age_s must be > 0 s, got {max_age_s}")
        self._bus = bus
        self.max_age_s = float(max_age_s)
        self.reads = 0

    def read(self) -> OdometryReading:
        """Return the last reading, stamped with the host clock when it arrived (not now).

        Not ok when none came yet, when it is older than ``max_age_s`` or not finite.
        """
        self.reads += 1
        now = self._bus.clock.now_s()
        odo = self._bus.last_odometry
        if odo is None:
            return OdometryReading(now, math.nan, math.nan, ok=False, fault="no odometry yet")
        d, v = odo.distance_m, odo.speed_m_per_s
        if not (math.isfinite(d) and math.isfinite(v)):
            return OdometryReading(odo.t_s, d, v, ok=False, fault="non-finite reading")
        age = now - odo.t_s
        if age > self.max_age_s:
            fault = f"odometry {age:.3f} s old, more than max_age_s {self.max_age_s} s"
            return OdometryReading(odo.t_s, d, v, ok=False, fault=fault)
        return OdometryReading(odo.t_s, d, v)


class HardwarePlatform:
    """A stop-and-go platform: set-point ``platform_step`` (a step length, m; 0 stops it).

    Each step is sent (an event: the same length twice is two steps). Motion comes from the
    encoder stream: the platform is stopped when no step is in flight, an encoder reading came
    after the last step's acknowledgement, and the last reading is fresh and says speed 0.

    Args:
        bus: the serial bus.
        step_m: the default step length, metres (> 0).
        max_age_s: encoder readings older than this leave the motion unknown, seconds.
    """

    CHANNEL = PLATFORM_STEP

    def __init__(
        self, bus: SerialBus, *, step_m: float, max_age_s: float = ODOMETRY_MAX_AGE_S
    ) -> None:
        if not (math.isfinite(step_m) and step_m > 0.0):
            raise ValueError(f"HardwarePlatform: step_m must be > 0 m, got {step_m}")
        self._bus = bus
        self.step_m = float(step_m)
        self.max_age_s = float(max_age_s)
        bus.register(self.CHANNEL, 0.0, event=True)

    @classmethod
    def from_rig(cls, bus: SerialBus, rig: Rig) -> HardwarePlatform:
        """Return the platform of ``rig.platform`` (its step length)."""
        if rig.platform is None:
            raise ValueError(f"HardwarePlatform.from_rig: rig {rig.name!r} has no [platform]")
        return cls(bus, step_m=float(rig.platform.step_m))

    def _motion(self) -> str:
        """Return "" when stopped, else why the platform is not known to be stopped."""
        b = self._bus
        if b.is_pending(self.CHANNEL):
            return "platform moving"  # a step in flight
        if b.acked(self.CHANNEL) > 0.0 and b.acked_since_odometry(self.CHANNEL):
            return "platform moving"  # started; no encoder reading since
        odo = b.last_odometry
        if odo is None or b.clock.now_s() - odo.t_s > self.max_age_s:
            return "platform motion unknown: no fresh odometry"
        if not abs(odo.speed_m_per_s) < STOPPED_SPEED_M_PER_S:  # NaN is moving too
            return "platform moving"
        return ""

    def step(self, length_m: float | None = None) -> Ack:
        length = self.step_m if length_m is None else float(length_m)
        if not (math.isfinite(length) and length > 0.0):
            return Ack(False, refused="step length must be finite and > 0")
        why = self._motion()
        if why:
            return Ack(False, refused=why)
        self._bus.send(self.CHANNEL, length)
        return self._bus.ack((self.CHANNEL,), value=length)

    def safe(self) -> Ack:
        """Stop where it is (step 0)."""
        self._bus.send(self.CHANNEL, 0.0)
        return self._bus.ack((self.CHANNEL,))

    def is_stopped(self) -> bool:
        """Return whether the platform is known to stand still (class docstring)."""
        return not self._motion()

    def position_m(self) -> float:
        """Return the encoder's distance, m from the start (0 before any reading)."""
        odo = self._bus.last_odometry
        return 0.0 if odo is None else odo.distance_m
