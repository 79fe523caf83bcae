"""Two-gimbal allocation and whole-row static weeding."""

import math
from pathlib import Path

import numpy as np
import pytest

from wdopt import rigs
from wdopt.models.gimbal import Gimbal
from wdopt.plan.allocation import allocate
from wdopt.plan.planner import Settings, reach_matrix, split_by_position
from wdopt.plan.static_row import simulate_row

RIG = rigs.load(Path(__file__).resolve().parents[2] / "rigs" / "xiong2017_laser.toml")
GIMBALS = list(RIG.gimbals)
NAMES = ["left", "right"]
DWELL = 0.64


def wide(g: Gimbal) -> Gimbal:
    """The same gimbal reaching the whole 600 mm width (overlapping reach)."""
    return Gimbal(height_m=g.height_m, x_m=g.x_m, y_m=g.y_m, step_rad=g.step_rad,
                  speed_rad_per_s=g.speed_rad_per_s, reach_x_min_m=-0.1, reach_x_max_m=0.1,
                  reach_y_min_m=-0.3, reach_y_max_m=0.3)  # fmt: skip


def test_every_reachable_target_is_planned_once_by_a_gimbal_that_reaches_it():
    rng = np.random.default_rng(0)
    pts = np.stack([rng.uniform(-0.12, 0.12, 50), rng.uniform(-0.32, 0.32, 50)], -1)
    plan = allocate(GIMBALS, NAMES, pts, "segmentation", Settings(), dwell_s=DWELL)
    reach = reach_matrix(GIMBALS, pts)
    planned = np.concatenate([gp.order for gp in plan.gimbals])
    assert sorted(planned.tolist()) == sorted(np.flatnonzero(reach.any(axis=0)).tolist())
    assert list(plan.unreachable) == np.flatnonzero(~reach.any(axis=0)).tolist()
    for i, gp in enumerate(plan.gimbals):
        assert reach[i, gp.order].all()
        assert gp.dwell_s == pytest.approx(DWELL * len(gp.order))
    assert plan.makespan_s == max(gp.total_s for gp in plan.gimbals)


def test_makespan_split_beats_naive_on_an_unbalanced_frame():
    gimbals = [wide(g) for g in GIMBALS]
    rng = np.random.default_rng(1)
    # 30 weeds on the left half, 6 on the right: the naive split loads the left gimbal 5:1.
    pts = np.concatenate([
        np.stack([rng.uniform(-0.1, 0.1, 30), rng.uniform(0.0, 0.3, 30)], -1),
        np.stack([rng.uniform(-0.1, 0.1, 6), rng.uniform(-0.3, 0.0, 6)], -1),
    ])  # fmt: skip
    owner = split_by_position(gimbals, pts)
    assert np.bincount(owner).tolist() == [30, 6]
    plan = allocate(gimbals, NAMES, pts, "segmentation", Settings(), dwell_s=DWELL)
    assert plan.naive_makespan_s is not None
    assert plan.makespan_s < 0.7 * plan.naive_makespan_s
    counts = sorted(len(gp.order) for gp in plan.gimbals)
    assert counts in ([18, 18], [17, 19])  # dwell dominates: balance the counts
    position = allocate(gimbals, NAMES, pts, "segmentation", Settings(), dwell_s=DWELL,
                        strategy="position")  # fmt: skip
    assert position.makespan_s == pytest.approx(plan.naive_makespan_s)


def test_makespan_split_never_worse_than_naive():
    gimbals = [wide(g) for g in GIMBALS]
    for seed in range(4):
        rng = np.random.default_rng(seed)
        pts = np.stack([rng.uniform(-0.1, 0.1, 25), rng.uniform(-0.3, 0.3, 25)], -1)
        plan = allocate(gimbals, NAMES, pts, "follow-x", Settings(), dwell_s=DWELL)
        assert plan.makespan_s <= plan.naive_makespan_s + 1e-12


def test_plan_json_fields():
    pts = np.array([[0.0, 0.1], [0.05, -0.1], [-0.05, 0.2], [0.5, 0.0]])
    plan = allocate(GIMBALS, NAMES, pts, "segmentation", Settings(), dwell_s=DWELL)
    js = plan.to_json()
    assert js["unreachable"] == [3]
    assert js["angles_deg"][3] is None and len(js["angles_deg"][0]) == 2
    assert js["order"] == [[2, 0], [1]] or js["order"] == [[0, 2], [1]]
    alpha = math.degrees(math.atan2(0.1 - 0.15, 0.32))
    assert js["angles_deg"][0][0] == pytest.approx(alpha)
    assert js["total_s"]["makespan"] == pytest.approx(max(js["total_s"]["per_gimbal"]))
    assert len(js["segment_size"]) == 2


def test_bad_strategy():
    with pytest.raises(ValueError, match="allocation strategy must be"):
        allocate(GIMBALS, NAMES, np.zeros((1, 2)), "segmentation", Settings(), dwell_s=DWELL,
                 strategy="random")  # fmt: skip


def _row(weeds, **kw):
    base = dict(row_length_m=1.2, step_m=0.214, step_time_s=1.56, dwell_s=DWELL)
    base.update(kw)
    return simulate_row(GIMBALS, NAMES, weeds, **base)


def test_row_gaps_between_windows_are_reported_as_missed():
    # Windows cover x in [0.214 k, 0.214 k + 0.2]; weeds in the 14 mm gaps are never seen.
    weeds = np.array([[0.05, 0.1], [0.207, 0.1], [0.3, -0.2], [0.635, 0.0], [1.15, -0.1]])
    res = _row(weeds)
    assert res.stops == 6  # windows start at 0, 0.214, ..., 1.07 < 1.2
    assert res.missed == (1, 3)  # 0.207 and 0.635 fall in gaps (0.2-0.214, 0.628-0.642)
    assert res.treated == 3
    no_gap = _row(weeds, step_m=0.2)
    assert no_gap.missed == ()


def test_row_time_adds_up_and_longer_dwell_never_shortens():
    rng = np.random.default_rng(3)
    weeds = np.stack([rng.uniform(0, 1.2, 36), rng.uniform(-0.3, 0.3, 36)], -1)
    res = _row(weeds, overhead_per_stop_s=0.2)
    assert res.total_s == pytest.approx(sum(res.makespans_s) + 6 * 1.56 + 6 * 0.2)
    assert res.dwell_s == pytest.approx(DWELL * res.treated)
    assert res.total_serial_s >= res.total_s
    longer = _row(weeds, dwell_s=1.0, overhead_per_stop_s=0.2)
    assert longer.total_s > res.total_s


def test_row_rejects_bad_geometry():
    with pytest.raises(ValueError, match="step_m and row_length_m must be > 0"):
        _row(np.zeros((1, 2)), step_m=0.0)
