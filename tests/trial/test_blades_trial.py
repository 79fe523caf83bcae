"""The blade trial (Li 2015) end to end: a short field through the real pipeline and controller.

One 0.8 m trial (6 crops, 20 weeds/m2) is shared by the fast tests; the reruns (determinism, an
actuation latency the controller does not know, weeds as large as the crops) are marked slow.
The first trial of the process pays the controller's start-up (~7 s here: the pass design and the
law's compilation); later ones take ~3 s.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wdopt.rigs import load
from wdopt.trial._blades import run_blades_trial, steering
from wdopt.trial._blades_score import error_stats
from wdopt.trial.field import trial_field
from wdopt.trial.options import TrialOptions

RIG_PATH = Path(__file__).resolve().parents[2] / "rigs" / "li2015_intrarow.toml"
OPTS = TrialOptions(length_m=0.8, weeds_per_m2=20.0)


@pytest.fixture(scope="module")
def rig():
    return load(RIG_PATH)


def _run(rig, opts, seed=0, **kw):
    return run_blades_trial(rig, trial_field(rig, opts, seed), opts, seed, **kw)


@pytest.fixture(scope="module")
def base(rig):
    return _run(rig, OPTS, keep=True)


def test_outcomes_in_range_and_the_paper_figures_met(base):
    o = base.outcome
    for name in ("recognition_rate", "correct_recognition_rate", "crop_cut_rate",
                 "weeds_removed_rate", "distance_error_within_15mm"):  # fmt: skip
        assert 0.0 <= o[name] <= 1.0, (name, o[name])
    # A clean short field at the rig's speed: every crop found and spared (Li: > 95 %).
    assert o["correct_recognition_rate"] >= 0.95
    assert o["crop_cut_rate"] == 0.0
    assert o["weeds_removed_rate"] > 0.5
    # Located within a few centimetres (Li: +-15 mm; the bounce adds to it here).
    assert o["distance_error_max_abs_m"] < 0.04
    assert abs(o["distance_error_mean_m"]) < 0.02
    assert o["lateral_offset_error_max_abs_m"] < 0.015
    assert o["axis_offset_error_max_abs_m"] < 0.015
    assert base.kind == "blades" and base.faults == {}
    assert base.speed_m_per_s == pytest.approx(1.5 / 3.6)
    assert base.distance_m > OPTS.length_m and base.sim_time_s > 0 and base.frames > 10
    assert base.distance_m == pytest.approx(base.speed_m_per_s * base.sim_time_s, rel=0.05)


def test_counts_are_consistent(base):
    c, o = base.counts, base.outcome
    assert c["crops"] == 6
    assert c["crops_recognised"] + c["unrecognised"] == c["crops"]
    assert c["correct_recognitions"] == max(c["crops"] - c["false_crops"] - c["unrecognised"], 0)
    assert o["recognition_rate"] == c["crops_recognised"] / c["crops"]
    assert o["crop_cut_rate"] == c["crops_cut"] / c["crops"]
    assert o["weeds_removed_rate"] == c["weeds_removed"] / c["weeds"]
    assert c["weeds"] > 0 and c["weeds_removed"] <= c["weeds"]
    assert all(isinstance(v, int) and v >= 0 for v in c.values())


def test_trace_shapes_and_detections_on_the_crops(base):
    tr = base.trace
    assert tr is not None
    assert tr.crops.shape == (6, 2) and tr.crop_hit.shape == (6,)
    assert tr.weeds.shape[1] == 2 and tr.weed_removed.shape == (len(tr.weeds),)
    assert int(tr.weed_removed.sum()) == base.counts["weeds_removed"]
    assert int(tr.crop_hit.sum()) == base.counts["crops_cut"]
    assert tr.detections.shape == (6, 2)
    near = np.min(np.linalg.norm(tr.detections[:, None] - tr.crops[None], axis=-1), axis=1)
    assert near.max() < 0.03
    k = len(tr.tool_path) // 3
    assert tr.tool_path.shape == (3 * k, 2) and k > 10
    # Each disc axis runs 100 mm left of its row, weaving with the tractor by <= 15 mm.
    for j, row_y in enumerate((0.5, 0.0, -0.5)):
        y = tr.tool_path[j * k : (j + 1) * k, 1]
        assert np.all(np.abs(y - (row_y + 0.1)) < 0.03)
    assert len(tr.band_m) == 3


def test_steering_and_bad_arguments(rig):
    f = trial_field(rig, OPTS, 0)
    with pytest.raises(ValueError, match=r"steer_m must be finite and >= 0 m, got -0\.1"):
        run_blades_trial(rig, f, OPTS, 0, steer_m=-0.1)
    s = steering(0.015, 3)
    assert max(abs(s(d)) for d in np.linspace(0, 5, 101)) == pytest.approx(0.015, abs=1e-4)
    assert steering(0.015, 3)(1.0) == s(1.0) != steering(0.015, 4)(1.0)


def test_error_stats():
    st = error_stats("e", np.array([0.01, -0.02, 0.005, math.nan]))
    assert st["e_mean_m"] == pytest.approx(-0.005 / 3)
    assert st["e_max_abs_m"] == pytest.approx(0.02)
    assert st["e_within_15mm"] == pytest.approx(2 / 3)
    assert math.isnan(error_stats("e", np.array([]))["e_sd_m"])


@pytest.mark.slow
def test_same_seed_same_outcome(rig, base):
    again = _run(rig, OPTS)
    assert again.counts == base.counts
    assert again.outcome == pytest.approx(base.outcome, nan_ok=True)
    assert again.trace is None


@pytest.mark.slow
def test_unknown_actuation_latency_cuts_crops(rig, base):
    """The discs act 0.2 s later than the controller compensates: 83 mm late at 1.5 km/h."""
    late = _run(rig, OPTS.replace(latency_s=0.3))
    assert base.counts["crops_cut"] == 0
    assert late.counts["crops_cut"] >= 2, late.counts
    assert late.counts["crops_recognised"] == base.counts["crops_recognised"]  # vision unchanged


@pytest.mark.slow
def test_weeds_as_large_as_crops_are_recognised_as_crops(rig, base):
    """Li's misrecognitions: large weeds in the row are taken for crops (Table 2's first column)."""
    big = OPTS.replace(weeds_per_m2=40.0, weed_radius_m=(0.03, 0.045), in_row_weed_fraction=0.9)
    run = _run(rig, big)
    assert base.counts["false_crops"] == 0
    assert run.counts["false_crops"] >= 2, run.counts
    assert run.outcome["correct_recognition_rate"] < base.outcome["correct_recognition_rate"]
