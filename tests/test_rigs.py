"""Rig loading: the three seed rigs in SI, and a clear error for every kind of bad file."""

import math
import re
from pathlib import Path

import pytest

from wdopt import rigs
from wdopt.models import CutoutDisc

RIGS = Path(__file__).resolve().parent.parent / "rigs"
LI = RIGS / "li2015_intrarow.toml"
XIONG = RIGS / "xiong2017_laser.toml"
ZHANG = RIGS / "zhang2025_corn.toml"


def test_builtin_rigs_are_the_three_seeds():
    assert [p.name for p in rigs.builtin_rig_paths()] == [
        "li2015_intrarow.toml", "xiong2017_laser.toml", "zhang2025_corn.toml"
    ]  # fmt: skip


def test_li_rig_in_si():
    rig = rigs.load(LI)
    cam = rig.camera
    assert cam is not None
    assert cam.tilt_rad == pytest.approx(math.radians(20.8))
    assert cam.mount_height_m == 1.85
    assert cam.fx_px == pytest.approx(4e-3 / 6e-6)
    assert (cam.image_width_px, cam.image_height_px) == (640, 480)
    assert rig.travel.speed_m_per_s == pytest.approx(1.5 / 3.6)
    assert rig.travel.speed_max_m_per_s == pytest.approx(2.0 / 3.6)
    assert rig.field.rows == 3 and rig.field.row_spacing_m == 0.5
    assert isinstance(rig.blade, CutoutDisc)
    assert rig.blade.spin_rad_per_s == pytest.approx(40 * 2 * math.pi / 60)
    assert rig.control is not None and rig.control.processing_latency_s == pytest.approx(0.031)


def test_xiong_and_zhang_rigs_in_si():
    x = rigs.load(XIONG)
    assert len(x.gimbals) == 2
    g = x.gimbals[0]
    assert g.height_m == pytest.approx(0.32)
    assert g.step_rad == pytest.approx(math.radians(0.088))
    assert g.speed_rad_per_s == pytest.approx(math.radians(330))
    assert (g.reach_x_min_m, g.reach_x_max_m) == pytest.approx((-0.1, 0.1))
    assert x.laser is not None and x.laser.dwell_s == 0.64
    assert x.platform is not None and x.platform.step_m == pytest.approx(0.214)
    z = rigs.load(ZHANG)
    assert z.blade is not None and z.blade.tine_count == 3
    assert z.blade.drive is not None and z.blade.drive.spin_min_rad_per_s == pytest.approx(math.pi)
    assert z.travel.tested_speeds_m_per_s == (0.30, 0.40, 0.45, 0.55)
    assert z.field.stem_radius_m == pytest.approx(0.008)


def test_si_dict_is_nested_like_the_file_with_si_keys():
    d = rigs.to_si_dict(rigs.load(XIONG))
    assert d["camera"]["mount_height_m"] == pytest.approx(0.5)
    assert "mount_height_mm" not in d["camera"]
    assert isinstance(d["gimbal"], list) and d["gimbal"][1]["y_m"] == pytest.approx(-0.15)
    assert d["gimbal"][0]["reach_y_m"] == pytest.approx([0.0, 0.3])


def _write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _li_with(old: str, new: str) -> str:
    text = LI.read_text()
    assert old in text, old
    return text.replace(old, new, 1)


BAD_FILES = [
    # (description, replacement (old, new) in the Li file, regex the message must match)
    ("unknown key", ("tilt_deg = 20.8", "tilt_deg = 20.8\ntilt_angle = 3"),
     r"bad\.toml: \[camera\] unknown key 'tilt_angle'"),
    ("unknown section", ("[travel]", "[travle]\nspeed_km_per_h = 1\n[travel]"),
     r"bad\.toml: unknown section \[travle\]"),
    ("missing required key", ("mount_height_m = 1.85", ""),
     r"bad\.toml: \[camera\] missing required key mount_height_m"),
    ("string for a number", ("tilt_deg = 20.8", 'tilt_deg = "20.8"'),
     r"bad\.toml: \[camera\] tilt_deg must be a number deg, got '20\.8'"),
    ("bool for a number", ("mount_height_m = 1.85", "mount_height_m = true"),
     r"\[camera\] mount_height_m must be a number m, got True"),
    ("float for an int", ("rows = 3 ", "rows = 3.5 "),
     r"\[field\] rows must be a whole number, got 3\.5"),
    ("negative height", ("mount_height_m = 1.85", "mount_height_mm = -5"),
     r"bad\.toml: \[camera\] mount_height_mm must be > 0 mm, got -5"),
    ("tilt out of range", ("tilt_deg = 20.8", "tilt_deg = 95"),
     r"\[camera\] tilt_deg must be <= 89 deg, got 95"),
    ("not finite", ("tilt_deg = 20.8", "tilt_deg = nan"),
     r"\[camera\] tilt_deg must be finite, got nan deg"),
    ("two units for one key",
     ("mount_height_m = 1.85", "mount_height_m = 1.85\nmount_height_mm = 1850"),
     r"\[camera\] gives mount_height twice \(mount_height_m, mount_height_mm\)"),
    ("lens without pitch", ("pixel_pitch_um = 6.0", ""),
     r"\[camera\] lens_focal_length_mm needs pixel_pitch_um"),
    ("lens and fx", ("pixel_pitch_um = 6.0", "pixel_pitch_um = 6.0\nfx_px = 600\nfy_px = 600"),
     r"\[camera\] give the focal length either as"),
    ("min above max", ("plant_spacing_min_m = 0.4", "plant_spacing_min_m = 0.6"),
     r"\[field\] plant_spacing_min \(0\.6\) must be < plant_spacing_max \(0\.5\)"),
    ("speed above max", ("speed_km_per_h = 1.5", "speed_km_per_h = 3"),
     r"\[travel\] speed \(0\.833333 m/s\) lies outside speed_max \(0\.555556 m/s\)"),
    ("disc axis outside disc", ("axis_lateral_mm = 100.0", "axis_lateral_mm = 150.0"),
     r"\[blade\] \|axis_lateral\| \(0\.15 m\) must be < radius \(0\.15 m\)"),
    ("unknown blade kind", ('kind = "cutout_disc"', 'kind = "harrow"'),
     r"\[blade\] kind must be one of \['tines', 'cutout_disc'\], got 'harrow'"),
    ("tine key on a disc", ("cutout_deg = 90.0", "cutout_deg = 90.0\ntine_count = 3"),
     r"\[blade\] tine_count/tine_width belong to kind = 'tines'"),
    ("invalid TOML", ("[travel]", "[travel"), r"bad\.toml: not valid TOML"),
    ("hitch travel reversed", ("travel_mm = [-250.0, 250.0]", "travel_mm = [250.0, -250.0]"),
     r"\[hitch\] travel must be \[min, max\] with min < max, got \[0\.25, -0\.25\] m"),
    ("hitch parks outside its travel", ("safe_position_mm = 0.0", "safe_position_mm = 300.0"),
     r"\[hitch\] safe_position \(0\.3 m\) lies outside the travel \[-0\.25, 0\.25\] m"),
    ("deadline over the tick", ("tick_ms = 10.0", "tick_ms = 10.0\ndeadline_ms = 20"),
     r"\[runtime\] deadline \(0\.02 s\) must not exceed the tick \(0\.01 s\)"),
    ("unknown disc safe state", ('disc_safe = "lift"', 'disc_safe = "spin"'),
     r"\[runtime\] disc_safe must be one of \['hold', 'lift'\], got 'spin'"),
    ("zero tick", ("tick_ms = 10.0", "tick_ms = 0"), r"\[runtime\] tick_ms must be > 0 ms, got 0"),
]  # fmt: skip


@pytest.mark.parametrize("desc, change, pattern", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_rig_file_gets_a_clear_error(tmp_path, desc, change, pattern):
    path = _write(tmp_path, _li_with(*change))
    with pytest.raises(rigs.RigError, match=pattern):
        rigs.load(path)


def test_missing_required_section(tmp_path):
    text = re.sub(r"\[travel\][^\[]*", "", LI.read_text())
    with pytest.raises(rigs.RigError, match=r"bad\.toml: missing required section \[travel\]"):
        rigs.load(_write(tmp_path, text))


def test_gimbal_errors(tmp_path):
    text = XIONG.read_text()
    bad_reach = text.replace("reach_x_mm = [-100.0, 100.0]", "reach_x_mm = [100.0, -100.0]", 1)
    with pytest.raises(rigs.RigError, match=r"\[\[gimbal\]\] #1 reach_x must be \[min, max\]"):
        rigs.load(_write(tmp_path, bad_reach))
    short = text.replace("reach_y_mm = [0.0, 300.0]", "reach_y_mm = [0.0]", 1)
    with pytest.raises(rigs.RigError, match=r"\[\[gimbal\]\] #1 reach_y_mm must have 2 values mm"):
        rigs.load(_write(tmp_path, short))
    first = text.index("[[gimbal]]")
    second = text.index("[[gimbal]]", first + 1)
    as_table = text[:first] + "[gimbal]" + text[first + 10 : second] + text[text.index("[laser]") :]
    with pytest.raises(rigs.RigError, match=r"\[gimbal\] must be an array of tables"):
        rigs.load(_write(tmp_path, as_table))
    neg_step = text.replace("step_deg = 0.088", "step_deg = -0.088", 1)
    with pytest.raises(
        rigs.RigError, match=r"\[\[gimbal\]\] #1 step_deg must be > 0 deg, got -0\.088"
    ):
        rigs.load(_write(tmp_path, neg_step))


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(rigs.RigError, match=r"nope\.toml: no such rig file"):
        rigs.load(tmp_path / "nope.toml")
    with pytest.raises(rigs.RigError, match="is a directory"):
        rigs.load(tmp_path)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(rigs.RigError, match=r"bin\.toml: (not valid TOML|cannot read)"):
        rigs.load(binary)


def test_runtime_data_in_si_and_defaults_without_a_runtime_section(tmp_path):
    li = rigs.load(LI)
    assert li.runtime.tick_s == pytest.approx(0.01)
    assert li.runtime.disc_safe == "lift"
    assert li.hitch is not None and li.hitch.travel_m == pytest.approx((-0.25, 0.25))
    assert li.hitch.speed_m_per_s == pytest.approx(0.05)
    zhang = rigs.load(ZHANG)
    assert zhang.runtime.tine_safe_spin_rad_per_s == pytest.approx(math.pi)  # 30 rpm
    assert float(zhang.blade.drive.accel_rad_per_s2) == pytest.approx(2.0, rel=1e-3)
    text = LI.read_text()
    bare = text[: text.index("[runtime]")] + text[text.index("[vision]") :]
    r = rigs.load(_write(tmp_path, bare)).runtime
    assert (r.tick_s, r.tick_deadline_s, r.disc_safe, r.frame_max_age_s) == (
        0.01,
        0.01,
        "hold",
        0.25,
    )


def test_tine_safe_spin_must_lie_in_the_drive_range(tmp_path):
    text = (ZHANG).read_text()
    bad = text.replace("tine_safe_spin_rpm = 30.0", "tine_safe_spin_rpm = 50.0")
    with pytest.raises(rigs.RigError, match=r"tine_safe_spin \(5\.23599 rad/s\) lies outside"):
        rigs.load(_write(tmp_path, bad))
