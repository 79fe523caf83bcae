"""Derived design quantities against independent closed forms."""

import math
from pathlib import Path

import equinox as eqx
import pytest

from wdopt import _display, rigs
from wdopt.report import rig as report

RIGS = Path(__file__).resolve().parents[2] / "rigs"


def test_li_footprint_edges_match_closed_form():
    rig = rigs.load(RIGS / "li2015_intrarow.toml")
    rep = report.camera_report(rig)
    cam = rig.camera
    f, h, tilt = 4e-3 / 6e-6, 1.85, math.radians(20.8)
    # The outer edge of the bottom pixel row is 240 px below the principal point (cy = 239.5).
    near = 0.15 + h * math.tan(tilt - math.atan(240 / f))
    far = 0.15 + h * math.tan(tilt + math.atan(240 / f))
    assert rep["nearest_ground_ahead_m"] == pytest.approx(near, rel=1e-12)
    assert rep["farthest_ground_ahead_m"] == pytest.approx(far, rel=1e-12)
    # Visible length of the middle row is the whole footprint depth.
    assert rep["visible_row_length_m"][1] == pytest.approx(far - near, rel=1e-12)
    # Lateral half-width at the far edge: slant depth along the optical axis times 320 / f.
    depth = h / math.cos(tilt + math.atan(240 / f)) * math.cos(math.atan(240 / f))
    assert rep["footprint_m"][0][1] == pytest.approx(depth * 320 / f, rel=1e-12)
    assert cam is not None


def test_rows_and_plants_in_view_follow_the_geometry():
    rig = rigs.load(RIGS / "li2015_intrarow.toml")
    assert rig.camera is not None
    low = eqx.tree_at(lambda r: r.camera.mount_height_m, rig, 0.9)
    rep = report.camera_report(low)
    assert rep["rows_in_view"] == 1  # at 0.9 m the near edge is only ~0.41 m wide
    assert rep["plants_per_row_in_view"][1] < 3
    steep = eqx.tree_at(lambda r: r.camera.tilt_rad, rig, math.radians(35.0))
    assert report.camera_report(steep)["plants_per_row_in_view"][1] > 3


def test_zhang_spin_is_one_tine_per_plant_within_the_motor_range():
    rig = rigs.load(RIGS / "zhang2025_corn.toml")
    spin = rigs.nominal_spin_rad_per_s(rig)
    assert spin == pytest.approx(2 * math.pi * 0.45 / (3 * 0.25), rel=1e-12)
    fast = eqx.tree_at(lambda r: r.travel.speed_m_per_s, rig, 0.55)
    # 0.55 m/s needs 44 rpm; the motor tops out at 40 rpm.
    assert rigs.nominal_spin_rad_per_s(fast) == pytest.approx(40 * math.pi / 30)


def test_blade_report_clearances_are_at_the_best_phase():
    li = report.blade_report(rigs.load(RIGS / "li2015_intrarow.toml"))
    assert li["best_phase_rad"] == pytest.approx(math.pi, abs=2 * math.pi / 240)
    assert li["stem_clearance_m"] > 0.0
    zh = report.blade_report(rigs.load(RIGS / "zhang2025_corn.toml"))
    # Two neighbouring tines cross the row symmetric about the stem: best half way.
    assert zh["best_stem_offset_m"] == pytest.approx(0.125, abs=0.25 / 240)
    assert 0.0 < zh["swept_band_fraction"] < 1.0


def test_engineering_display_units():
    assert _display.engineering("tilt_rad", math.pi) == ("tilt_deg", 180.0)
    assert _display.engineering("mount_height_m", 1.85) == ("mount_height_mm", 1850.0)
    key, val = _display.engineering("speed_m_per_s", 0.5)
    assert key == "speed_km_per_h" and val == pytest.approx(1.8)
    assert _display.engineering("spin_rad_per_s", math.pi)[0] == "spin_rpm"
    assert _display.engineering("speed_rad_per_s", math.pi) == ("speed_deg_per_s", 180.0)
    assert _display.engineering("gsd_m_per_px", [0.001])[0] == "gsd_mm_per_px"
    assert _display.engineering("rows", 3) == ("rows", 3)
