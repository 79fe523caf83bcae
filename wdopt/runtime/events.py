"""Counting and logging what happens in a run: detections, commands, faults, recoveries.

One :class:`Events` per run. Every record goes to the run log (when there is one) with the machine
time and the trusted distance; counts by kind are kept for the status line and the summary.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from wdopt.runtime.log import RunLog


class Events:
    """The run's event sink.

    Args:
        log: the run log, or None to count only.
        keep: how many recent faults are kept in ``recent_faults`` (for the summary).

    Attributes:
        counts: records written, by kind.
        faults: faults by kind (``odometry``, ``frame``, ``deadline``, ``actuator``, ``model``,
            ``late``, ...).
        recent_faults: the last ``keep`` faults as (t_s, kind, tool, detail).
    """

    def __init__(self, log: RunLog | None = None, *, keep: int = 50) -> None:
        self.log = log
        self.counts: Counter[str] = Counter()
        self.faults: Counter[str] = Counter()
        self.recent_faults: list[tuple[float, str, str, str]] = []
        self._keep = keep
        self.distance_m = math.nan

    def write(self, kind: str, *, t_s: float, **fields: Any) -> None:
        """Count and log one record of ``kind``."""
        self.counts[kind] += 1
        if self.log is not None:
            self.log.write(kind, t_s=t_s, distance_m=self.distance_m, **fields)

    def fault(self, kind: str, *, t_s: float, detail: str, tool: str = "") -> None:
        """Count and log a fault of ``kind`` (affecting ``tool``, "" for the whole machine)."""
        self.faults[kind] += 1
        self.recent_faults.append((t_s, kind, tool, detail))
        del self.recent_faults[: -self._keep]
        self.write("fault", t_s=t_s, fault=kind, tool=tool, detail=detail)
