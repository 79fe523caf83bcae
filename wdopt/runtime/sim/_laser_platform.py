"""Simulated laser (on/off record behind an interlock) and stop-and-go platform (Xiong 2017)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from wdopt.runtime.clock import Clock
from wdopt.runtime.devices import Ack
from wdopt.runtime.interlock import Verdict
from wdopt.runtime.sim._base import SimActuator, check_number

if TYPE_CHECKING:
    from wdopt.rigs import Rig


class SimLaser(SimActuator):
    """A laser that records its on intervals and fires only when ``interlock()`` says it may.

    Args:
        clock: the injected clock.
        interlock: called at every ``on()``; a refusing :class:`Verdict` keeps the laser off, and
            the refusal is counted (``refused``) with its reason (``refusals``). Replaceable.
        latency_s: actuation latency, seconds (the interlock is asked when ``on()`` is sent).

    Attributes:
        intervals: (t_on, t_off) of every time the laser was on; t_off is inf while it is on.
        refused: number of refused ``on()``.
        refusals: (t_s, reason) of each refusal.
    """

    def __init__(
        self, clock: Clock, *, interlock: Callable[[], Verdict], latency_s: float = 0.0
    ) -> None:
        super().__init__(clock, latency_s=latency_s)
        self.interlock = interlock
        self.intervals: list[tuple[float, float]] = []
        self.refused = 0
        self.refusals: list[tuple[float, str]] = []
        self._on = False

    def on(self) -> Ack:
        verdict = self.interlock()
        if not verdict.ok:
            now = self.clock.now_s()
            self.refused += 1
            self.refusals.append((now, verdict.reason))
            return self._refuse("on", (), verdict.reason)
        return self._send("on", (), lambda: self._set(True))

    def off(self) -> Ack:
        return self._send("off", (), lambda: self._set(False))

    def safe(self) -> Ack:
        """Off."""
        return self._send("safe", (), lambda: self._set(False))

    def is_on(self) -> bool:
        self._sync()
        return self._on

    def on_time_s(self) -> float:
        """Total time the laser has been on up to now, seconds."""
        now = self._sync()
        return sum(min(b, now) - a for a, b in self.intervals)

    def _set(self, on: bool) -> None:
        if on and not self._on:
            self.intervals.append((self._t, math.inf))
        elif not on and self._on:
            self.intervals[-1] = (self.intervals[-1][0], self._t)
        self._on = on


class SimPlatform(SimActuator):
    """A platform that moves one step forward at constant speed per ``step()``, then stops.

    Args:
        clock: the injected clock.
        step_m: the default step length, metres (> 0).
        step_time_s: the time of a default step, seconds (> 0); the speed is step_m / step_time_s.
        latency_s: actuation latency, seconds.

    Attributes:
        moves: (t_start, t_end, speed, position at start) of every step, cut short by ``safe()``.
    """

    def __init__(
        self, clock: Clock, *, step_m: float, step_time_s: float, latency_s: float = 0.0
    ) -> None:
        super().__init__(clock, latency_s=latency_s)
        self.step_m = check_number("SimPlatform", "step_m", step_m, "m", gt=0.0)
        self.step_time_s = check_number("SimPlatform", "step_time_s", step_time_s, "s", gt=0.0)
        self.speed = self.step_m / self.step_time_s
        self.moves: list[tuple[float, float, float, float]] = []
        self._x = 0.0

    @classmethod
    def from_rig(cls, rig: Rig, clock: Clock, **kwargs: Any) -> SimPlatform:
        """The platform of ``rig.platform``: its step and step time (default: the step at the
        platform's top speed, else 1 s)."""
        p = rig.platform
        if p is None:
            raise ValueError(f"SimPlatform.from_rig: rig {rig.name!r} has no [platform]")
        step_time = p.step_time_s
        if step_time is None:
            step_time = p.step_m / p.speed_max_m_per_s if p.speed_max_m_per_s else 1.0
        return cls(clock, step_m=float(p.step_m), step_time_s=float(step_time), **kwargs)

    def step(self, length_m: float | None = None) -> Ack:
        length = self.step_m if length_m is None else float(length_m)
        if not (math.isfinite(length) and length > 0.0):
            return self._refuse("step", (length_m,), "step length must be finite and > 0")
        if not self.is_stopped():
            return self._refuse("step", (length_m,), "platform moving")

        def apply() -> None:
            self.moves.append((self._t, self._t + length / self.speed, self.speed, self._x))

        return self._send("step", (length_m,), apply, value=length)

    def safe(self) -> Ack:
        """Stop where it is."""

        def apply() -> None:
            if self.moves and self.moves[-1][1] > self._t:
                t0, _, v, x0 = self.moves[-1]
                self.moves[-1] = (t0, self._t, v, x0)

        return self._send("safe", (), apply)

    def is_stopped(self) -> bool:
        self._sync()
        return not self._pending and self.speed_at(self._t) == 0.0

    def position_m(self) -> float:
        self._sync()
        return self.position_at(self._t)

    def speed_at(self, t_s: float) -> float:
        """Platform speed at clock time ``t_s``, m/s, from the moves so far (the odometry's
        speed profile)."""
        for t0, t1, v, _ in reversed(self.moves):
            if t0 <= t_s < t1:
                return v
            if t1 <= t_s:
                break
        return 0.0

    def position_at(self, t_s: float) -> float:
        """Platform position at clock time ``t_s``, metres from the start."""
        for t0, t1, v, x0 in reversed(self.moves):
            if t0 <= t_s:
                return x0 + v * (min(t_s, t1) - t0)
        return 0.0

    def _integrate(self, t_s: float) -> None:
        self._x = self.position_at(t_s)
        self._t = t_s
