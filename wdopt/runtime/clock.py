"""Clocks a controller reads: virtual time for tests and simulation, monotonic time on a machine.

Time is injected (STYLE.md section 9): a controller and the simulated devices read ``clock.now_s()``
and never call ``time`` themselves, so a test advances a :class:`VirtualClock` and a minute of field
work runs in milliseconds, the same for the same seed.
"""

from __future__ import annotations

import math
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """A source of time in seconds that never goes backwards."""

    def now_s(self) -> float:
        """Return the current time, seconds (arbitrary origin, monotonic)."""
        ...


class VirtualClock:
    """A clock that moves only when told: ``advance(dt_s)`` or ``run_until(t_s)``.

    Args:
        start_s: the initial time, seconds (finite).
    """

    def __init__(self, start_s: float = 0.0) -> None:
        if not math.isfinite(start_s):
            raise ValueError(f"VirtualClock: start_s must be finite, got {start_s}")
        self._t = float(start_s)

    def now_s(self) -> float:
        """Return the current virtual time, seconds."""
        return self._t

    def advance(self, dt_s: float) -> float:
        """Move the clock forward by ``dt_s >= 0`` seconds and return the new time."""
        if not math.isfinite(dt_s) or dt_s < 0.0:
            raise ValueError(
                f"VirtualClock.advance: dt_s must be finite and >= 0 (time never goes backwards), "
                f"got {dt_s} s"
            )
        self._t += float(dt_s)
        return self._t

    def run_until(self, t_s: float) -> float:
        """Move the clock to ``t_s >= now_s()`` and return it."""
        if not math.isfinite(t_s) or t_s < self._t:
            raise ValueError(
                f"VirtualClock.run_until: t_s must be finite and >= now ({self._t} s); time never "
                f"goes backwards, got {t_s} s"
            )
        self._t = float(t_s)
        return self._t


class MonotonicClock:
    """The machine's clock: :func:`time.monotonic`, seconds since an unspecified origin."""

    def now_s(self) -> float:
        """Return :func:`time.monotonic`."""
        return time.monotonic()
