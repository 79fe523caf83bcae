"""The laser controller's bookkeeping: weeds in world coordinates, and each gimbal's work queue.

World frame: x along travel (the machine's reference point is at world x = its odometry distance,
:mod:`wdopt.runtime.field`), y to the left. A weed seen at machine (x, y) in a frame captured at
odometry distance d lies at world (x + d, y). Two sightings within ``match_radius_m`` are one weed,
so a weed treated at one stop and seen again after a step is not treated twice.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

# The planner's ordering methods the controller compiles (wdopt.plan.planner).
METHODS = ("segmentation", "follow-x", "random")


class WeedBook:
    """World positions of weeds by what happened to them (each list de-duplicated).

    Args:
        match_radius_m: sightings closer than this are the same weed, metres.

    Attributes:
        treated: (x, y) of every weed that got a full dwell.
        missed: weeds seen behind the coverage area untreated (no stop will reach them).
        unreachable: weeds inside the window no gimbal can aim at.
        abandoned: weeds given up after repeated interruptions or an unsettled gimbal.
    """

    def __init__(self, match_radius_m: float) -> None:
        self.match_radius_m = float(match_radius_m)
        self.treated: list[tuple[float, float]] = []
        self.missed: list[tuple[float, float]] = []
        self.unreachable: list[tuple[float, float]] = []
        self.abandoned: list[tuple[float, float]] = []
        self._treated_np = np.zeros((0, 2))

    def is_treated(self, world_m: np.ndarray) -> np.ndarray:
        """(n,) whether each of (n, 2) world points matches a treated weed."""
        if not len(self._treated_np) or not len(world_m):
            return np.zeros(len(world_m), bool)
        d = np.linalg.norm(world_m[:, None, :] - self._treated_np[None, :, :], axis=-1)
        return d.min(axis=1) <= self.match_radius_m

    def add_treated(self, world_m: tuple[float, float]) -> None:
        self.treated.append(world_m)
        self._treated_np = np.asarray(self.treated, float).reshape(-1, 2)
        r = self.match_radius_m
        for other in (self.abandoned, self.unreachable):  # treated after all (a later stop)
            other[:] = [p for p in other if np.hypot(p[0] - world_m[0], p[1] - world_m[1]) > r]

    def note(self, which: list[tuple[float, float]], world_m: tuple[float, float]) -> bool:
        """Add ``world_m`` to ``which`` unless it is there already; True when added."""
        r = self.match_radius_m
        if any(np.hypot(p[0] - world_m[0], p[1] - world_m[1]) <= r for p in which):
            return False
        which.append(world_m)
        return True


@dataclass
class Target:
    """One planned weed of one gimbal at the current stop.

    Attributes:
        machine_m: the weed, machine frame at this stop, metres.
        world_m: the weed, world frame, metres.
        angles_rad: the quantised servo angles [alpha, theta] that aim at it.
        aim_m: where those angles aim, machine frame, metres.
        aim_ok: the aim is inside the coverage area and within the tolerance of the weed.
        interrupts: dwells of this weed cut short by a fault so far.
    """

    machine_m: tuple[float, float]
    world_m: tuple[float, float]
    angles_rad: tuple[float, float]
    aim_m: tuple[float, float]
    aim_ok: bool
    interrupts: int = 0


@dataclass
class GimbalWork:
    """What one gimbal (with its laser) is doing at the current stop.

    ``phase``: ``idle`` (no target commanded), ``move`` (angles of ``current`` commanded, waiting
    until the gimbal reports them settled), ``fire`` (laser on at ``current`` since ``t_on_s``).
    """

    tool: str
    index: int
    queue: deque[Target] = field(default_factory=deque)
    current: Target | None = None
    phase: str = "idle"
    t_cmd_s: float = 0.0
    t_on_s: float = 0.0
    settled_on_target: bool = False

    @property
    def busy(self) -> bool:
        return self.current is not None or bool(self.queue)

    def requeue(self) -> Target | None:
        """Put the current target back at the head of the queue; return it."""
        t = self.current
        if t is not None:
            self.queue.appendleft(t)
        self.current, self.phase, self.settled_on_target = None, "idle", False
        return t

    def clear(self) -> None:
        self.queue.clear()
        self.current, self.phase, self.settled_on_target = None, "idle", False
