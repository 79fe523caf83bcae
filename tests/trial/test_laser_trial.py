"""The Xiong 2017 laser tray trial (wdopt/trial/_laser.py, scoring in _laser_score.py).

Two trials of seed 0 are shared (module fixtures): the default options and a still camera; the
first compiles the controller's plan law and the rig's pipeline, the rest take about a second each.
The scoring's definitions are checked on hand-made laser records (no run).
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from wdopt import rigs
from wdopt.runtime.field import FieldLayout
from wdopt.trial import _laser_score as score
from wdopt.trial._laser import run_laser_trial
from wdopt.trial.field import trial_field
from wdopt.trial.options import TrialOptions
from wdopt.vision.synthetic import GroundPlant

ROOT = Path(__file__).resolve().parents[2]
RIG = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml")
DWELL_S = float(RIG.laser.dwell_s)
OPTS = TrialOptions()
STILL = OPTS.replace(height_vibration_m=0.0, tilt_vibration_rad=0.0)
SEED = 0
slow = pytest.mark.slow  # runs a trial (the first compiles the plan law and pipeline, ~18 s)


def run(opts=OPTS, seed=SEED, **kw):
    return run_laser_trial(RIG, trial_field(RIG, opts, seed), opts, seed, **kw)


@pytest.fixture(scope="module")
def trial():
    return run(keep=True)


@pytest.fixture(scope="module")
def still():
    return run(STILL)


@slow
def test_outcome_counts_and_trace(trial):
    o, c = trial.outcome, trial.counts
    assert trial.kind == "laser" and trial.speed_m_per_s == 0.137  # the rig's [travel] speed
    assert c["weeds"] == 36 and c["crops"] == 4 and c["finished"] == 1
    assert o["hit_rate"] == pytest.approx(c["weeds_hit"] / c["weeds"])
    assert 0.8 <= o["hit_rate"] <= 1.0
    misses = ("missed_unreachable", "missed_not_detected", "missed_off_canopy",
              "missed_not_treated")  # fmt: skip
    assert c["weeds_hit"] + sum(c[k] for k in misses) == c["weeds"]
    assert c["weeds_hit"] <= c["weeds_treated"] <= c["weeds_detected"] <= c["weeds"]
    assert c["crops_hit"] == 0 and o["crop_hit_rate"] == 0.0
    assert c["dwells"] == c["weeds_treated"] and c["stray_dwells"] == 0 and trial.faults == {}
    assert 0.0 < o["pointing_error_mean_m"] <= o["pointing_error_max_m"] < 0.015
    # Tray time: every stop's dwells of the busier gimbal plus the platform's steps, and
    # well under the paper's 41.31 s (no MATLAB, serial line or 0.12 s segmentation here).
    steps_s = c["moves"] * 1.56  # the platform's step time
    assert steps_s + 0.5 * c["dwells"] * DWELL_S < o["tray_time_s"] < 41.31
    assert o["weeding_speed_m_per_s"] == pytest.approx(1.2 / o["tray_time_s"])
    assert trial.sim_time_s == pytest.approx(o["tray_time_s"], abs=0.02)
    assert trial.distance_m == pytest.approx(c["moves"] * 0.214)
    assert trial.frames == c["stops"] == c["moves"] + 1
    tr = trial.trace
    assert tr.weeds.shape == (36, 2) and tr.crops.shape == (4, 2) and tr.band_m == ()
    assert int(tr.weed_removed.sum()) == c["weeds_hit"] and not tr.crop_hit.any()
    # The beam while on: about a dwell of ticks per treated weed, each near a true weed.
    assert len(tr.tool_path) >= c["dwells"] * 0.9 * DWELL_S / RIG.runtime.tick_s
    near = np.hypot(*(tr.tool_path[:, None, :] - tr.weeds[None]).transpose(2, 0, 1)).min(1)
    assert near.max() <= 0.015
    # What the controller located lies on true weeds, in the field's frame.
    d = np.hypot(*(tr.detections[:, None, :] - tr.weeds[None]).transpose(2, 0, 1)).min(1)
    assert len(tr.detections) >= c["weeds_treated"] and np.all(d < 0.012), d


@slow
def test_same_seed_same_outcome(trial):
    again = run()
    assert again.outcome == trial.outcome and again.counts == trial.counts


@slow
def test_the_camera_bounce_costs_pointing_accuracy(trial, still):
    # Still camera: the pipeline's centroid and the servo step (0.43 mm) only.
    assert still.outcome["pointing_error_max_m"] < 0.002
    assert still.counts["missed_off_canopy"] == 0
    assert trial.outcome["pointing_error_mean_m"] > 2.0 * still.outcome["pointing_error_mean_m"]
    assert trial.outcome["pointing_error_max_m"] > still.outcome["pointing_error_max_m"] + 0.002


@slow
def test_steps_within_the_coverage_reach_every_weed(still):
    # The rig's 214 mm step leaves 14 mm strips no stop reaches; 200 mm steps leave none.
    assert still.counts["missed_unreachable"] >= 1
    assert still.counts["weeds_reachable"] + still.counts["missed_unreachable"] == 36
    full = run(STILL, session_options={"step_m": 0.2})
    assert full.counts["missed_unreachable"] == 0 and full.counts["weeds_reachable"] == 36
    assert full.outcome["hit_rate"] > still.outcome["hit_rate"]


@slow
def test_a_faster_platform_finishes_sooner(still):
    fast = run(STILL.replace(speed_m_per_s=0.3))
    assert fast.speed_m_per_s == 0.3 and fast.counts["moves"] == still.counts["moves"]
    saved = still.counts["moves"] * 0.214 * (1 / (0.214 / 1.56) - 1 / 0.3)
    assert fast.outcome["tray_time_s"] == pytest.approx(still.outcome["tray_time_s"] - saved,
                                                        abs=0.5)  # fmt: skip


def _fake(intervals, beams, plants):
    """Devices after a run: one laser with ``intervals``, a beam at ``beams[i]`` during each, a
    platform that never moved."""
    samples = []
    for (a, b), (x, y) in zip(intervals, beams, strict=True):
        samples += [(t, True, x, y) for t in np.arange(a, b + 1e-9, 0.01)]
    clock = SimpleNamespace(now_s=lambda: 10.0)
    hw = SimpleNamespace(platform=SimpleNamespace(clock=clock, moves=[]),
                         lasers=[SimpleNamespace(intervals=intervals)])  # fmt: skip
    probe = score.BeamProbe(hw, 0.0, samples=[samples])
    return hw, probe, FieldLayout(tuple(plants))


def test_hit_needs_a_full_dwell_inside_the_canopy():
    on = GroundPlant(0.0, 0.1, 0.01, 3, "weed")  # clover: lobe tips at 10 mm, notches at 4.5 mm
    notch = GroundPlant(0.05, 0.1, 0.01, 3, "weed")
    short = GroundPlant(-0.05, 0.1, 0.01, 0, "weed")
    far = GroundPlant(0.3, 0.1, 0.01, 0, "weed")  # out of every coverage area: unreachable
    crop = GroundPlant(0.0, -0.15, 0.04, 5, "crop")
    # Notch direction of a 3-lobed weed at rotation 0: |cos(1.5 phi)| = 0 at phi = 60 deg.
    dx, dy = 0.007 * math.cos(math.pi / 3), 0.007 * math.sin(math.pi / 3)
    intervals = [(1.0, 1.0 + DWELL_S), (2.0, 2.0 + DWELL_S), (3.0, 3.3), (4.0, 4.0 + DWELL_S)]
    beams = [(0.0012, 0.1), (0.05 + dx, 0.1 + dy), (-0.05, 0.1), (0.0, -0.15)]
    hw, probe, layout = _fake(intervals, beams, [on, notch, short, far, crop])
    seen = np.array([(0.0, 0.1), (0.05, 0.1), (-0.05, 0.1)])
    sc = score.score_lasing(RIG, layout, hw, probe, seen, 0.0)
    c, o = sc.counts, sc.outcome
    assert sc.weed_hit.tolist() == [True, False, False, False]
    assert c["missed_off_canopy"] == c["missed_not_treated"] == c["missed_unreachable"] == 1
    assert c["weeds_treated"] == 2 and c["weeds_detected"] == 3 and c["stray_dwells"] == 1
    assert c["crops_hit"] == 1 and sc.crop_hit.tolist() == [True]
    assert o["hit_rate"] == 0.25
    assert o["pointing_error_mean_m"] == pytest.approx((0.0012 + 0.007) / 2)
    assert o["pointing_error_max_m"] == pytest.approx(0.007)
    assert score.inside(notch, np.array([(0.05 + dx, 0.1 + dy)])).tolist() == [False]
    assert score.inside(on, np.array([(0.009, 0.1)])).tolist() == [True]  # along a lobe


def test_a_rig_without_gimbals_is_refused():
    li = rigs.load(ROOT / "rigs" / "li2015_intrarow.toml")
    with pytest.raises(ValueError, match=r"a laser trial needs \[\[gimbal\]\]s"):
        run_laser_trial(li, trial_field(li, OPTS, 0), OPTS, 0)
