"""What every simulated actuator shares: the injected clock, actuation latency, the command record,
and the switch that makes it stop acknowledging.

A simulated device is passive: its state is integrated to ``clock.now_s()`` whenever it is read or
commanded (``_sync``), so nothing runs between ticks and virtual time costs nothing. A command takes
effect ``latency_s`` after it was sent, in the order sent.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from wdopt.runtime.clock import Clock
from wdopt.runtime.devices import Ack

TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def check_number(
    owner: str,
    name: str,
    value: float,
    unit: str,
    *,
    ge: float | None = None,
    gt: float | None = None,
) -> float:
    """Return ``float(value)``; raise ValueError naming the device, field, value and unit."""
    v = float(value)
    if math.isnan(v) or (gt is not None and not v > gt) or (ge is not None and not v >= ge):
        need = f"> {gt}" if gt is not None else f">= {ge}" if ge is not None else "a number"
        raise ValueError(f"{owner}: {name} must be {need} {unit}, got {value}")
    return v


@dataclass(frozen=True)
class CommandRecord:
    """One command as the device received it: clock time, command name, arguments, the answer."""

    t_s: float
    command: str
    args: tuple[Any, ...]
    ack: Ack


class SimActuator:
    """Base of the simulated actuators: latency queue, command record, acknowledgement switch.

    Subclasses implement ``_integrate(t_s)`` (advance the physics from ``self._t`` to ``t_s`` with
    the state constant between commands, then set ``self._t``).

    Attributes:
        commands: every command received, in order, acknowledged or not.
    """

    def __init__(self, clock: Clock, *, latency_s: float = 0.0) -> None:
        self.clock = clock
        self.latency_s = check_number(type(self).__name__, "latency_s", latency_s, "s", ge=0.0)
        self.commands: list[CommandRecord] = []
        self._acknowledging = True
        self._pending: deque[tuple[float, Callable[[], None]]] = deque()
        self._t = clock.now_s()

    # -- fault injection ------------------------------------------------------------------------
    def stop_acknowledging(self) -> None:
        """From now on commands are not acknowledged and change nothing (the state stays)."""
        self._acknowledging = False

    def resume(self) -> None:
        """Acknowledge and execute commands again."""
        self._acknowledging = True

    @property
    def is_acknowledging(self) -> bool:
        return self._acknowledging

    # -- machinery ------------------------------------------------------------------------------
    def _integrate(self, t_s: float) -> None:
        self._t = t_s

    def _sync(self) -> float:
        """Apply due commands at their effect times and integrate to now; return now."""
        now = self.clock.now_s()
        while self._pending and self._pending[0][0] <= now:
            t_eff, apply = self._pending.popleft()
            self._integrate(max(t_eff, self._t))
            apply()
        self._integrate(max(now, self._t))
        return now

    @property
    def has_pending(self) -> bool:
        """Whether a sent command has not taken effect yet (its latency is running)."""
        self._sync()
        return bool(self._pending)

    def _send(
        self,
        command: str,
        args: tuple[Any, ...],
        apply: Callable[[], None],
        *,
        value: float | tuple[float, ...] | None = None,
        clipped: bool = False,
    ) -> Ack:
        """Record a command and, when acknowledging, schedule ``apply`` after the latency."""
        now = self._sync()
        if not self._acknowledging:
            ack = Ack(False, clipped=clipped, value=value)
        else:
            ack = Ack(True, clipped=clipped, value=value)
            if self.latency_s == 0.0:
                apply()
            else:
                self._pending.append((now + self.latency_s, apply))
        self.commands.append(CommandRecord(now, command, args, ack))
        return ack

    def _refuse(self, command: str, args: tuple[Any, ...], reason: str) -> Ack:
        """Record a command the device refused (nothing changes)."""
        now = self._sync()
        ack = Ack(False, refused=reason)
        self.commands.append(CommandRecord(now, command, args, ack))
        return ack
