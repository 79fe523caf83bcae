"""A simulated tray trial of the laser gimbal robot (Xiong 2017 sec. 4, Table 1).

The machine: the rig's stop-and-go platform with its two gimbals and lasers
(:func:`~wdopt.trial.machine.trial_devices`), the rig camera at its frame rate over the trial's
tray (:func:`~wdopt.trial.machine.trial_camera`: ``frame_scale``, the bouncing mount), the rig's
Xiong vision pipeline and the laser controller (:mod:`wdopt.runtime.controllers.laser`), all on
virtual time. It runs until the controller reports it finished the tray (a frame with no
untreated weed at or ahead of the coverage area), or a time limit. The machine starts with its
first stop's coverage area at the rear edge of the tray (the tray's rearmost canopy), as the
paper's robot worked the whole tray: the platform only moves forward, so a weed behind the first
coverage area would never be reached. The platform steps the rig's ``[platform] step`` (the
paper's 214 mm, 14 mm more than the gimbals' 200 mm coverage along travel, so strips between the
stops' coverage areas are reached by no stop) unless ``session_options`` set ``step_m``, at the
rig's speed (its step over its step time, 0.137 m/s) or ``TrialOptions.speed_m_per_s`` if given.

Scoring uses only the simulated truth: the true plants (``field.layout``), every on interval the
simulated lasers recorded, where each gimbal's beam met the ground at every tick (the gimbal's own
angles through its exact model, placed at the platform's true position) and the platform's true
stops. Our reading of the paper's definitions:

- **Hit** (Table 1's successful rate = (weeds - missed weeds) / weeds; the paper counts a weed
  missed when the laser did not treat it and gives no tolerance): a laser interval of at least the
  rig's dwell (0.64 s) whose beam, at every tick while on, lies inside that weed's true canopy
  (the rendered shape: the clover's lobes, or the disc), not the paper's 1.97 mm error or the
  controller's 2 mm pointing tolerance. ``hit_rate`` = weeds hit / weeds on the tray.
- **Pointing error** (sec. 4.1: the distance from the marked laser spot to the target circle's
  centre): per treated weed (one that got a full dwell), the mean distance of its first full
  dwell's beam points from the weed's true centre; ``pointing_error_mean_m``, ``_sd_m``,
  ``_max_m`` over the treated weeds. A laser interval treats the true weed nearest its mean beam
  point when within that weed's radius plus ``STRAY_M`` (half the tray's 10 mm clearance between
  plants); else it is a stray dwell.
- **Tray time** (Table 1's weeding time, 41.31 s mean for 36 weeds): from the start until the
  controller finished the tray (NaN if it did not within the limit); ``weeding_speed_m_per_s``:
  the tray length over it (the paper's 29 mm/s).
- **Crops hit**: crops with a laser beam inside their canopy at any tick (must be 0).
- **Misses by cause** (each weed not hit, the first that applies): ``missed_unreachable`` (its
  centre lies in no gimbal's coverage area at any stop the platform made), ``missed_not_detected``
  (no weed the pipeline reported lies within ``max(radius, 10 mm)`` of it, placed with the
  odometry), ``missed_off_canopy`` (a full dwell treated it, but the beam left its canopy),
  ``missed_not_treated`` (seen and reachable, no full dwell).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from wdopt._numeric import scalar
from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.controllers.laser import LaserController
from wdopt.runtime.session import AtTrueDistance, open_session
from wdopt.trial._laser_score import BeamProbe, score_lasing
from wdopt.trial.field import TrialField
from wdopt.trial.machine import frame_shape, trial_camera, trial_devices, trial_speed_m_per_s
from wdopt.trial.options import TrialOptions
from wdopt.trial.result import Trace, TrialRun

if TYPE_CHECKING:
    from wdopt.rigs import Rig
    from wdopt.vision.frame import FrameResult

KIND = "laser"


def _never_late() -> float:
    """The run loop's tick timer: reads 0, so no tick overruns (the trial judges control, not
    this computer's speed)."""
    return 0.0


def time_limit_s(step_time_s: float, n_weeds: int, n_stops: int) -> float:
    """The virtual time a tray run may take before it is cut off: 30 s, plus per stop two
    platform steps' time, plus per weed 2 s (three dwells and the moves; the paper: 1.15 s a
    weed, stops included)."""
    return 30.0 + 2.0 * step_time_s * n_stops + 2.0 * n_weeds


def start_offset_m(rig: Rig, field: TrialField) -> float:
    """World x of the machine at the start: its first coverage area's rear edge on the tray's
    rearmost canopy (module docstring)."""
    x_rear = min(p.x_m - p.radius_m for p in field.layout.plants)
    return x_rear - min(scalar(g.reach_x_min_m) for g in rig.gimbals)


def run_laser_trial(
    rig: Rig,
    field: TrialField,
    opts: TrialOptions,
    seed: int,
    *,
    keep: bool = False,
    timer: Callable[[], float] = time.perf_counter,
    session_options: dict[str, Any] | None = None,
) -> TrialRun:
    """Run one tray trial of a laser gimbal rig and score it (module docstring).

    Args:
        rig: a rig with [[gimbal]]s, a [laser], a [platform] and a [camera] (Xiong 2017).
        field: the trial's tray (:func:`~wdopt.trial.field.trial_field`).
        opts: the trial's disturbances (the camera's bounce and frame scale apply here).
        seed: the trial seed (devices, camera noise and bounce).
        keep: return the trial's trace.
        timer: wall-clock timer for ``wall_s`` (called at the start, at the first tick and at
            the end: the start-up is the first two apart).
        session_options: further laser controller options (e.g. ``{"step_m": 0.2}``).

    Returns:
        The trial's outcome, counts and (``keep``) trace, world frame of ``field``.

    Raises:
        ValueError: the rig is not a laser rig on a platform with a camera.
    """
    t_wall0 = timer()
    if not rig.gimbals or rig.laser is None or rig.platform is None or rig.camera is None:
        raise ValueError(f"{rig.source}: a laser trial needs [[gimbal]]s, a [laser], a "
                         "[platform] and a [camera]")  # fmt: skip
    x0 = start_offset_m(rig, field)
    clock = VirtualClock()
    hw = trial_devices(rig, opts, seed, clock)
    cam = trial_camera(rig, field, opts, seed)
    # The camera sees the field where the machine truly is: the platform's position (the sim
    # odometry's own true distance integrates the platform's speed on a 1 ms grid, and lags it
    # by up to a sample, 0.14 mm, per step).
    platform = hw.platform
    assert platform is not None
    if opts.speed_m_per_s is not None:  # the platform's steps at the trial's speed
        platform.speed = float(opts.speed_m_per_s)
    source = AtTrueDistance(cam, lambda: x0 + platform.position_m())
    options = {"frame_scale": opts.frame_scale, **(session_options or {})}
    s = open_session(rig, source=source, devices=hw, clock=clock, seed=seed, timer=_never_late,
                     options=options, frame_shape=frame_shape(rig, opts))  # fmt: skip
    try:
        c = s.controller
        if not isinstance(c, LaserController):
            raise ValueError(f"{rig.source}: not a laser rig (its controller is {c.name})")
        sightings: list[np.ndarray] = []  # the pipeline's weeds, odometry world frame
        detect = c.detect

        def seen(image: np.ndarray, *, distance_m: float) -> FrameResult:
            result = detect(image, distance_m=distance_m)
            pts = [(p.x_m + distance_m, p.y_m) for p in result.plants if p.cls == "weed"]
            sightings.append(np.asarray(pts, float).reshape(-1, 2))
            return result

        c.detect = seen  # type: ignore[method-assign]
        probe = BeamProbe(hw, x0)
        started: list[float] = []

        def until() -> bool:
            if not started:
                started.append(timer())
            probe()
            return bool(c.finished)

        n_weeds = len(field.layout.weeds)
        span = max(p.x_m for p in field.layout.plants) - min(p.x_m for p in field.layout.plants)
        n_stops = math.ceil(span / float(c.step_m)) + 2
        step_time = float(c.step_m) / float(platform.speed)
        s.runner.run(duration_s=time_limit_s(step_time, n_weeds, n_stops), until=until)
        probe()  # the beam after the last tick
    finally:
        s.close()
    seen_world = (np.concatenate(sightings) if sightings else np.zeros((0, 2))) + np.array(
        [x0, 0.0]
    )
    sc = score_lasing(rig, field.layout, hw, probe, seen_world, x0)
    finished = bool(c.finished)
    tray_s = float(c.finished_t_s) if finished else math.nan
    length = float(rig.field.tray_length_m or span)
    outcome = {
        **sc.outcome,
        "tray_time_s": tray_s,
        "weeding_speed_m_per_s": length / tray_s if finished and tray_s > 0 else math.nan,
    }
    counts = {**sc.counts, "finished": int(finished), "stops": int(c.counts["stops"]),
              "moves": int(c.counts["moves"])}  # fmt: skip
    trace = None
    if keep:
        b = c.book
        located = [*b.treated, *b.abandoned, *b.unreachable, *b.missed]
        det = np.asarray(located, float).reshape(-1, 2) + np.array([x0, 0.0])
        trace = Trace(crops=sc.crops, weeds=sc.weeds, crop_hit=sc.crop_hit,
                      weed_removed=sc.weed_hit, detections=det, tool_path=probe.path(),
                      band_m=())  # fmt: skip
    wall = timer() - t_wall0
    return TrialRun(
        rig=str(rig.source),
        kind=KIND,
        seed=int(seed),
        speed_m_per_s=trial_speed_m_per_s(rig, opts),
        outcome=outcome,
        counts=counts,
        sim_time_s=float(clock.now_s()),
        distance_m=float(platform.position_m()),
        wall_s=float(wall),
        frames=int(s.runner.stats.frames),
        faults=dict(s.events.faults),
        trace=trace,
    )
