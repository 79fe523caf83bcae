"""The blade controller's per-tick law and ground bookkeeping, on hand-made inputs (no camera)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wdopt.runtime.controllers import _blades_law as law
from wdopt.runtime.controllers._blades_design import pass_window_m, spacing_needed_m
from wdopt.runtime.controllers._blades_tracks import (
    ACTIVE,
    LATE,
    Coverage,
    CropTracks,
    Ground,
    OffsetSamples,
)

K, PHI, SPIN_MAX, V = 4.5, math.pi, 12.566, 0.5
C = law.LawConstants(
    units=3, tracks=8, samples=16, gaps=2, radius_m=0.15, stem_radius_m=0.01, lateral_m=0.1,
    margin_m=0.015, k_rad_per_m=K, phase_rad=PHI, spin_max_rad_per_s=SPIN_MAX, latency_s=0.1,
    tick_s=0.01, row_y_m=(0.5, 0.0, -0.5), hitch_min_m=-0.25, hitch_max_m=0.25,
    hitch_speed_m_per_s=0.05, bandwidth_m=0.1, table_lateral_m=(0.02, 0.2),
    table_clearance_m=(0.0, 0.09),
)  # fmt: skip
LAY = law.Layout(C)
W = pass_window_m(0.15, 0.01, 0.1, 0.015)
LEAD = V * 0.1


@pytest.fixture(scope="module")
def run_law():
    f = law.compile_law(C)

    def run(tracks=(), samples=(), p=(PHI - K * W,) * 3, gaps=(), dist=10.0, machine_y=0.0):
        buf = np.zeros(LAY.size)
        buf[:6] = (dist, V, 0.0, 0.0, machine_y, 0.0)
        trk = buf[LAY.trk].reshape(C.tracks, 4)
        for i, (x, y, row, mode) in enumerate(tracks):
            trk[i] = (dist + x, y, row, mode)
        smp = buf[LAY.smp].reshape(C.samples, 3)
        for i, (x, off) in enumerate(samples):
            smp[i] = (dist + x, off, 1.0)
        buf[LAY.disc].reshape(3, 3)[:] = [(q, q, 0.0) for q in p]
        g = buf[LAY.gap].reshape(C.gaps, 3)
        for i, (a, b) in enumerate(gaps):
            g[i] = (dist + a, dist + b, 1.0)
        out = np.asarray(f(buf))
        return out[LAY.out_discs].reshape(3, len(law.OUT)), out[-2:]

    return run


def test_a_crop_ahead_waits_at_the_entry_phase_and_one_in_its_window_follows_the_distance(run_law):
    per, _ = run_law(tracks=[(0.6, 0.0, 1, ACTIVE)])  # row 1's line at y = 0: axis offset 0.1 m
    o = per[1]
    assert o[law.O_HAS] == 1 and o[law.O_CUR] == 0 and o[law.O_REACH] == 1
    assert o[law.O_CMD] == pytest.approx(PHI - K * W)  # the entry phase
    assert o[law.O_LAT] == pytest.approx(0.1) and o[law.O_W] == pytest.approx(W)
    assert o[law.O_LIFT] == 0 and per[0][law.O_HAS] == 0 and per[2][law.O_HAS] == 0
    assert o[law.O_CLEAR] == pytest.approx(np.interp(0.1, (0.02, 0.2), (0.0, 0.09)))
    x = 0.03 + LEAD  # the stem 30 mm ahead of the axis when this tick's commands act
    per, _ = run_law(tracks=[(x, 0.0, 1, ACTIVE)], p=(PHI,) * 3)
    o = per[1]
    assert o[law.O_WIN] == 1 and o[law.O_REACH] == 1
    assert o[law.O_CMD] == pytest.approx(PHI - K * (0.03 - 0.5 * V * 0.01))  # mid-tick
    assert o[law.O_P] == pytest.approx(o[law.O_CMD])  # reached within the tick


def test_a_disc_that_cannot_turn_in_time_lifts_and_a_late_crop_keeps_it_up(run_law):
    far = PHI - K * W + 2.0  # 2 rad off the entry phase: 0.16 s at spin_max, 0.08 m at 0.5 m/s
    per, _ = run_law(tracks=[(W + 0.04 + LEAD, 0.0, 1, ACTIVE)], p=(far,) * 3)
    assert per[1][law.O_REACH] == 0 and per[1][law.O_LIFT] == 1
    per, _ = run_law(tracks=[(W + 0.12 + LEAD, 0.0, 1, ACTIVE)], p=(far,) * 3)
    assert per[1][law.O_REACH] == 1 and per[1][law.O_LIFT] == 0
    per, _ = run_law(tracks=[(LEAD, 0.0, 1, LATE)])
    assert per[1][law.O_LIFT] == 1 and per[1][law.O_HAS] == 0 and per[0][law.O_LIFT] == 0
    per, _ = run_law(tracks=[(0.5 + LEAD, 0.0, 1, LATE)])
    assert per[1][law.O_LIFT] == 0


def test_a_crop_too_close_behind_the_current_one_is_late_at_once(run_law):
    s_need = spacing_needed_m(K, W, V, SPIN_MAX, 0.01)
    for gap, late in ((s_need - 0.02, True), (s_need + 0.02, False)):
        per, _ = run_law(tracks=[(0.3, 0.0, 1, ACTIVE), (0.3 + gap, 0.0, 1, ACTIVE)])
        assert per[1][law.O_CUR] == 0
        assert per[1][law.O_NEXT_LATE] == (1 if late else -1)


def test_uncovered_ground_within_reach_lifts_every_disc(run_law):
    per, _ = run_law(gaps=[(-1e3, 0.2)])
    assert (per[:, law.O_LIFT] == 1).all()
    per, _ = run_law(gaps=[(-1e3, LEAD - 0.2)])  # behind the disc's reach
    assert (per[:, law.O_LIFT] == 0).all()


def test_the_hitch_follows_the_rows_world_offset_minus_the_machines_position(run_law):
    samples = [(x, 0.03) for x in np.linspace(-0.3, 0.6, 10)]
    _, hitch = run_law(samples=samples, machine_y=0.01)
    assert hitch[1] == 1 and hitch[0] == pytest.approx(0.02)
    _, hitch = run_law()
    assert hitch[1] == 0
    # Far from every sample the nearest decide; the target is clipped to the hitch's travel.
    _, hitch = run_law(samples=[(2.0, 0.01), (5.0, 0.5)])
    assert hitch[0] == pytest.approx(0.01, abs=1e-4)
    _, hitch = run_law(samples=[(0.0, 0.4)])
    assert hitch[0] == pytest.approx(0.25)
    # A stem's axis offset uses the hitch where it can be when the stem passes: 0.05 m/s from 0.
    per, _ = run_law(tracks=[(0.3, 0.04, 1, ACTIVE)], samples=[(0.3, 0.04)])
    reach = 0.05 * 0.3 / V
    assert per[1][law.O_LAT] == pytest.approx(reach + 0.1 - 0.04)


def test_tracks_associate_by_row_and_gate_and_fuse_by_mean():
    tr = CropTracks(4, 3, 0.1)
    i = tr.start(1, 2.0, 0.01)
    assert tr.match(1, 2.05, 0.0) == i and tr.match(1, 2.15, 0.0) == -1
    assert tr.match(0, 2.0, 0.01) == -1 and tr.match(1, 2.0, 0.2) == -1
    tr.fuse(i, 2.02, 0.03)
    assert (tr.x_m[i], tr.y_m[i], tr.count[i]) == pytest.approx((2.01, 0.02, 2))
    for k in range(3):
        tr.start(0, float(k), 0.0)
    assert tr.start(2, 9.0, 0.0) == -1 and tr.overflow == 1


def _ground():
    buf = np.zeros(LAY.size)
    cov = Coverage(0.18, 0.1, 0.2, C.gaps)
    tracks, samples = CropTracks(C.tracks, 3, 0.1), OffsetSamples(C.samples)
    return Ground(tracks, samples, cov, buf, LAY.trk, LAY.smp, LAY.gap), buf


def test_the_crops_measure_the_tractors_sideways_motion():
    g, buf = _ground()

    def rows(dy, x):
        return [{"row": j, "found": True, "x_m": x, "y_m": y0 + dy, "box_px": [0, 100, 10, 120]}
                for j, y0 in ((0, 0.5), (1, 0.0))]  # fmt: skip

    g.take(rows(0.0, 0.6), 0.0, True, 0.0)
    g.take(rows(-0.02, 0.5), -0.02, True, 0.1)  # the tractor moved 20 mm left: crops 20 mm right
    assert g.lateral_m == pytest.approx(0.02)
    tr = g.tracks
    live = tr.mode == ACTIVE
    assert live.sum() == 2 and tr.y_m[live] == pytest.approx([0.5, 0.0])  # still where they were
    assert g.samples.offset_m[1] == pytest.approx(0.0)  # the rows' world offset did not change
    trk = buf[LAY.trk].reshape(C.tracks, 4)
    assert trk[live, 0] == pytest.approx(tr.x_m[live])  # mirrored into the law's input
    top = [{"row": 2, "found": True, "x_m": 1.6, "y_m": -0.5, "box_px": [0, 0, 10, 30]}]
    g.take(top, 0.0, False, 0.2)  # partly above the image: not used
    assert (tr.mode == ACTIVE).sum() == 2
    bad = [
        {"row": 7, "found": True, "x_m": 1.0, "y_m": 0.0},
        {"row": 1, "found": True, "x_m": math.nan, "y_m": 0.0},
    ]
    assert g.take(bad, None, False, 0.3) == 2


def test_coverage_starts_at_the_first_frame_and_breaks_on_a_long_gap():
    cov = Coverage(near_m=0.18, margin_m=0.1, gap_max_m=0.2, capacity=3)
    assert cov.intervals(0.0) == [(-math.inf, math.inf)]
    cov.on_frame(1.0)
    assert cov.intervals(0.0) == [(-math.inf, pytest.approx(1.28))]
    cov.on_frame(1.1)
    cov.on_frame(1.5)  # 0.4 m without a frame: a crop may have gone through the view unseen
    assert cov.intervals(0.0)[1] == (pytest.approx(1.28), pytest.approx(1.78))
    assert cov.intervals(2.0) == [(-math.inf, pytest.approx(1.28))]  # long behind: dropped
    cov.reset()
    assert cov.intervals(0.0) == [(-math.inf, math.inf)]
