"""The blade controller's settings from the rig and its options, and its own input checks.

Validation at the edge (STYLE.md section 5): a rig or option the controller cannot run with is one
ValueError naming the rig file or option, the value and the unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from wdopt._numeric import scalar
from wdopt.models import CutoutDisc

if TYPE_CHECKING:
    from wdopt.rigs import Rig

# Speed noise allowed on top of the acceleration limit between two readings (1 % jitter at 2 km/h
# is 6 mm/s per reading; six sigma of the difference of two).
SPEED_NOISE_M_PER_S = 0.05
# Readings in a row that agree before a ``speed`` fault clears, and the speed they must reach.
SPEED_SETTLE_READINGS = 5
SPEED_MOVING_M_PER_S = 0.02


@dataclass(frozen=True)
class BladeSettings:
    """What the controller runs with, SI (see :class:`.blades.BladeController` for each option).

    Attributes:
        units: discs, one per row; row_y_m: each row's line at zero offset (machine y, + left).
        spacing_min_m, stem_radius_m: the smallest plant spacing and the stem radius ([field]).
        spin_max, spin_ratio: the discs' spin limit (rad/s) and a fixed pass gearing (or None).
        latency_s, tick_s: actuation latency and control tick.
        has_hitch, hitch_speed: whether there is a hitch to command, its top speed (m/s).
    """

    units: int
    row_y_m: tuple[float, ...]
    spacing_min_m: float
    stem_radius_m: float
    spin_max: float
    spin_ratio: float | None
    margin_m: float
    gate_m: float
    accel_max: float
    bandwidth_m: float
    hitch_deadband_m: float
    crop_radius_max_m: float
    frame_gap_max_m: float
    track_capacity: int
    latency_s: float
    tick_s: float
    has_hitch: bool
    hitch_speed: float


def _positive(name: str, value: float, unit: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"BladeController: {name} must be finite and > 0 {unit}, got {value}")
    return v


def settings_for(
    rig: Rig,
    devices: Any,
    *,
    spin_ratio: float | None = None,
    spin_max_rad_per_s: float | None = None,
    position_margin_m: float = 0.015,
    gate_m: float | None = None,
    accel_max_m_per_s2: float = 3.0,
    offset_bandwidth_m: float = 0.1,
    hitch_deadband_m: float = 0.001,
    crop_radius_max_m: float = 0.1,
    frame_gap_max_m: float | None = None,
    track_capacity: int = 32,
) -> BladeSettings:
    """Check the rig, devices and options; return the settings.

    Raises:
        ValueError: the rig lacks what the controller needs, the devices do not match it, or an
            option is out of range (the message names it).
    """
    blade, f = rig.blade, rig.field
    if not isinstance(blade, CutoutDisc):
        raise ValueError(f"{rig.source}: BladeController needs a cut-out disc [blade]")
    if rig.camera is None or f.row_spacing_m is None or f.stem_radius_m is None:
        raise ValueError(f"{rig.source}: BladeController needs [camera] and [field] "
                         "row_spacing_mm and stem_radius_mm")  # fmt: skip
    units = int(blade.units)
    rows = units if f.rows is None else int(f.rows)
    if rows != units:
        raise ValueError(f"{rig.source}: [field] rows ({rows}) must equal [blade] units "
                         f"({units}): one disc per row")  # fmt: skip
    if devices.discs is None or int(devices.discs.units) != units:
        have = None if devices.discs is None else devices.discs.units
        raise ValueError(f"BladeController: the devices need discs with {units} units "
                         f"([blade] units), got {have}")  # fmt: skip
    lo = f.plant_spacing_min_m
    if lo is None and f.plant_spacing_m is not None:
        lo = 0.9 * float(f.plant_spacing_m)
    if lo is None:
        raise ValueError(f"{rig.source}: BladeController needs [field] plant_spacing_min_mm "
                         "or plant_spacing_mm")  # fmt: skip
    spacing = float(lo)
    if spin_max_rad_per_s is None:
        drive_max = None if blade.drive is None else blade.drive.spin_max_rad_per_s
        spin_max_rad_per_s = 3.0 * scalar(blade.spin_rad_per_s) if drive_max is None else scalar(
            drive_max)  # fmt: skip
    if int(track_capacity) < 2 * units:
        raise ValueError(f"BladeController: track_capacity must be >= {2 * units} (two per "
                         f"row), got {track_capacity}")  # fmt: skip
    c = rig.control
    latency = 0.0 if c is None or c.actuation_latency_s is None else float(c.actuation_latency_s)
    return BladeSettings(
        units=units,
        row_y_m=tuple(((rows - 1) / 2 - j) * float(f.row_spacing_m) for j in range(rows)),
        spacing_min_m=spacing,
        stem_radius_m=float(f.stem_radius_m),
        spin_max=_positive("spin_max_rad_per_s", spin_max_rad_per_s, "rad/s"),
        spin_ratio=None if spin_ratio is None else _positive("spin_ratio", spin_ratio, ""),
        margin_m=_positive("position_margin_m", position_margin_m, "m"),
        gate_m=_positive("gate_m", 0.25 * spacing if gate_m is None else gate_m, "m"),
        accel_max=_positive("accel_max_m_per_s2", accel_max_m_per_s2, "m/s^2"),
        bandwidth_m=_positive("offset_bandwidth_m", offset_bandwidth_m, "m"),
        hitch_deadband_m=_positive("hitch_deadband_m", hitch_deadband_m, "m"),
        crop_radius_max_m=_positive("crop_radius_max_m", crop_radius_max_m, "m"),
        frame_gap_max_m=_positive(
            "frame_gap_max_m", 0.5 * spacing if frame_gap_max_m is None else frame_gap_max_m, "m"),
        track_capacity=int(track_capacity),
        latency_s=latency,
        tick_s=float(rig.runtime.tick_s),
        has_hitch=devices.hitch is not None and rig.hitch is not None,
        hitch_speed=0.0 if rig.hitch is None else float(rig.hitch.speed_m_per_s),
    )  # fmt: skip


class SpeedCheck:
    """The tractor cannot change speed faster than ``accel_max``: a trusted speed that does is a
    ``speed`` fault (an encoder that stalls reads speed 0 at once; the odometry check, which
    predicts from the last trusted reading, sees it only after ``odometry_stall``). It clears after
    ``SPEED_SETTLE_READINGS`` readings that agree with each other at a moving speed.
    """

    def __init__(self, accel_max_m_per_s2: float) -> None:
        self.accel_max = accel_max_m_per_s2
        self.reset()

    def reset(self) -> None:
        self._prev: tuple[float, float] | None = None
        self._agree = 0

    def check(self, t_s: float, speed_m_per_s: float, *, faulted: bool) -> tuple[str, bool]:
        """Judge one trusted reading; return (why it is a new fault or "", whether a fault ends)."""
        prev, self._prev = self._prev, (t_s, speed_m_per_s)
        if prev is None:
            return "", False
        dt = max(t_s - prev[0], 0.0)
        plausible = abs(speed_m_per_s - prev[1]) <= self.accel_max * dt + SPEED_NOISE_M_PER_S
        if not faulted:
            if plausible:
                return "", False
            self._agree = 0
            return f"speed {prev[1]:.3f} -> {speed_m_per_s:.3f} m/s in {dt * 1e3:.0f} ms", False
        moving = speed_m_per_s >= SPEED_MOVING_M_PER_S
        self._agree = self._agree + 1 if plausible and moving else 0
        return "", self._agree >= SPEED_SETTLE_READINGS
