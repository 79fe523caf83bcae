"""Smoke run of the Xiong 2017 path-planning study at a tiny size (full run: its README)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # study runs at smoke size

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location(
        "xiong_study", ROOT / "studies" / "xiong2017_path_planning" / "run.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_route_study_orders_the_methods_as_the_paper_does(study):
    rig = study.rigs.load(study.RIG)
    g = study.centred_gimbal(rig.gimbals[0])
    res = study.route_study(g, [18, 28], 3, 0, kicks=20)
    main = res["readings"]["split y, alternate"]["mean_route_deg"]
    for i in range(2):
        assert main["best"][i] <= main["segmentation"][i] <= main["follow"][i]
        assert main["segmentation"][i] < main["random"][i]
    assert set(res["readings"]) == {f"split {a}, {d}" for a, d in study.READINGS}


def test_tray_and_frame_studies_and_plots(study, tmp_path):
    rig = study.rigs.load(study.RIG)
    tray = study.tray_study(rig, 2, 0)
    assert tray["stops"] == 6 and tray["moves"] == 6
    assert 0.8 < tray["treated_fraction"] <= 1.0
    assert tray["mean_total_s"] == pytest.approx(
        tray["mean_dwell_s"] + tray["mean_travel_s"] + tray["platform_s"], rel=0.5
    )
    frame = study.frame_time_study(rig, 10, 1, 0, 10)
    fast = frame["330 deg/s"]
    assert fast["2 gimbals, segmentation"] < fast["1 gimbal, segmentation"]
    assert fast["2 overlapping, makespan split, segmentation"] <= (
        fast["2 overlapping, naive split, segmentation"] + 1e-12
    )
    g = study.centred_gimbal(rig.gimbals[0])
    res = {"route": study.route_study(g, [18, 20], 2, 0, kicks=10), "frame_time": frame}
    paths = study.plots(res, tmp_path)
    assert all(p.stat().st_size > 5_000 for p in paths)
    assert np.isfinite(res["route"]["readings"]["split y, alternate"]["fits"]["random"][0])
