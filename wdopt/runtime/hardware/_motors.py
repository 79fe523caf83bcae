"""Hardware rotating-tool drives and hitch over the serial bus: tine motor, per-row discs, hitch.

Each command is clipped and quantised exactly as its simulated twin does it (the value sent is
the one the Sim device would hold), then sent as set-points. What the device reads back (spin,
phase, position) is an **open-loop estimate**: the simulated twin on the same clock, driven by
the set-points the microcontroller acknowledged, at the moment the acknowledgement arrived (a
round trip after the microcontroller applied them), with the twin's own actuation latency and
limits. It is not a measurement: the microcontroller reports set-points, not positions; where it
does not do what the model says, the estimate is wrong. See :mod:`._bus` for what an Ack means.
"""

from __future__ import annotations

import math
from functools import partial

from wdopt.runtime.devices import Ack
from wdopt.runtime.hardware._bus import SerialBus
from wdopt.runtime.sim import SimActuator, SimDiscs, SimHitch, SimTineMotor

TWO_PI = 2.0 * math.pi

PHASE_FREE = -1.0
"""The ``tine_phase`` value that frees the phase loop: the motor spins without a phase reference.
Any value in [0, 2 pi) is a reference: tine 0 at that phase the moment the set-point arrives."""


def _refused(reason: str) -> Ack:
    """The Ack of a command refused on the host (nothing sent)."""
    return Ack(False, refused=reason)


def _forget(estimate: SimActuator) -> None:
    """Drop the twin's command record: the bus drives it for as long as the machine runs."""
    estimate.commands.clear()


class HardwareTineMotor:
    """The tine motor: set-points ``tine_spin`` (rad/s) and ``tine_phase`` (rad, or
    `PHASE_FREE`).

    A command sends both: the spin clipped to the twin's range, then the phase reference (every
    time one is given: each is a new reference) or `PHASE_FREE`.

    Args:
        bus: the serial bus.
        estimate: the simulated motor on the rig's data (range, acceleration, safe spin,
            latency) that gives the open-loop estimate of spin and phase.
    """

    SPIN = "tine_spin"
    PHASE = "tine_phase"

    def __init__(self, bus: SerialBus, estimate: SimTineMotor) -> None:
        self._bus, self.estimate = bus, estimate
        bus.register(self.SPIN, estimate.safe_spin, on_applied=self._spin_applied)
        bus.register(self.PHASE, PHASE_FREE, on_applied=self._phase_applied, event=True)

    def command(self, spin_rad_per_s: float, phase_rad: float | None = None) -> Ack:
        w = float(spin_rad_per_s)
        if not math.isfinite(w) or (phase_rad is not None and not math.isfinite(phase_rad)):
            return _refused("non-finite command")
        w_c = min(max(w, self.estimate.spin_min), self.estimate.spin_max)
        self._bus.send(self.SPIN, w_c)
        if phase_rad is None:
            self._bus.send(self.PHASE, PHASE_FREE, always=False)
        else:
            self._bus.send(self.PHASE, float(phase_rad) % TWO_PI, always=True)
        return self._bus.ack((self.SPIN, self.PHASE), value=w_c, clipped=w_c != w)

    def safe(self) -> Ack:
        """Spin at the safe spin, free running (no phase)."""
        self._bus.send(self.SPIN, self.estimate.safe_spin)
        self._bus.send(self.PHASE, PHASE_FREE, always=False)
        return self._bus.ack((self.SPIN, self.PHASE), value=self.estimate.safe_spin)

    def spin_rad_per_s(self) -> float:
        """Return the estimated spin, rad/s (open loop)."""
        return self.estimate.spin_rad_per_s()

    def phase_rad(self) -> float:
        """Return the estimated phase of tine 0, rad in [0, 2 pi) (open loop)."""
        return self.estimate.phase_rad()

    def _phase_applied(self, phase: float) -> None:
        spin = self._bus.acked(self.SPIN)
        self.estimate.command(spin, None if phase < 0.0 else phase)
        _forget(self.estimate)

    def _spin_applied(self, spin: float) -> None:
        if self._bus.is_pending(self.PHASE):
            return  # the command's phase follows; the twin takes both then
        locked = self._bus.acked(self.PHASE) >= 0.0
        # A spin alone keeps the device's phase reference running: re-anchor the twin's at its
        # own phase (the twin cannot change its spin without a new reference).
        self.estimate.command(spin, self.estimate.phase_rad() if locked else None)
        _forget(self.estimate)


class HardwareDiscs:
    """Per-row C-blade discs: set-points ``disc{i}_phase`` (rad in [0, 2 pi)) and
    ``disc{i}_lift`` (1 lifted, 0 lowered).

    ``safe()`` puts every disc at its safe set-points, the ones the microcontroller takes on its
    own when its watchdog fires: lifted (``disc_safe = "lift"``) or lowered at the crop-safe
    phase (``"hold"``). :class:`~wdopt.runtime.sim.SimDiscs` in ``hold`` leaves a lifted disc
    lifted instead.

    Args:
        bus: the serial bus.
        estimate: the simulated discs on the rig's data (units, spin limit, safe state) that give
            the open-loop estimate of phase and lift.
    """

    def __init__(self, bus: SerialBus, estimate: SimDiscs) -> None:
        self._bus, self.estimate = bus, estimate
        lift = 1.0 if estimate.safe_state == "lift" else 0.0
        for i in range(estimate.units):
            bus.register(
                self._phase(i), estimate.safe_phase, on_applied=partial(self._phase_applied, i)
            )
            bus.register(self._lift(i), lift, on_applied=partial(self._lift_applied, i))

    @staticmethod
    def _phase(row: int) -> str:
        return f"disc{row}_phase"

    @staticmethod
    def _lift(row: int) -> str:
        return f"disc{row}_lift"

    @property
    def units(self) -> int:
        return self.estimate.units

    def command_phase(self, row: int, phase_rad: float) -> Ack:
        if not 0 <= row < self.units:
            return _refused(f"no disc {row}")
        if not math.isfinite(phase_rad):
            return _refused("non-finite command")
        p = float(phase_rad) % TWO_PI
        self._bus.send(self._phase(row), p)
        return self._bus.ack((self._phase(row),), value=p)

    def lift(self, row: int, lifted: bool) -> Ack:
        """Lift disc ``row`` out of the soil (True) or lower it to work (False)."""
        if not 0 <= row < self.units:
            return _refused(f"no disc {row}")
        self._bus.send(self._lift(row), 1.0 if lifted else 0.0)
        return self._bus.ack((self._lift(row),))

    def safe(self) -> Ack:
        """Every disc at its safe set-points (class docstring)."""
        safe = self._bus.safe_setpoints()
        names = [n for i in range(self.units) for n in (self._phase(i), self._lift(i))]
        for n in names:
            self._bus.send(n, safe[n])
        return self._bus.ack(names, value=self.estimate.safe_phase)

    def phase_rad(self, row: int) -> float:
        """Return disc ``row``'s estimated phase, rad (open loop)."""
        return self.estimate.phase_rad(row)

    def is_lifted(self, row: int) -> bool:
        """Return whether disc ``row`` is lifted: its acknowledged set-point after the twin's
        latency (a lift or a lowering in flight does not count yet)."""
        return self.estimate.is_lifted(row)

    def _phase_applied(self, row: int, phase: float) -> None:
        self.estimate.command_phase(row, phase)
        _forget(self.estimate)

    def _lift_applied(self, row: int, lifted: float) -> None:
        self.estimate.lift(row, lifted >= 0.5)
        _forget(self.estimate)


class HardwareHitch:
    """The hitch's lateral shift: set-point ``hitch`` (m, + left), clipped to the twin's travel.

    Args:
        bus: the serial bus.
        estimate: the simulated hitch on the rig's data (travel, speed, safe position) that gives
            the open-loop estimate of the position.
    """

    CHANNEL = "hitch"

    def __init__(self, bus: SerialBus, estimate: SimHitch) -> None:
        self._bus, self.estimate = bus, estimate
        bus.register(self.CHANNEL, estimate.safe_position, on_applied=self._applied)

    def command(self, position_m: float) -> Ack:
        if not math.isfinite(position_m):
            return _refused("non-finite command")
        x = min(max(float(position_m), self.estimate.travel_min), self.estimate.travel_max)
        self._bus.send(self.CHANNEL, x)
        return self._bus.ack((self.CHANNEL,), value=x, clipped=x != position_m)

    def safe(self) -> Ack:
        """Back to the safe position."""
        self._bus.send(self.CHANNEL, self.estimate.safe_position)
        return self._bus.ack((self.CHANNEL,), value=self.estimate.safe_position)

    def position_m(self) -> float:
        """Return the estimated position, m (open loop)."""
        return self.estimate.position_m()

    def _applied(self, x: float) -> None:
        self.estimate.command(x)
        _forget(self.estimate)
