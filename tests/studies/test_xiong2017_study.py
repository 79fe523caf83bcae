"""The Xiong 2017 path-planning study through the sweep engine at a tiny size (full run: README)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "rigs" / "xiong2017_laser.toml"
TINY = {  # two counts (a fitted line), two instances, the paper's reading only
    "route": {"option.targets": [18, 28], "option.instance": [0, 1], "option.split_axis": [0],
              "option.direction": [0]},
    "segment_size": {"option.targets": [18], "option.segment_size": [1, 2, 3, 4, 5, 20],
                     "option.instance": [0, 1]},
    "frame_time": {"option.targets": [10], "option.method": [0], "option.instance": [0]},
    "tray": {"option.instance": [0, 1]},
}  # fmt: skip


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location(
        "xiong_study", ROOT / "studies" / "xiong2017_path_planning" / "run.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def res(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("xiong")
    res = study.results(study.run_studies(out, TINY, progress=False))
    return out, res


@pytest.mark.slow  # a few planner compiles
def test_route_study_orders_the_methods_as_the_paper_does(res):
    main = res[1]["route"]["readings"]["split y, alternate"]
    rows = main["mean_route_deg"]
    for i in range(2):
        assert rows["best"][i] <= rows["segmentation"][i] <= rows["follow"][i]
        assert rows["segmentation"][i] < rows["random"][i]
    assert res[1]["instances"] == 2
    curve = main["size_curves"][18]["targets"]
    assert len(curve) == 5  # size 20 > 18 targets: no route (NaN, dropped)
    assert min(curve) >= min(rows["segmentation"][0] - 1e-9, curve[0])


@pytest.mark.slow
def test_tray_and_frame_studies_and_plots(study, res, tmp_path):
    tray = res[1]["tray"]
    assert tray["stops"] == 6 and tray["moves"] == 6
    assert 0.8 < tray["treated_fraction"] <= 1.0
    assert tray["mean_total_s"] == pytest.approx(
        tray["mean_dwell_s"] + tray["mean_travel_s"] + tray["platform_s"], rel=0.5
    )
    fast = res[1]["frame_time"]["330 deg/s"]
    slow = res[1]["frame_time"]["33 deg/s"]
    assert fast["2 gimbals, segmentation"] < fast["1 gimbal, segmentation"]
    assert fast["2 overlapping, makespan split, segmentation"] <= (
        fast["2 overlapping, naive split, segmentation"] + 1e-12
    )
    assert slow["1 gimbal, segmentation"] > fast["1 gimbal, segmentation"]  # the rig variable
    paths = study.plots(res[1], tmp_path)
    assert all(p.stat().st_size > 5_000 for p in paths)
    assert np.isfinite(res[1]["route"]["readings"]["split y, alternate"]["fits"]["random"][0])


def test_instances_draw_the_old_studys_points_and_codes_are_checked():
    from wdopt import rigs
    from wdopt.sweep._host_plan import centred_gimbal, draw_targets
    from wdopt.sweep.host_functions import host_function

    g = centred_gimbal(rigs.load(RIG))
    rng = np.random.default_rng([2017, 12])  # the hand-written study drew (K, n, 2) at once
    every = rng.uniform([-0.1, -0.15], [0.1, 0.15], size=(5, 12, 2))
    assert np.array_equal(draw_targets(g, 12, 3, 2017), every[3])
    f = host_function("xiong_plan_angles")
    with pytest.raises(ValueError, match="split_axis must be one of the codes 0 = y, 1 = x"):
        f.fn(rigs.load(RIG), {"split_axis": 2})
    with pytest.raises(ValueError, match="unknown option"):
        f.fn(rigs.load(RIG), {"method": 0})
