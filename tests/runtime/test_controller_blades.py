"""The intra-row blade controller (Li 2015) in closed loop on simulated hardware, virtual time.

The world and the truth are in :mod:`tests.runtime._blades_world`: the discs' phases, lifts and the
hitch's position at each stem's true passing come from the simulated devices' own records. Frames
are rendered at scale 0.5 (320x240) in the fast tests: the render and the pipeline take ~40 ms a
frame at full size; the full-size runs are marked slow.
"""

from __future__ import annotations

import math
from pathlib import Path

import equinox as eqx
import numpy as np
import pytest
from _blades_world import (
    TICK_S,
    TRANSIT_M,
    make_field,
    passes,
    run_blades,
)

from wdopt.models.blade import disc_stem_clearance_m
from wdopt.rigs import load
from wdopt.runtime.controllers._blades_design import cached_design, spacing_needed_m
from wdopt.runtime.log import read_log
from wdopt.runtime.replay import replay

pytestmark = pytest.mark.filterwarnings("ignore:image is 320x240 px:UserWarning")

RIG_PATH = Path(__file__).resolve().parents[2] / "rigs" / "li2015_intrarow.toml"
# The hitch must follow the rows' offset within the position margin the windows and the design
# allow (15 mm: Li's stated location error); the design's table shows the predicted clearance still
# >= 40 mm with the axis 15 mm off.
HITCH_TOL_M = 0.015


@pytest.fixture(scope="module")
def rig():
    return load(RIG_PATH)


@pytest.fixture(scope="module")
def field60():
    return make_field(n_per_row=20, weeds_per_m2=10.0)


def _records(path, kind):
    return [r for r in read_log(path) if isinstance(r, dict) and r.get("kind") == kind]


def _check_clean_pass(rig, run, log):
    """The fault-free scenario's claims (every crop spared by the cut-out, none lifted)."""
    s = run.summary
    p = passes(rig, run)
    assert len(p.crops) == len(run.crops)
    assert s["late"] == 0 and s["unprotected"] == 0 and s["passed_lifted"] == 0
    assert s["faults"] == {}
    assert not p.lifted.any(), "a disc was lifted at a crop in the fault-free run"
    abeam = p.clearance_m[:, p.abeam]
    assert abeam.min() > 0.04, f"stem not inside the cut-out at the axis: {abeam.min():.4f} m"
    assert not p.hit().any(), f"stem cut during its transit: min {p.clearance_m.min():.4f} m"
    err = np.abs(p.hitch_m - p.offset_m)
    assert err.max() <= HITCH_TOL_M, f"hitch off the rows by {err.max() * 1e3:.1f} mm"
    plans, passed = _records(log, "plan"), _records(log, "pass")
    assert len(plans) == len(passed) == len(run.crops)
    for c in run.crops:  # one track per crop (frame-to-frame association), placed where it is
        near = [q for q in passed if q["row"] == c.row and abs(q["x_m"] - c.x_m) < 0.05]
        assert len(near) == 1, f"crop at {c.x_m:.3f} m row {c.row}: {len(near)} tracks"
        assert abs(near[0]["x_m"] - c.x_m) < 0.005  # fused over its frames
        first = [q for q in plans if q["crop"] == near[0]["crop"]]
        assert len(first) == 1 and abs(first[0]["x_m"] - c.x_m) < 0.01  # when planned
    predicted = np.array([q["clearance_m"] for q in plans])
    assert predicted.min() > 0.04
    # Inside the window the disc makes the model's pass (to the tick's staircase), so it clears
    # what the model predicted; outside it the stem is beyond the disc's reach (module docstring).
    inside = np.abs(TRANSIT_M) <= 0.14
    achieved = p.clearance_m[:, inside].min(axis=1)
    assert achieved.min() >= predicted.min() - 0.005, (achieved.min(), predicted.min())
    return p


@pytest.fixture(scope="module")
def sixty(rig, field60, tmp_path_factory):
    """The issue's scenario at both speeds, run once: {km/h: (run, log path)}."""
    layout, crops = field60
    out = {}
    for km_per_h in (1.5, 2.0):
        log = tmp_path_factory.mktemp("blades") / "run.jsonl"
        out[km_per_h] = (run_blades(rig, layout, crops, km_per_h=km_per_h, log_path=log), log)
    return out


@pytest.mark.parametrize("km_per_h", [1.5, 2.0])
def test_sixty_crops_every_stem_in_the_cutout_and_the_offset_followed(rig, sixty, km_per_h):
    run, log = sixty[km_per_h]
    assert len(run.crops) == 60
    _check_clean_pass(rig, run, log)
    assert run.summary["passed"] == 60


def test_replay_of_a_logged_run_gives_the_same_calls(sixty):
    _, log = sixty[1.5]
    report = replay(log)
    assert report.calls_logged > 3000 and report.observations > 2000
    assert report.same, report.mismatches[:3]


@pytest.mark.slow
@pytest.mark.parametrize("km_per_h", [1.5, 2.0])
def test_sixty_crops_full_size_frames(rig, km_per_h, tmp_path):
    layout, crops = make_field(n_per_row=20, weeds_per_m2=float(rig.field.weed_density_per_m2))
    log = tmp_path / "run.jsonl"
    run = run_blades(rig, layout, crops, km_per_h=km_per_h, log_path=log, scale=1.0)
    _check_clean_pass(rig, run, log)


def _design(rig):
    b = rig.blade
    return cached_design(b, stem_radius_m=0.01, margin_m=0.015, spacing_min_m=0.4,
                         speed_max_m_per_s=float(rig.travel.speed_max_m_per_s),
                         spin_max_rad_per_s=3.0 * float(b.spin_rad_per_s), tick_s=TICK_S,
                         ratio=None)  # fmt: skip


def test_the_design_plans_around_the_spin_limit(rig):
    """3 x 40 rpm cannot clear 0.4 m at 2.0 km/h with the rig's gearing; a slower pass can."""
    b = rig.blade
    d = _design(rig)
    spin_max = 3.0 * float(b.spin_rad_per_s)
    nominal_k = float(b.spin_rad_per_s) / float(b.forward_speed_m_per_s)
    need_nominal = spacing_needed_m(nominal_k, d.window_m, 2.0 / 3.6, spin_max, TICK_S)
    assert need_nominal == pytest.approx(0.453, abs=0.001)  # > 0.4: the rig's spin is too fast
    assert d.feasible and d.spacing_needed_m <= 0.4 - 0.015
    assert d.ratio < 1.0 and d.clearance_m > 0.045
    assert d.phase_rad == pytest.approx(math.pi)  # cut-out facing the row at abeam
    # The rig file's claim: a disc held still cuts 14 mm into a 10 mm stem.
    assert d.hold_clearance_m == pytest.approx(-0.0143, abs=5e-4)
    # Of the ratios that fit, none clears more; the nominal one (1.0) clears less.
    fitting = [(r, c) for r, c, need in d.candidates if need <= 0.4 - 0.015]
    assert max(c for _, c in fitting) == pytest.approx(
        min(c for r, c, _ in d.candidates if r == d.ratio)
    )
    assert next(c for r, c, _ in d.candidates if r == 1.0) < d.clearance_m - 0.005


@pytest.mark.slow
def test_the_logged_predictions_are_the_blade_models(rig):
    """The design's clearance table against disc_stem_clearance_m called directly."""
    b, d = rig.blade, _design(rig)
    for lat in (0.085, 0.1, 0.115):
        disc = eqx.tree_at(lambda q: (q.spin_rad_per_s, q.axis_lateral_m, q.phase_rad), b,
                           (d.k_rad_per_m * b.forward_speed_m_per_s, lat, d.phase_rad))  # fmt: skip
        direct = float(disc_stem_clearance_m(disc, 0.01))
        assert float(np.interp(lat, d.table_lateral_m, d.table_clearance_m)) == pytest.approx(
            direct, abs=5e-4
        )


@pytest.mark.slow
def test_the_best_phase_is_disc_best_phase_rad(rig):
    from wdopt.models.blade import disc_best_phase_rad

    b, d = rig.blade, _design(rig)
    disc = eqx.tree_at(lambda q: q.spin_rad_per_s, b, d.k_rad_per_m * b.forward_speed_m_per_s)
    assert float(disc_best_phase_rad(disc, 0.01)) == pytest.approx(d.phase_rad, abs=1e-12)


def test_bad_rig_data_and_options_name_the_field(rig):
    from wdopt.runtime.clock import VirtualClock
    from wdopt.runtime.controllers.blades import BladeController
    from wdopt.runtime.events import Events
    from wdopt.runtime.sim import devices_for

    hw = devices_for(rig, VirtualClock())
    with pytest.raises(ValueError, match="position_margin_m must be finite and > 0 m, got -1"):
        BladeController(rig, hw, Events(), position_margin_m=-1)
    with pytest.raises(ValueError, match="track_capacity must be >= 6"):
        BladeController(rig, hw, Events(), track_capacity=4)
    no_stem = eqx.tree_at(lambda r: r.field.stem_radius_m, rig, None,
                          is_leaf=lambda x: x is None)  # fmt: skip
    with pytest.raises(ValueError, match="stem_radius_mm"):
        BladeController(no_stem, hw, Events())
