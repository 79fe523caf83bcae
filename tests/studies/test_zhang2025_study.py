"""The Zhang 2025 tine-design study through the sweep engine, at smoke size (full run: README)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HERE = ROOT / "studies" / "zhang2025_tine_design"


def _module():
    spec = importlib.util.spec_from_file_location("zhang_study", HERE / "run.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("zhang")
    return out, _module().main(["--quick", "--out", str(out)])


@pytest.mark.slow  # one design compile and solve, one desync sweep
def test_design_study_finds_the_synchronous_three_tine_optimum(quick):
    out, res = quick
    (row,) = res["best"]
    assert (row["tine_count"], row["speed_m_per_s"], row["status"]) == (3, 0.45, "converged")
    assert row["spin_rpm"] == pytest.approx(36.0, abs=1e-4)  # one tine per 0.25 m plant
    assert row["radius_mm"] == pytest.approx(101.70, abs=0.05)  # out/results.json: 101.6987
    assert row["speed_ratio"] == pytest.approx(1.1737, abs=1e-3)
    assert row["exact_clearance_mm"] > 10.0  # the margin holds at the smooth optimum
    assert (out / "speed_study.png").stat().st_size > 5_000
    assert (out / "sweeps" / "tine_design" / "results.zarr").is_dir()


@pytest.mark.slow
def test_three_tines_touch_stems_only_where_the_motor_cannot_synchronise(quick):
    by_speed = {d["speed_m_per_s"]: d for d in quick[1]["desync"]}
    for v in (0.40, 0.45):  # 32 and 36 rpm: inside 30-40 rpm, one tine per plant
        assert by_speed[v]["spin_rpm"] == pytest.approx(by_speed[v]["synchronous_spin_rpm"])
        assert by_speed[v]["stems_touched_fraction"] == 0.0
        assert by_speed[v]["min_clearance_mm"] > 10.0
    for v, spin in ((0.30, 30.0), (0.55, 40.0)):  # clipped: the tines drift against the plants
        assert by_speed[v]["spin_rpm"] == pytest.approx(spin)
        assert by_speed[v]["stems_touched_fraction"] > 0.2
    # The paper's injury rate is lowest at 0.45 m/s and higher at both ends (Table 2).
    paper = [by_speed[v]["paper_injury_rate_percent"] for v in (0.30, 0.45, 0.55)]
    assert paper[1] < paper[0] and paper[1] < paper[2]


def test_desync_host_function_checks_its_options():
    from wdopt import rigs
    from wdopt.sweep.host_functions import host_function

    rig = rigs.load(ROOT / "rigs" / "zhang2025_corn.toml")
    f = host_function("zhang_tine_desync")
    with pytest.raises(ValueError, match="unknown option"):
        f.fn(rig, {"speed": 0.4})
    with pytest.raises(ValueError, match="forward_speed_m_per_s must be > 0 m/s"):
        f.fn(rig, {"forward_speed_m_per_s": -0.1})
    with pytest.raises(ValueError, match="needs the rig's blade"):
        f.check(rigs.load(ROOT / "rigs" / "xiong2017_laser.toml"))
