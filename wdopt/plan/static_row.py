"""Whole-row static weeding: stop, plan, treat, step the platform, repeat (Xiong 2017 sec. 2.2).

The platform stops with the gimbals over a window of the row (the union of the gimbals' reach
along travel), plans and treats the weeds in the window that are still untreated, then moves one
platform step and repeats until the window has passed the end of the row. A step longer than the
window leaves strips that no stop sees: weeds there are reported as missed, never hidden.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wdopt._numeric import scalar
from wdopt.models.gimbal import Gimbal
from wdopt.plan.allocation import allocate
from wdopt.plan.planner import Settings


@dataclass(frozen=True)
class RowResult:
    """Timing of a whole row.

    Attributes:
        stops: frames treated (the platform moves after each, ``moves`` in all).
        treated: weeds treated; ``missed`` lists the indices of weeds no window covered.
        makespans_s: per-stop makespan (slowest gimbal: travel + dwell).
        serial_s: per-stop time if the gimbals worked one after the other.
        total_s: sum of stop overheads, makespans and platform moves.
    """

    stops: int
    moves: int
    treated: int
    missed: tuple[int, ...]
    makespans_s: tuple[float, ...]
    serial_s: tuple[float, ...]
    travel_s: float
    dwell_s: float
    platform_s: float
    overhead_s: float

    @property
    def total_s(self) -> float:
        return sum(self.makespans_s) + self.platform_s + self.overhead_s

    @property
    def total_serial_s(self) -> float:
        return sum(self.serial_s) + self.platform_s + self.overhead_s


def simulate_row(
    gimbals: list[Gimbal],
    names: list[str],
    weeds_m: np.ndarray,
    *,
    row_length_m: float,
    step_m: float,
    step_time_s: float,
    dwell_s: float,
    method: str = "segmentation",
    settings: Settings | None = None,
    overhead_per_stop_s: float = 0.0,
    overhead_per_target_s: float = 0.0,
    strategy: str = "makespan",
) -> RowResult:
    """Simulate stop-and-treat weeding of one row.

    Args:
        gimbals, names: the gimbals, reach rectangles in the machine frame.
        weeds_m: (W, 2) weed positions in the row frame: x along the row from its start, y lateral.
        row_length_m: length of the row (Xiong: one 1.2 m tray).
        step_m, step_time_s: platform step and its duration (Xiong: 214 mm in 1.56 s).
        dwell_s: laser exposure per weed (Xiong: 0.64 s).
        method, settings, strategy: ordering and allocation (see :func:`wdopt.plan.allocation`).
        overhead_per_stop_s: image capture, vision and planning per stop.
        overhead_per_target_s: fixed cost per treated weed beyond travel and dwell (for example
            serial communication with the servo controller), added to the gimbal that treats it.
    """
    if step_m <= 0 or row_length_m <= 0:
        raise ValueError(f"step_m and row_length_m must be > 0, got {step_m}, {row_length_m}")
    settings = settings or Settings()
    weeds = np.asarray(weeds_m, dtype=float).reshape(-1, 2)
    x_lo = min(scalar(g.reach_x_min_m) for g in gimbals)
    x_hi = max(scalar(g.reach_x_max_m) for g in gimbals)
    done = np.zeros(len(weeds), dtype=bool)
    makespans: list[float] = []
    serial: list[float] = []
    travel = dwell = 0.0
    stop = 0
    while True:
        position = -x_lo + stop * step_m  # machine x over the row when the window starts here
        if position + x_lo >= row_length_m:
            break
        rel = weeds - np.array([position, 0.0])
        in_window = (rel[:, 0] >= x_lo) & (rel[:, 0] <= x_hi) & ~done
        idx = np.flatnonzero(in_window)
        plan = allocate(gimbals, names, rel[idx], method, settings,
                        dwell_s=dwell_s + overhead_per_target_s, strategy=strategy)  # fmt: skip
        reached = np.setdiff1d(np.arange(len(idx)), np.asarray(plan.unreachable, dtype=int))
        done[idx[reached]] = True
        makespans.append(plan.makespan_s)
        serial.append(sum(gp.total_s for gp in plan.gimbals))
        travel += sum(gp.travel_s for gp in plan.gimbals)
        dwell += sum(gp.dwell_s for gp in plan.gimbals)
        stop += 1
    missed = tuple(int(i) for i in np.flatnonzero(~done))
    return RowResult(
        stops=stop,
        moves=stop,
        treated=int(done.sum()),
        missed=missed,
        makespans_s=tuple(makespans),
        serial_s=tuple(serial),
        travel_s=travel,
        dwell_s=dwell,
        platform_s=stop * step_time_s,
        overhead_s=stop * overhead_per_stop_s,
    )
