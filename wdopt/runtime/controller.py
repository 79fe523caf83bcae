"""What every controller shares: the protocol the run loop drives, and the safe-state bookkeeping.

A controller owns some *tools* (for example ``blades`` and ``hitch``, or ``tines``, or each gimbal
with its laser), each with a safe state (rig data, :class:`wdopt.rigs.Runtime`). A fault puts the
tools it affects into their safe state in the tick it is observed, and they stay there until the
fault clears:

- ``odometry`` (:class:`wdopt.runtime.health.OdometryMonitor`): until the odometry is trusted again;
- ``frame`` (missing, corrupt, late, black, duplicated, or the pipeline's bad_frame): until the next
  good frame;
- ``deadline`` (the previous tick's work overran): for one tick;
- ``actuator`` (a command not acknowledged): until a safe command to that tool is acknowledged
  (re-sent every ``SAFE_RETRY_TICKS`` ticks);
- ``model`` (a non-finite control law output): until the law gives finite values again.

Which tools each input fault affects is :meth:`ControllerBase.affected_by` (default: all).
Subclasses implement :meth:`ControllerBase.make_safe` (command one tool's safe state, return the
Ack) and :meth:`ControllerBase.control` (the tick's work for the tools not in their safe state).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Protocol

from wdopt.runtime.devices import Ack
from wdopt.runtime.events import Events
from wdopt.runtime.observation import Observation

if TYPE_CHECKING:
    import numpy as np

    from wdopt.vision.frame import FrameResult

INPUT_FAULTS = ("odometry", "frame", "deadline")
SAFE_RETRY_TICKS = 10


class Controller(Protocol):
    """What the run loop drives."""

    name: str

    def start(self) -> None:
        """Compile the control laws and put every tool in its safe state."""
        ...

    def wants_frame(self, t_s: float) -> bool:
        """Whether a frame is wanted now (a stop-and-go machine wants one only when stopped)."""
        ...

    def detect(self, image: np.ndarray, *, distance_m: float) -> FrameResult:
        """Run the rig's vision pipeline on one frame (not called on replay)."""
        ...

    def step(self, obs: Observation) -> None: ...

    def stop(self, reason: str) -> None:
        """Put every tool in its safe state at the end of a run."""
        ...

    def summary(self) -> dict[str, Any]: ...


class ControllerBase:
    """Safe-state bookkeeping per tool (module docstring).

    Args:
        tools: the tools' names.
        events: the run's event sink.

    Attributes:
        active: for each tool, the fault kinds holding it in its safe state now.
        safe_entries: (t_s, tool, reason) of every entry into a safe state.
    """

    name = "controller"

    def __init__(self, tools: tuple[str, ...], events: Events) -> None:
        self.tools = tools
        self.events = events
        self.active: dict[str, set[str]] = {t: set() for t in tools}
        self.safe_entries: list[tuple[float, str, str]] = []
        self._safe_acked: dict[str, bool] = {t: True for t in tools}
        self._retry: dict[str, int] = {t: 0 for t in tools}
        self.t_s = math.nan

    # --- to implement ----------------------------------------------------------------------
    def make_safe(self, tool: str) -> Ack:
        """Command ``tool``'s safe state; return the (last) Ack."""
        raise NotImplementedError

    def control(self, obs: Observation, tools: tuple[str, ...]) -> None:
        """The tick's work for ``tools`` (those not in their safe state)."""
        raise NotImplementedError

    def affected_by(self, kind: str) -> tuple[str, ...]:
        """The tools an input fault of ``kind`` puts in their safe state (default: all)."""
        return self.tools

    # --- bookkeeping -------------------------------------------------------------------------
    def is_safe(self, tool: str) -> bool:
        return bool(self.active[tool])

    def fault(self, tool: str, kind: str, detail: str) -> None:
        """Report a fault of ``kind`` on ``tool`` and put it in its safe state now."""
        self.events.fault(kind, t_s=self.t_s, detail=detail, tool=tool)
        was_safe = self.is_safe(tool)
        self.active[tool].add(kind)
        if not was_safe:
            self.safe_entries.append((self.t_s, tool, f"{kind}: {detail}"))
            self._send_safe(tool)
        elif kind == "actuator":  # already safe: the actuator fault clears only on a new safe ack
            self._send_safe(tool)

    def clear(self, tool: str, kind: str) -> None:
        """Clear fault ``kind`` on ``tool``; log the recovery when it was the last one."""
        if kind in self.active[tool]:
            self.active[tool].discard(kind)
            if not self.active[tool]:
                self.events.write("recovered", t_s=self.t_s, tool=tool, fault=kind)

    def check_ack(self, tool: str, ack: Ack, what: str) -> bool:
        """True when ``ack`` acknowledged; else an ``actuator`` fault on ``tool``."""
        if ack.acknowledged or ack.refused:
            return True
        self.fault(tool, "actuator", f"{what} not acknowledged")
        return False

    def _send_safe(self, tool: str) -> None:
        ack = self.make_safe(tool)
        self._safe_acked[tool] = ack.acknowledged
        self._retry[tool] = 0

    def step(self, obs: Observation) -> None:
        """One tick: input faults -> safe states, recoveries, then :meth:`control`."""
        self.t_s = obs.t_s
        self.events.distance_m = obs.distance_m
        got_frame = obs.detections is not None and obs.detections.status != "bad_frame"
        inputs = {
            "odometry": obs.odometry_fault,
            "frame": obs.frame_fault
            or (obs.detections.message or "bad frame"
                if obs.detections is not None and obs.detections.status == "bad_frame" else ""),
            "deadline": (f"previous tick overran by {obs.overrun_s * 1e3:.2f} ms"
                         if obs.overrun_s > 0.0 else ""),
        }  # fmt: skip
        for kind, why in inputs.items():
            affected = self.affected_by(kind)
            if why:
                if kind != "odometry" or not any(kind in self.active[t] for t in affected):
                    for tool in affected:
                        self.fault(tool, kind, why)
                continue
            if kind == "frame" and not got_frame:
                continue  # a frame fault clears with the next good frame
            for tool in affected:
                self.clear(tool, kind)
        for tool in self.tools:
            if "actuator" in self.active[tool]:
                self._retry[tool] += 1
                if self._retry[tool] >= SAFE_RETRY_TICKS:
                    self._send_safe(tool)
                if self._safe_acked[tool]:
                    self.clear(tool, "actuator")
        self.control(obs, tuple(t for t in self.tools if not self.is_safe(t)))

    def stop(self, reason: str) -> None:
        for tool in self.tools:
            self.make_safe(tool)
        self.events.write("stop", t_s=self.t_s, reason=reason)
