"""What a simulated field trial varies: the field's statistics and the machine's disturbances.

A trial (:mod:`wdopt.trial`) drives a rig's real runtime (simulated camera -> the rig's vision
pipeline -> its controller -> simulated devices, on virtual time) over a generated field and scores
what the tools did against the simulated truth. :class:`TrialOptions` holds everything a trial
draws or perturbs; a field value left ``None`` takes the rig's ``[field]`` / ``[travel]`` /
``[control]`` value. All SI. The defaults are our choices for a tilled field and a tractor-mounted
or self-propelled frame (the papers give none of them); every trial result states the options it
ran with.

Field (rows; a tray rig's field is its ``[field]`` tray, which only ``weeds`` and the seed change):

- ``length_m``: row length of the test area (Zhang 2025: 16 m; Li 2015's rows are 10 m here).
- ``spacing_m`` / ``spacing_spread_m``: crop spacing along the row, Gaussian cut at 3 sigma;
  None: the rig's plant spacing min/max as a uniform range.
- ``gap_rate``: probability that a crop position along the row is empty (a missing plant).
- ``weeds_per_m2``: weed density over the rows' band; ``in_row_weed_fraction``: the share of the
  weeds placed in the intra-row band of the tool (``|y - row| <= control width / 2``), the rest
  between the rows (the papers count weeds of the band their tool works).
- ``weed_radius_m``: (lo, hi) of the weeds' canopy radius, uniform.
- ``stem_radius_m`` / ``stem_radius_spread_rel``: the crops' stem radius (what a tool must not
  touch), Gaussian relative spread cut at 3 sigma; None: the rig's.
- ``texture``: soil texture amplitude, grey levels.

Machine:

- ``speed_m_per_s``: mean forward speed (None: the rig's); ``speed_jitter_rel``: 1-sigma relative
  deviation of the true speed, a sum of random sinusoids of periods around ``speed_jitter_period_s``
  (a driver or a cruise control holding the speed); the encoder's 1 % white jitter is on top.
- ``height_vibration_m``, ``tilt_vibration_rad``: 1-sigma bounce and pitch of the camera mount,
  drawn per frame (the frame's camera is perturbed, the controller's model is not).
- ``camera_tilt_bias_rad``, ``camera_height_bias_m``: the true camera's tilt and mount height
  minus the rig's (which the controller's model keeps): a mounting error, the same in every
  frame, on top of the bounce (0: the camera sits as the rig says).
- ``odometry_scale_rel``: 1-sigma wheel-slip scale error of the odometry, drawn per trial.
- ``latency_s``: the actuators' true latency (None: the rig's ``actuation_latency``, which the
  controller compensates; a different value is a latency the controller does not know).
- ``frame_scale``: frames rendered at this fraction of the camera's size (the controller is told).
- ``raster``: how the simulated camera draws plants: ``"polygon"`` (projected outlines, 2-3x
  faster on weedy fields) or ``"mask"`` (pixel centres tested against the shapes, the vision
  tests' pixels); they differ along outlines only, yet a pipeline's segmentation can tip on it
  (the field trial study's Xiong tray, seed 3).

Scoring:

- ``tine_working_width_m``: the width of soil a tine uproots weeds in (a weed is removed when a
  tine tip passes within half of it; None: the tine's own width, the rig's ``tine_width``). The
  papers do not give it; a spring tine 30 mm deep throws soil well beyond its own width, so the
  field trial study reports the weed control rate against it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

RASTERS = ("polygon", "mask")  # wdopt.runtime.sources._render.RASTERS
NONE_OR_POSITIVE = ("spacing_m", "stem_radius_m", "speed_m_per_s", "weeds_per_m2", "latency_s",
                    "tine_working_width_m")  # fmt: skip


@dataclass(frozen=True)
class TrialOptions:
    """The trial's field statistics and machine disturbances (module docstring)."""

    length_m: float = 10.0
    spacing_m: float | None = None
    spacing_spread_m: float = 0.0
    gap_rate: float = 0.0
    weeds_per_m2: float | None = None
    in_row_weed_fraction: float = 0.5
    weed_radius_m: tuple[float, float] = (0.004, 0.008)
    stem_radius_m: float | None = None
    stem_radius_spread_rel: float = 0.0
    texture: float = 20.0
    speed_m_per_s: float | None = None
    speed_jitter_rel: float = 0.03
    speed_jitter_period_s: float = 3.0
    height_vibration_m: float = 0.005
    tilt_vibration_rad: float = math.radians(0.3)
    camera_tilt_bias_rad: float = 0.0
    camera_height_bias_m: float = 0.0
    odometry_scale_rel: float = 0.005
    latency_s: float | None = None
    frame_scale: float = 0.5
    tine_working_width_m: float | None = None
    raster: str = "polygon"

    def __post_init__(self) -> None:
        def bad(name: str, need: str) -> ValueError:
            return ValueError(f"TrialOptions: {name} must be {need}, got {getattr(self, name)!r}")

        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "raster":
                if v not in RASTERS:
                    raise bad(f.name, f"one of {RASTERS}")
                continue
            if f.name == "weed_radius_m":
                lo, hi = (float(a) for a in v)
                if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
                    raise bad(f.name, "(lo, hi) with 0 < lo <= hi m")
                object.__setattr__(self, f.name, (lo, hi))
                continue
            if v is None:
                if f.name not in NONE_OR_POSITIVE:
                    raise bad(f.name, "a number")
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise bad(f.name, "a finite number")
            object.__setattr__(self, f.name, float(v))
        for name in ("length_m", "speed_jitter_period_s", "spacing_m", "stem_radius_m",
                     "speed_m_per_s", "tine_working_width_m"):  # fmt: skip
            v = getattr(self, name)
            if v is not None and not v > 0.0:
                raise bad(name, "> 0")
        for name in ("spacing_spread_m", "weeds_per_m2", "texture", "speed_jitter_rel",
                     "height_vibration_m", "tilt_vibration_rad", "odometry_scale_rel",
                     "stem_radius_spread_rel", "latency_s"):  # fmt: skip
            v = getattr(self, name)
            if v is not None and not v >= 0.0:
                raise bad(name, ">= 0")
        for name in ("gap_rate", "in_row_weed_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise bad(name, "in [0, 1]")
        if self.gap_rate >= 1.0:
            raise bad("gap_rate", "< 1 (a row needs crops)")
        if not abs(self.camera_tilt_bias_rad) < math.pi / 4:
            raise bad("camera_tilt_bias_rad", "within +-pi/4 rad (a mounting error, not a pose)")
        if not abs(self.camera_height_bias_m) < 1.0:
            raise bad("camera_height_bias_m", "within +-1 m (a mounting error, not a pose)")
        if not 0.0 < self.frame_scale <= 1.0:
            raise bad("frame_scale", "in (0, 1]")
        if self.speed_jitter_rel >= 0.3:
            raise bad("speed_jitter_rel", "< 0.3 (the machine keeps moving forward)")
        if self.stem_radius_spread_rel >= 1.0 / 3.0:
            raise bad("stem_radius_spread_rel", "< 1/3 (stems keep a positive radius)")
        if self.spacing_m is not None and not 3.0 * self.spacing_spread_m < self.spacing_m:
            raise bad("spacing_spread_m", "< spacing_m / 3 m")

    def replace(self, **changes: Any) -> TrialOptions:
        """A copy with ``changes`` (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The options as JSON-able SI values."""
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self).items()}  # fmt: skip
