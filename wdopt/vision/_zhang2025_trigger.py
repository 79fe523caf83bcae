"""Distance-triggered capture for Zhang et al. 2025 ("images taken at intervals on the basis of
vehicle speed information").

The paper adjusts the shooting time to the vehicle speed; triggering on travelled distance does the
same without a speed estimate: a frame is due every ``(1 - overlap) * footprint_length_m`` metres,
so consecutive frames overlap by ``overlap`` of the footprint at any speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

TriggerStatus = Literal["capture", "wait", "first", "bad_reading", "backwards", "jump"]


@dataclass(frozen=True)
class TriggerDecision:
    """What the trigger says about one odometry reading.

    Attributes:
        capture: True when a frame should be taken now.
        status: "first" (first good reading, capture), "capture", "wait", or a fault:
            "bad_reading" (NaN/inf), "backwards" (reading below the furthest good one), "jump"
            (a step longer than ``max_step_m``, held until a second reading confirms it).
        distance_m: the reading in metres (NaN for a non-finite reading).
        step_m: travel since the previous good reading (NaN when there is none).
        since_capture_m: travel since the last capture (at this reading).
        overlap: overlap fraction of a frame captured now with the previous one (NaN if none).
        message: why a reading was rejected, for the fault log.
    """

    capture: bool
    status: TriggerStatus
    distance_m: float
    step_m: float = math.nan
    since_capture_m: float = math.nan
    overlap: float = math.nan
    message: str = ""


class DistanceTrigger:
    """Say when to capture so consecutive frames overlap by a chosen fraction of the footprint.

    Feed it the odometer after every reading: :meth:`update` with metres, or :meth:`update_ticks`
    with the cumulative encoder count (metres per tick given at construction). Readings are
    cumulative; the trigger keeps the furthest good reading as its reference, so a reading that
    goes backwards or is not finite is reported and ignored (a later good reading is measured from
    the last good one, and a machine that backs up triggers again only once it has passed the
    ground it already imaged). A step longer than ``max_step_m`` is held as a suspected glitch and
    accepted only when the next reading continues from it.

    Capture happens at the reading nearest the target distance: with the last reading interval
    ``s``, a frame is taken once the reading is within ``s / 2`` of the target, which halves the
    overlap error of "first reading past the target" at any constant speed and adapts at once to a
    speed change (the interval is re-measured at every reading).

    Args:
        footprint_length_m: ground length of one frame along the direction of travel (> 0).
        overlap: wanted overlap of consecutive frames as a fraction of the footprint, in [0, 1).
        metres_per_tick: encoder scale for :meth:`update_ticks` (> 0), or None.
        max_step_m: longest plausible step between two readings; default one footprint length
            (a longer step could not be stitched anyway).
    """

    def __init__(
        self,
        footprint_length_m: float,
        *,
        overlap: float = 0.4,
        metres_per_tick: float | None = None,
        max_step_m: float | None = None,
    ) -> None:
        if not (math.isfinite(footprint_length_m) and footprint_length_m > 0.0):
            raise ValueError(f"footprint_length_m must be > 0, got {footprint_length_m} m")
        if not (math.isfinite(overlap) and 0.0 <= overlap < 1.0):
            raise ValueError(f"overlap must be in [0, 1), got {overlap}")
        if metres_per_tick is not None and not (
            math.isfinite(metres_per_tick) and metres_per_tick > 0.0
        ):
            raise ValueError(f"metres_per_tick must be > 0, got {metres_per_tick} m")
        self.footprint_length_m = float(footprint_length_m)
        self.overlap = float(overlap)
        self.step_m = (1.0 - self.overlap) * self.footprint_length_m
        self.metres_per_tick = metres_per_tick
        self.max_step_m = self.footprint_length_m if max_step_m is None else float(max_step_m)
        self.faults = 0
        self.reset()

    def reset(self) -> None:
        """Forget all readings (a new row): the next good reading captures."""
        self._last: float | None = None  # furthest good reading
        self._last_capture: float | None = None
        self._interval = 0.0  # last good reading interval (m), for nearest-reading capture
        self._pending: float | None = None  # a suspected jump awaiting confirmation

    def update_ticks(self, ticks: float) -> TriggerDecision:
        """Feed a cumulative encoder count; see :meth:`update`."""
        if self.metres_per_tick is None:
            raise ValueError("update_ticks needs metres_per_tick at construction")
        return self.update(float(ticks) * self.metres_per_tick)

    def update(self, distance_m: float) -> TriggerDecision:
        """Feed a cumulative odometer reading (metres); return whether to capture now."""
        d = float(distance_m)
        if not math.isfinite(d):
            return self._fault("bad_reading", d, f"odometry reading {d} m is not finite")
        if self._last is None:
            self._last = self._last_capture = d
            return TriggerDecision(True, "first", d, since_capture_m=0.0)
        step = d - self._last
        if step < 0.0:
            self._pending = None
            return self._fault("backwards", d, f"odometry went back {-step:.4g} m", step)
        if step > self.max_step_m:
            confirmed = self._pending is not None and 0.0 <= d - self._pending <= self.max_step_m
            if not confirmed:
                self._pending = d
                return self._fault(
                    "jump", d, f"odometry step {step:.4g} m > max_step_m {self.max_step_m:.4g} m "
                    "(held until the next reading confirms it)", step)  # fmt: skip
            # Confirmed: the machine really travelled that far (readings were lost). Take the
            # frame now; the overlap with the previous one is lost and the outputs say so.
            step = d - self._pending if self._pending is not None else step
        self._pending = None
        self._last = d
        self._interval = step
        assert self._last_capture is not None
        since = d - self._last_capture
        target = self.step_m
        if since + 0.5 * self._interval >= target:
            self._last_capture = d
            overlap = 1.0 - since / self.footprint_length_m
            return TriggerDecision(True, "capture", d, step, since, overlap)
        return TriggerDecision(False, "wait", d, step, since)

    def _fault(
        self, status: TriggerStatus, d: float, message: str, step: float = math.nan
    ) -> TriggerDecision:
        self.faults += 1
        since = math.nan if self._last_capture is None else d - self._last_capture
        return TriggerDecision(False, status, d, step, since, message=message)
