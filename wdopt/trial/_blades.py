"""A simulated field trial of the intra-row blades (Li 2015): recognition, location, cuts, weeds.

The machine: the rig's simulated discs, hitch and odometry with the trial's disturbances
(:func:`~wdopt.trial.machine.trial_devices`), its camera over the trial's field
(:func:`~wdopt.trial.machine.trial_camera`: bounce, frame scale) and a driver steering along the
rows: the tractor's lateral position weaves by ``steer_m`` (default 15 mm, a sinusoid of period
``STEER_PERIOD_M`` of travel with a seeded phase), which the hitch must follow. The rig's real
Li 2015 pipeline and blade controller run in closed loop on virtual time; the trial ends when the
last plant has passed the blades.

Scored from the simulated truth only (:mod:`._blades_truth`) with the paper's definitions:

- recognition (Li Table 2): a true crop is *recognised* when the controller planned a pass for it
  (a ``plan`` record) or, unable to reach it, lifted its disc for it (a ``late`` track) before it
  reached the blades, the track lying within ``MATCH_M`` (30 mm) along and across the row of the
  crop: twice Li's +-15 mm location error, far inside the 65 mm (weed-to-canopy margin plus
  the smallest crop canopy) that separates a crop from the nearest weed centre of the trial field,
  so a track near a crop is that crop's. A planned track matching no true crop is a non-crop
  recognised as a crop (``false_crops``); a second track of a crop already matched is counted
  ``duplicate_plans`` (not false: it is the crop). ``correct_recognition_rate = 1 - (false +
  unrecognised) / crops`` (clipped at 0).
- location (Li Table 1): for each recognised crop, the controller's distance of the crop ahead of
  the blade axis when it planned (its track x in its odometry frame minus the odometry reading
  then) minus the true one (true crop x minus the true distance then): vision, bounce and
  odometry slip; mean, sd, max |.| and the fraction within +-15 mm. The lateral offset: the crop's
  offset from its row line relative to the machine as the controller estimated it (its track y
  less its lateral position estimate) minus the truth then; and the law's predicted axis-to-stem
  offset against the true one abeam (vision plus the hitch's following).
- ``crop_cut_rate``: crops whose stem the lowered disc's solid part touched (signed distance of
  the stem centre < that crop's stem radius at some transit sample) over the crops that passed.
- ``weeds_removed_rate``: weeds inside the discs' bands (``field.bands_m``) whose centre the
  lowered disc's solid part covered at some transit sample, over the band's weeds that passed.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from wdopt._numeric import scalar
from wdopt.models import CutoutDisc
from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.session import open_session
from wdopt.trial import _blades_truth as truth
from wdopt.trial._blades_score import Plans, score
from wdopt.trial.field import TrialField
from wdopt.trial.machine import frame_shape, trial_camera, trial_devices, trial_speed_m_per_s
from wdopt.trial.options import TrialOptions
from wdopt.trial.result import TrialRun

if TYPE_CHECKING:
    from wdopt.rigs import Rig

STEER_M = 0.015  # the tractor's lateral weave amplitude (a driver along the rows), metres
STEER_PERIOD_M = 5.0  # its period in travel, metres


def steering(amplitude_m: float, seed: int) -> Callable[[float], float]:
    """The tractor's true lateral position against travelled distance (module docstring), m."""
    phase = float(np.random.default_rng([int(seed), 31]).uniform(0.0, 2 * math.pi))
    a = float(amplitude_m)
    return lambda d_m: a * math.sin(2 * math.pi * d_m / STEER_PERIOD_M + phase)


def never_late() -> float:
    """The run loop's timer: the trial judges control, not this computer's speed."""
    return 0.0


def run_blades_trial(
    rig: Rig, field: TrialField, opts: TrialOptions, seed: int, *, keep: bool = False,
    timer: Callable[[], float] = time.perf_counter, session_options: dict | None = None,
    steer_m: float = STEER_M,
) -> TrialRun:  # fmt: skip
    """Run one blade trial over ``field`` and score it (module docstring).

    Args:
        rig: a rig with cut-out discs (Li 2015).
        field: the trial's field (:func:`~wdopt.trial.field.trial_field`).
        opts: the trial's options; seed: the trial's seed (devices, camera, steering).
        keep: return the trial's trace too.
        timer: wall clock of ``wall_s``.
        session_options: keyword options of the blade controller.
        steer_m: amplitude of the tractor's lateral weave, metres (>= 0).

    Raises:
        ValueError: ``steer_m`` negative or not finite, or a rig without cut-out discs.
    """
    if not (math.isfinite(steer_m) and steer_m >= 0.0):
        raise ValueError(f"run_blades_trial: steer_m must be finite and >= 0 m, got {steer_m}")
    if not isinstance(rig.blade, CutoutDisc):
        raise ValueError(f"{rig.source}: run_blades_trial needs a [blade] of cut-out discs")
    wall0 = timer()
    clock = VirtualClock()
    hw = trial_devices(rig, opts, seed, clock)
    steer = steering(steer_m, seed)
    cam = trial_camera(rig, field, opts, seed, lateral_offset_m=steer)
    xs = [p.x_m for p in field.layout.plants]
    end_m = max(xs) + scalar(rig.blade.radius_m) + truth.TRANSIT_MARGIN_M + 0.05
    t_s: list[float] = []
    d_m: list[float] = []
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="image is .* scaling the camera model")
        s = open_session(rig, source=cam, devices=hw, clock=clock, seed=seed, timer=never_late,
                         options=dict(session_options or {}),
                         frame_shape=frame_shape(rig, opts))  # fmt: skip
        try:
            plans = Plans.listen(s, hw.odometry)

            def done() -> bool:
                t_s.append(clock.now_s())
                d_m.append(hw.odometry.true_distance_m())
                return d_m[-1] >= end_m

            s.runner.run(until=done)
        finally:
            s.close()
    d = np.array(d_m)
    track = truth.Track(np.array(t_s), d, np.array([steer(x) for x in d]))
    outcome, counts, trace = score(rig, s, hw, field, track, plans, steer, keep=keep)
    return TrialRun(
        rig=str(rig.source), kind="blades", seed=int(seed),
        speed_m_per_s=trial_speed_m_per_s(rig, opts), outcome=outcome, counts=counts,
        sim_time_s=float(track.t_s[-1] - track.t_s[0]), distance_m=float(d[-1]),
        wall_s=float(timer() - wall0), frames=int(s.runner.stats.frames),
        faults=dict(s.events.faults), trace=trace,
    )  # fmt: skip
