"""The Zhang 2025 tine-design study's Table 2 explanation, at a small size (full run: README)."""

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # study runs at smoke size

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location(
        "zhang_study", ROOT / "studies" / "zhang2025_tine_design" / "run.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_three_tines_touch_stems_only_where_the_motor_cannot_synchronise(study):
    damage = study.desync_damage({"radius_m": 0.1017, "phase_pitch_fraction": 0.5}, plants=40)
    by_speed = {d["speed_m_per_s"]: d for d in damage}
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
