"""What a controller reads and commands: one small Protocol per sensor and actuator.

Each has a simulated implementation (:mod:`wdopt.runtime.sim`) and a hardware one over the serial
line; a controller never knows which it has (STYLE.md section 9). SI units throughout: metres,
seconds, radians. Commands return an :class:`Ack`; an actuator that does not acknowledge keeps its
last state, and the controller treats the missing acknowledgement as a fault (issue 10, "Faults and
the safe state"). Every actuator has ``safe()``, which sends it to its safe state (rig data or a
constructor argument of the implementation).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class Ack:
    """An actuator's answer to a command.

    Attributes:
        acknowledged: the device confirmed the command; False: it did not answer (the state it
            reports is its last one) or it refused (see ``refused``).
        clipped: the command was outside the device's range and was clipped to ``value``.
        value: what the device will hold, after clipping and quantisation (a float, or a tuple of
            floats for multi-axis devices), or None.
        refused: why the device refused the command ("" if it did not): e.g. a laser-on the
            interlock stopped, or a platform step while moving.
    """

    acknowledged: bool
    clipped: bool = False
    value: float | tuple[float, ...] | None = None
    refused: str = ""


@dataclass(frozen=True)
class OdometryReading:
    """One odometry sample.

    Attributes:
        t_s: the clock time of the sample, seconds.
        distance_m: distance travelled since start, metres (encoder resolution).
        speed_m_per_s: forward speed, m/s.
        ok: the source's own verdict on the sample (a value it could not read, a non-finite value,
            a link timeout: False). Plausibility (stall, jump, running backwards) is the
            controller's check: a sensor that does those reports ok = True.
        fault: what the source found wrong ("" when ok).
    """

    t_s: float
    distance_m: float
    speed_m_per_s: float
    ok: bool = True
    fault: str = ""


@runtime_checkable
class Odometry(Protocol):
    """Distance travelled and speed, from a wheel or ground encoder."""

    def read(self) -> OdometryReading: ...


@runtime_checkable
class Actuator(Protocol):
    """What every actuator has: go to the safe state."""

    def safe(self) -> Ack: ...


@runtime_checkable
class TineMotor(Actuator, Protocol):
    """The tine rotor's motor (Zhang 2025): spin and phase commands, actual spin and phase."""

    def command(self, spin_rad_per_s: float, phase_rad: float | None = None) -> Ack:
        """Spin at ``spin_rad_per_s``; with ``phase_rad``, hold tine 0 at that phase (rad) at the
        moment the command takes effect and advance it at the commanded spin from there."""
        ...

    def spin_rad_per_s(self) -> float: ...

    def phase_rad(self) -> float: ...


@runtime_checkable
class DiscBlades(Actuator, Protocol):
    """Per-row C-blade discs (Li 2015): one phase command per disc, ``units`` discs."""

    @property
    def units(self) -> int: ...

    def command_phase(self, row: int, phase_rad: float) -> Ack: ...

    def lift(self, row: int, lifted: bool) -> Ack:
        """Lift disc ``row`` out of the soil (True: it cuts nothing) or lower it (False)."""
        ...

    def phase_rad(self, row: int) -> float: ...

    def is_lifted(self, row: int) -> bool: ...


@runtime_checkable
class HitchShift(Actuator, Protocol):
    """The hitch's lateral shift: position command, actual position (m, + left)."""

    def command(self, position_m: float) -> Ack: ...

    def position_m(self) -> float: ...


@runtime_checkable
class Gimbal2(Actuator, Protocol):
    """A two-servo laser gimbal (Xiong 2017): angles [alpha, theta] in rad."""

    def command(self, alpha_rad: float, theta_rad: float) -> Ack: ...

    def angles_rad(self) -> tuple[float, float]:
        """Return the angles the servos report now."""
        ...

    def is_settled(self) -> bool:
        """Both servos reached the last commanded (quantised) angles and settled."""
        ...


@runtime_checkable
class Laser(Actuator, Protocol):
    """A treatment laser. ``safe()`` is off."""

    def on(self) -> Ack: ...

    def off(self) -> Ack: ...

    def is_on(self) -> bool: ...


@runtime_checkable
class Platform(Actuator, Protocol):
    """A stop-and-go platform: one step forward per command. ``safe()`` stops it."""

    def step(self, length_m: float | None = None) -> Ack:
        """Move forward by ``length_m`` (None: the rig's step) and stop."""
        ...

    def is_stopped(self) -> bool: ...

    def position_m(self) -> float: ...
