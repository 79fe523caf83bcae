"""Simulated rotating-tool drives and the hitch: tine motor (Zhang), per-row discs and hitch (Li).

Each models its device's limits on the injected clock: spin range and acceleration of the tine
motor, the discs' spin limit, the hitch's speed and travel; commands act after the actuation
latency (:mod:`wdopt.runtime.sim._base`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from wdopt._numeric import scalar
from wdopt.models import CutoutDisc, TineRotor
from wdopt.runtime.clock import Clock
from wdopt.runtime.devices import Ack
from wdopt.runtime.sim._base import TWO_PI, SimActuator, check_number, wrap_pi

if TYPE_CHECKING:
    from wdopt.rigs import Rig


def _latency_of(rig: Rig) -> float:
    c = rig.control
    return 0.0 if c is None or c.actuation_latency_s is None else float(c.actuation_latency_s)


def _drive_range(tool: TineRotor | CutoutDisc) -> tuple[float | None, float | None]:
    d = tool.drive
    if d is None:
        return None, None
    lo, hi = d.spin_min_rad_per_s, d.spin_max_rad_per_s
    return (None if lo is None else scalar(lo)), (None if hi is None else scalar(hi))


class SimTineMotor(SimActuator):
    """The tine rotor's motor: spin in [spin_min, spin_max], |d spin/dt| <= accel, phase loop.

    A spin command outside the range is clipped (``Ack.clipped``). With a phase, the motor's
    position loop drives tine 0 to the reference ``phase + spin (t - t_effect)``, adding
    ``phase_gain_per_s`` x (phase error) to the spin within the range and the acceleration limit.
    The phase integrates the actual spin (trapezoid on a ``step_s`` grid while the spin changes,
    exact while it is steady).

    Args:
        clock: the injected clock.
        spin_min_rad_per_s, spin_max_rad_per_s: spin range, rad/s (0 <= min <= max).
        accel_rad_per_s2: acceleration limit, rad/s^2 (> 0).
        safe_spin_rad_per_s: spin of the safe state, inside the range; also the spin at start.
        latency_s: actuation latency, seconds.
        phase_gain_per_s: gain of the phase loop, 1/s (> 0).
        step_s: integration step while the spin changes, seconds.
    """

    def __init__(
        self,
        clock: Clock,
        *,
        spin_min_rad_per_s: float,
        spin_max_rad_per_s: float,
        accel_rad_per_s2: float,
        safe_spin_rad_per_s: float,
        latency_s: float = 0.0,
        phase_gain_per_s: float = 5.0,
        step_s: float = 1e-3,
    ) -> None:
        super().__init__(clock, latency_s=latency_s)
        me = "SimTineMotor"
        self.spin_min = check_number(me, "spin_min_rad_per_s", spin_min_rad_per_s, "rad/s", ge=0.0)
        self.spin_max = check_number(
            me, "spin_max_rad_per_s", spin_max_rad_per_s, "rad/s", ge=self.spin_min
        )
        self.accel = check_number(me, "accel_rad_per_s2", accel_rad_per_s2, "rad/s^2", gt=0.0)
        self.safe_spin = check_number(
            me, "safe_spin_rad_per_s", safe_spin_rad_per_s, "rad/s", ge=self.spin_min
        )
        if self.safe_spin > self.spin_max:
            raise ValueError(
                f"{me}: safe_spin_rad_per_s must be <= spin_max_rad_per_s "
                f"({self.spin_max} rad/s), got {safe_spin_rad_per_s}"
            )
        self.gain = check_number(me, "phase_gain_per_s", phase_gain_per_s, "1/s", gt=0.0)
        self.step_s = check_number(me, "step_s", step_s, "s", gt=0.0)
        self._w = self._w_cmd = self.safe_spin
        self._phi = 0.0
        self._phi_ref: float | None = None

    @classmethod
    def from_rig(
        cls,
        rig: Rig,
        clock: Clock,
        *,
        accel_rad_per_s2: float,
        safe_spin_rad_per_s: float | None = None,
        **kwargs: Any,
    ) -> SimTineMotor:
        """The motor of ``rig.blade`` (a TineRotor with a drive spin range); latency from
        ``rig.control``. The rig files give no acceleration or safe spin: the caller does
        (safe spin default: the slowest spin of the range, our choice)."""
        if not isinstance(rig.blade, TineRotor):
            raise ValueError(f"SimTineMotor.from_rig: rig {rig.name!r} has no tine rotor blade")
        lo, hi = _drive_range(rig.blade)
        nominal = scalar(rig.blade.spin_rad_per_s)
        lo = nominal if lo is None else lo
        hi = nominal if hi is None else hi
        safe = lo if safe_spin_rad_per_s is None else safe_spin_rad_per_s
        kwargs.setdefault("latency_s", _latency_of(rig))
        return cls(
            clock,
            spin_min_rad_per_s=lo,
            spin_max_rad_per_s=hi,
            accel_rad_per_s2=accel_rad_per_s2,
            safe_spin_rad_per_s=safe,
            **kwargs,
        )

    def command(self, spin_rad_per_s: float, phase_rad: float | None = None) -> Ack:
        w = float(spin_rad_per_s)
        if not math.isfinite(w) or (phase_rad is not None and not math.isfinite(phase_rad)):
            return self._refuse("command", (spin_rad_per_s, phase_rad), "non-finite command")
        w_c = min(max(w, self.spin_min), self.spin_max)

        def apply() -> None:
            self._w_cmd = w_c
            if phase_rad is None:
                self._phi_ref = None
            else:  # the reference, unwrapped next to the actual phase
                self._phi_ref = self._phi + wrap_pi(float(phase_rad) - self._phi)

        return self._send(
            "command", (spin_rad_per_s, phase_rad), apply, value=w_c, clipped=w_c != w
        )

    def safe(self) -> Ack:
        """Spin at the safe spin, free running (no phase)."""

        def apply() -> None:
            self._w_cmd, self._phi_ref = self.safe_spin, None

        return self._send("safe", (), apply, value=self.safe_spin)

    def spin_rad_per_s(self) -> float:
        self._sync()
        return self._w

    def phase_rad(self) -> float:
        self._sync()
        return self._phi % TWO_PI

    def turns_rad(self) -> float:
        """The unwrapped phase: total angle turned since start, rad."""
        self._sync()
        return self._phi

    def _integrate(self, t_s: float) -> None:
        while self._t < t_s:
            err = 0.0 if self._phi_ref is None else self._phi_ref - self._phi
            if abs(self._w - self._w_cmd) < 1e-9 and abs(err) < 1e-9:  # steady: snap, then exact
                self._w = self._w_cmd
                self._phi = self._phi + err + self._w * (t_s - self._t)
                if self._phi_ref is not None:
                    self._phi_ref = self._phi
                break
            h = min(self.step_s, t_s - self._t)
            want = min(max(self._w_cmd + self.gain * err, self.spin_min), self.spin_max)
            dw = min(max(want - self._w, -self.accel * h), self.accel * h)
            w_new = self._w + dw
            self._phi += 0.5 * (self._w + w_new) * h
            if self._phi_ref is not None:
                self._phi_ref += self._w_cmd * h
            self._w = w_new
            self._t += h
        self._t = t_s


class SimDiscs(SimActuator):
    """Per-row C-blade discs: each disc's phase moves to its commanded phase along the shorter way
    at no more than ``spin_max_rad_per_s``. Phases in [0, 2 pi). Each disc can be lifted out of
    the soil (``lift``); a lifted disc cuts nothing, whatever its phase.

    The safe state (``safe_state``) is ``"hold"``: all discs to ``safe_phase_rad``, or ``"lift"``:
    all discs lifted (the rig's [runtime] disc_safe).

    Args:
        clock: the injected clock.
        units: number of discs (one per row, >= 1).
        spin_max_rad_per_s: spin limit, rad/s (> 0).
        safe_phase_rad: the crop-safe phase all discs take in the safe state; also the start phase.
        latency_s: actuation latency, seconds.
    """

    def __init__(
        self,
        clock: Clock,
        *,
        units: int,
        spin_max_rad_per_s: float,
        safe_phase_rad: float = 0.0,
        safe_state: str = "hold",
        latency_s: float = 0.0,
    ) -> None:
        super().__init__(clock, latency_s=latency_s)
        if safe_state not in ("hold", "lift"):
            raise ValueError(f"SimDiscs: safe_state must be 'hold' or 'lift', got {safe_state!r}")
        self.safe_state = safe_state
        if int(units) < 1:
            raise ValueError(f"SimDiscs: units must be >= 1, got {units}")
        self._units = int(units)
        self.spin_max = check_number(
            "SimDiscs", "spin_max_rad_per_s", spin_max_rad_per_s, "rad/s", gt=0.0
        )
        self.safe_phase = float(safe_phase_rad) % TWO_PI
        self._phase = [self.safe_phase] * self._units
        self._target = list(self._phase)
        self._lifted = [safe_state == "lift"] * self._units
        self.lifted_intervals: list[list[tuple[float, float]]] = [
            [(self._t, math.inf)] if lifted else [] for lifted in self._lifted
        ]

    @classmethod
    def from_rig(
        cls, rig: Rig, clock: Clock, *, spin_max_rad_per_s: float | None = None, **kwargs: Any
    ) -> SimDiscs:
        """The discs of ``rig.blade`` (a CutoutDisc; ``units`` discs); latency from
        ``rig.control``, safe state from ``rig.runtime`` (disc_safe, disc_safe_phase; without a
        phase the discs hold phase 0). Spin limit: the drive's ``spin_max_rad_per_s``, else the
        argument, else three times the nominal spin (our choice: the rig files give none for Li's
        discs)."""
        if not isinstance(rig.blade, CutoutDisc):
            raise ValueError(f"SimDiscs.from_rig: rig {rig.name!r} has no cut-out disc blade")
        _, hi = _drive_range(rig.blade)
        if spin_max_rad_per_s is None:
            spin_max_rad_per_s = hi if hi is not None else 3.0 * scalar(rig.blade.spin_rad_per_s)
        kwargs.setdefault("latency_s", _latency_of(rig))
        kwargs.setdefault("safe_state", rig.runtime.disc_safe)
        if rig.runtime.disc_safe_phase_rad is not None:
            kwargs.setdefault("safe_phase_rad", rig.runtime.disc_safe_phase_rad)
        return cls(clock, units=rig.blade.units, spin_max_rad_per_s=spin_max_rad_per_s, **kwargs)

    @property
    def units(self) -> int:
        return self._units

    def command_phase(self, row: int, phase_rad: float) -> Ack:
        if not 0 <= row < self._units:
            return self._refuse("command_phase", (row, phase_rad), f"no disc {row}")
        if not math.isfinite(phase_rad):
            return self._refuse("command_phase", (row, phase_rad), "non-finite command")
        p = float(phase_rad) % TWO_PI

        def apply() -> None:
            self._target[row] = p

        return self._send("command_phase", (row, phase_rad), apply, value=p)

    def lift(self, row: int, lifted: bool) -> Ack:
        """Lift disc ``row`` out of the soil (True) or lower it to work (False)."""
        if not 0 <= row < self._units:
            return self._refuse("lift", (row, lifted), f"no disc {row}")
        return self._send("lift", (row, lifted), lambda: self._set_lifted(row, bool(lifted)))

    def safe(self) -> Ack:
        """The safe state: every disc lifted, or held at the crop-safe phase."""

        def apply() -> None:
            if self.safe_state == "lift":
                for i in range(self._units):
                    self._set_lifted(i, True)
            else:
                self._target = [self.safe_phase] * self._units

        return self._send("safe", (), apply, value=self.safe_phase)

    def _set_lifted(self, row: int, lifted: bool) -> None:
        if lifted and not self._lifted[row]:
            self.lifted_intervals[row].append((self._t, math.inf))
        elif not lifted and self._lifted[row]:
            self.lifted_intervals[row][-1] = (self.lifted_intervals[row][-1][0], self._t)
        self._lifted[row] = lifted

    def phase_rad(self, row: int) -> float:
        self._sync()
        return self._phase[row]

    def is_lifted(self, row: int) -> bool:
        self._sync()
        return self._lifted[row]

    def was_lifted(self, row: int, t_s: float) -> bool:
        """Whether disc ``row`` was lifted at clock time ``t_s`` (from the record), for tests."""
        return any(a <= t_s < b for a, b in self.lifted_intervals[row])

    def _integrate(self, t_s: float) -> None:
        reach = self.spin_max * (t_s - self._t)
        for i in range(self._units):
            err = wrap_pi(self._target[i] - self._phase[i])
            if abs(err) <= reach:
                self._phase[i] = self._target[i]
            else:
                self._phase[i] = (self._phase[i] + math.copysign(reach, err)) % TWO_PI
        self._t = t_s


class SimHitch(SimActuator):
    """The hitch's lateral shift: moves to the commanded position at <= ``speed_max_m_per_s``
    within [travel_min_m, travel_max_m]; a command outside is clipped (``Ack.clipped``).

    Args:
        clock: the injected clock.
        speed_max_m_per_s: speed limit, m/s (> 0).
        travel_min_m, travel_max_m: travel range, metres (min < max), + left.
        safe_position_m: position of the safe state, inside the range; also the start position.
        latency_s: actuation latency, seconds.
    """

    def __init__(
        self,
        clock: Clock,
        *,
        speed_max_m_per_s: float,
        travel_min_m: float,
        travel_max_m: float,
        safe_position_m: float = 0.0,
        latency_s: float = 0.0,
    ) -> None:
        super().__init__(clock, latency_s=latency_s)
        self.speed_max = check_number(
            "SimHitch", "speed_max_m_per_s", speed_max_m_per_s, "m/s", gt=0.0
        )
        self.travel_min = float(travel_min_m)
        self.travel_max = check_number(
            "SimHitch", "travel_max_m", travel_max_m, "m", gt=self.travel_min
        )
        s = float(safe_position_m)
        if not self.travel_min <= s <= self.travel_max:
            raise ValueError(
                f"SimHitch: safe_position_m must be in [{self.travel_min}, "
                f"{self.travel_max}] m, got {safe_position_m}"
            )
        self.safe_position = s
        self._x = self._target = s

    def command(self, position_m: float) -> Ack:
        if not math.isfinite(position_m):
            return self._refuse("command", (position_m,), "non-finite command")
        x = min(max(float(position_m), self.travel_min), self.travel_max)

        def apply() -> None:
            self._target = x

        return self._send("command", (position_m,), apply, value=x, clipped=x != position_m)

    def safe(self) -> Ack:
        """Back to the safe position."""

        def apply() -> None:
            self._target = self.safe_position

        return self._send("safe", (), apply, value=self.safe_position)

    def position_m(self) -> float:
        self._sync()
        return self._x

    def _integrate(self, t_s: float) -> None:
        reach = self.speed_max * (t_s - self._t)
        err = self._target - self._x
        self._x = self._target if abs(err) <= reach else self._x + math.copysign(reach, err)
        self._t = t_s
