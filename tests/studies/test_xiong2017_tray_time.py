"""The Xiong 2017 tray-time breakdown: its parts add up, dwell scales them, and it agrees with
the closed-loop trial on the same tray (full study: studies/xiong2017_tray_time/README.md)."""

from pathlib import Path

import pytest

from wdopt.rigs import load
from wdopt.sweep.host_functions import host_function

ROOT = Path(__file__).resolve().parents[2]


def test_breakdown_adds_up_and_dwell_dominates():
    rig = load(ROOT / "rigs" / "xiong2017_laser.toml")
    f = host_function("xiong_tray_breakdown").fn
    b = f(rig, {"seed": 0})
    parts = b["steps_s"] + b["dwell_s"] + b["moves_s"] + b["settle_s"] + b["overhead_s"]
    assert b["tray_time_s"] == pytest.approx(parts)
    assert b["stops"] == 6 and b["steps_s"] == pytest.approx(5 * 1.56)
    assert b["dwell_s"] > 2 * (b["moves_s"] + b["settle_s"])
    # Seed 0's closed-loop trial takes 26.14 s (studies/xiong2017_tray_time/out).
    assert b["tray_time_s"] == pytest.approx(26.14, abs=1.0)
    serial = f(rig, {"seed": 0, "parallel": 0})
    assert serial["tray_time_s"] > b["tray_time_s"] + 5.0
    with pytest.raises(ValueError, match="unknown option"):
        f(rig, {"segment": 3})
