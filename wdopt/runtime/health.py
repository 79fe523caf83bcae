"""Plausibility checks of the run loop's inputs: odometry and frames.

Each check returns "" for a usable input or a short reason, which the run loop logs and counts and
hands the controller, whose tools then go to their safe state (:mod:`wdopt.runtime.controller`).
Thresholds are rig data (``[runtime]``, :class:`wdopt.rigs.Runtime`).
"""

from __future__ import annotations

import math

import numpy as np

from wdopt.runtime.devices import OdometryReading
from wdopt.runtime.frames import Frame

# A reading this far behind the last trusted one is running backwards (two 0.5 mm encoder ticks).
BACKWARDS_TOLERANCE_M = 1e-3
# Readings in a row that agree with each other before a faulted odometry is trusted again.
RECOVERY_READINGS = 5
# Darkest frame accepted: the brightest channel value anywhere, and the spread of the grey levels.
BLACK_MAX_LEVEL = 12
BLACK_MIN_STD = 1.0


class OdometryMonitor:
    """Judge odometry readings against the last trusted one.

    Faults: the source's own (``ok`` False), non-finite values, running backwards (the distance
    falls, or the speed is negative), a jump (the distance is further than ``jump_m`` from the one
    predicted by the last trusted distance and speed), and a stall on a machine that should be
    moving (``moving`` True: distance unchanged and speed near zero for ``stall_s``; a stop-and-go
    platform passes ``moving`` False). After a fault, ``RECOVERY_READINGS`` readings that agree with
    each other (each a plausible step from the previous) are needed before the odometry is trusted
    again; the distance may then have a new origin, and ``epoch`` counts such restarts so a
    controller drops what it stored in the old one.

    Args:
        jump_m: largest plausible deviation from the predicted distance, metres.
        stall_s: how long a moving machine's encoder may stand still, seconds.
        moving: whether the machine is expected to move all the time.
        speed_min_m_per_s: below this, a moving machine counts as standing.
    """

    def __init__(
        self, *, jump_m: float, stall_s: float, moving: bool, speed_min_m_per_s: float = 0.02
    ) -> None:
        self.jump_m = float(jump_m)
        self.stall_s = float(stall_s)
        self.moving = moving
        self.speed_min = float(speed_min_m_per_s)
        self.epoch = 0
        self._last: OdometryReading | None = None  # last trusted reading
        self._moved_s: float | None = None
        self._faulted = False
        self._agree = 0
        self._prev: OdometryReading | None = None  # previous raw reading while faulted

    @property
    def faulted(self) -> bool:
        return self._faulted

    def _step_fault(self, a: OdometryReading, r: OdometryReading) -> str:
        """Why ``r`` is not a plausible successor of ``a`` ("" if it is)."""
        if r.distance_m < a.distance_m - BACKWARDS_TOLERANCE_M or r.speed_m_per_s < 0.0:
            return f"odometry running backwards ({a.distance_m:.4f} -> {r.distance_m:.4f} m)"
        dt = max(r.t_s - a.t_s, 0.0)
        v = max(a.speed_m_per_s, r.speed_m_per_s)
        predicted = a.distance_m + v * dt
        if (
            abs(r.distance_m - predicted)
            > self.jump_m + 0.5 * abs(r.speed_m_per_s - a.speed_m_per_s) * dt
        ):
            return (
                f"odometry jump ({r.distance_m - predicted:+.3f} m from the predicted "
                f"{predicted:.3f} m)"
            )
        return ""

    def check(self, r: OdometryReading) -> str:
        """Return "" if ``r`` is trusted, else the fault (and remember the state)."""
        why = ""
        if not r.ok:
            why = f"odometry fault: {r.fault or 'not ok'}"
        elif not (math.isfinite(r.distance_m) and math.isfinite(r.speed_m_per_s)):
            why = "odometry non-finite"
        if self._faulted:
            return why or self._recover(r)
        if not why and self._last is not None:
            why = self._step_fault(self._last, r)
        if not why and self.moving:
            moved = (
                self._last is None
                or r.distance_m != self._last.distance_m
                or abs(r.speed_m_per_s) >= self.speed_min
            )
            if moved or self._moved_s is None:
                self._moved_s = r.t_s
            elif r.t_s - self._moved_s >= self.stall_s:
                why = f"odometry stalled ({r.t_s - self._moved_s:.2f} s without motion)"
        if why:
            self._faulted, self._agree, self._prev = True, 0, None
            return why
        self._last = r
        return ""

    def _recover(self, r: OdometryReading) -> str:
        ok = self._prev is not None and not self._step_fault(self._prev, r)
        moving_ok = not self.moving or abs(r.speed_m_per_s) >= self.speed_min
        self._agree = self._agree + 1 if ok and moving_ok else 0
        self._prev = r
        if self._agree >= RECOVERY_READINGS:
            self._faulted, self._last, self._moved_s = False, r, None
            self.epoch += 1
            return ""
        return "odometry recovering"


class FrameMonitor:
    """Judge frames: missing, corrupt (not an (H, W, 3) uint8 image of the expected size), black,
    late (older than ``max_age_s`` when it arrives), duplicated (the index or time of the previous
    frame again).

    Args:
        max_age_s: oldest acceptable frame age, seconds.
        shape: expected (height, width), or None to accept any size.
    """

    def __init__(self, *, max_age_s: float, shape: tuple[int, int] | None = None) -> None:
        self.max_age_s = float(max_age_s)
        self.shape = shape
        self._last: tuple[int, float] | None = None

    def check(self, frame: Frame, now_s: float) -> str:
        """Return "" for a usable frame, else why not."""
        img = frame.image
        if img is None:
            return f"frame {frame.name or frame.index}: {frame.fault or 'missing'}"
        key = (frame.index, frame.t_s)
        if self._last is not None and (key[0] == self._last[0] or key[1] <= self._last[1]):
            return f"frame {frame.name or frame.index}: duplicate or out of order"
        self._last = key
        if (
            not isinstance(img, np.ndarray)
            or img.dtype != np.uint8
            or img.ndim != 3
            or img.shape[2] != 3
        ):
            what = getattr(img, "shape", type(img).__name__)
            dtype = getattr(img, "dtype", "")
            return f"frame {frame.name or frame.index}: corrupt (not HxWx3 uint8: {what} {dtype})"
        if self.shape is not None and img.shape[:2] != self.shape:
            return (
                f"frame {frame.name or frame.index}: corrupt (size {img.shape[1]}x{img.shape[0]}, "
                f"expected {self.shape[1]}x{self.shape[0]})"
            )
        age = now_s - frame.t_s
        if not math.isfinite(age) or age > self.max_age_s:
            return f"frame {frame.name or frame.index}: late ({age * 1e3:.0f} ms old)"
        small = img[::8, ::8]
        if int(small.max()) <= BLACK_MAX_LEVEL or float(small.std()) < BLACK_MIN_STD:
            return f"frame {frame.name or frame.index}: black or blank"
        return ""
