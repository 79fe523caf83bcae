"""The `wdopt` command: rig show/report in JSON and tables, the demo job, and its errors."""

import json
import math
from pathlib import Path

import pytest

from wdopt import cli

RIGS = Path(__file__).resolve().parent.parent / "rigs"
LI = str(RIGS / "li2015_intrarow.toml")
XIONG = str(RIGS / "xiong2017_laser.toml")
ZHANG = str(RIGS / "zhang2025_corn.toml")


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_rig_show_json_is_si_and_nested_like_the_file(capsys):
    code, out, _ = run(capsys, "rig", "show", LI, "--json")
    assert code == 0
    data = json.loads(out)
    assert data["camera"]["tilt_rad"] == pytest.approx(math.radians(20.8))
    assert data["travel"]["speed_m_per_s"] == pytest.approx(1.5 / 3.6)
    assert data["blade"]["spin_rad_per_s"] == pytest.approx(40 * math.pi / 30)
    assert set(data) == {"rig", "camera", "field", "travel", "control", "blade", "hitch",
                         "runtime", "vision", "claim"}  # fmt: skip


def test_rig_show_table_is_in_engineering_units(capsys):
    code, out, _ = run(capsys, "rig", "show", LI)
    assert code == 0
    assert "tilt_deg" in out and "20.8" in out
    assert "speed_km_per_h" in out and "spin_rpm" in out
    assert "mount_height_mm" in out and "1850" in out


def test_rig_report_json_li(capsys):
    code, out, _ = run(capsys, "rig", "report", LI, "--json")
    assert code == 0
    cam = json.loads(out)["camera"]
    assert len(cam["footprint_m"]) == 4
    assert cam["rows_in_view"] == 3  # Li 2015 sec. 2.1: three rows in view
    assert min(cam["plants_per_row_in_view"]) >= 3  # and at least three crops per row
    bottom, top = cam["gsd_m_per_px"]["bottom"], cam["gsd_m_per_px"]["top"]
    assert top[1] > bottom[1] > 0  # farther rows see coarser ground


def test_rig_report_json_xiong_reproduces_the_resolution_range(capsys):
    code, out, _ = run(capsys, "rig", "report", XIONG, "--json")
    assert code == 0
    rep = json.loads(out)
    assert "blade" not in rep
    res = rep["gimbal"]["ground_resolution_m"]
    # Xiong 2017 sec. 2.4.1: (0.49, 0.49) mm to (0.54, 0.60) mm, given to 0.01 mm.
    assert [1e3 * v for v in res["min"]] == pytest.approx([0.49, 0.49], abs=0.005)
    assert [1e3 * v for v in res["max"]] == pytest.approx([0.54, 0.60], abs=0.005)


def test_rig_report_json_zhang_blade(capsys):
    code, out, _ = run(capsys, "rig", "report", ZHANG, "--json")
    assert code == 0
    blade = json.loads(out)["blade"]
    for key in ("speed_ratio", "theta_max_rad", "loop_length_m", "loop_depth_m",
                "advance_per_rev_m"):  # fmt: skip
        assert math.isfinite(blade[key])
    rpm = blade["spin_rad_per_s"] * 30 / math.pi
    assert 30.0 <= rpm <= 40.0  # the paper's motor range, Table 1
    assert blade["advance_per_tine_m"] == pytest.approx(0.25, rel=1e-9)  # one tine per plant


def test_rig_report_table(capsys):
    code, out, _ = run(capsys, "rig", "report", XIONG)
    assert code == 0
    assert "ground_resolution_mm" in out


def test_missing_rig_file_is_one_clear_line(capsys, tmp_path):
    code, out, err = run(capsys, "rig", "report", str(tmp_path / "none.toml"))
    assert code == 2 and out == ""
    assert err.strip() == f"wdopt: error: {tmp_path / 'none.toml'}: no such rig file"


def test_bad_rig_value_names_file_section_key_value_unit(capsys, tmp_path):
    bad = tmp_path / "li.toml"
    bad.write_text(Path(LI).read_text().replace("tilt_deg = 20.8", "tilt_deg = 120"))
    code, _, err = run(capsys, "rig", "show", str(bad), "--json")
    assert code == 2
    assert "li.toml: [camera] tilt_deg must be <= 89 deg, got 120" in err


def test_footprint_past_the_horizon_is_reported_not_crashed(capsys, tmp_path):
    bad = tmp_path / "li.toml"
    bad.write_text(Path(LI).read_text().replace("tilt_deg = 20.8", "tilt_deg = 80"))
    code, _, err = run(capsys, "rig", "report", str(bad))
    assert code == 2
    assert "past the horizon" in err and "li.toml" in err


def test_bad_arguments_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["rig", "frobnicate", LI])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        cli.main([])
    assert exc.value.code == 2


def test_demo_writes_reports_figures_and_summary(capsys, tmp_path):
    code, out, _ = run(
        capsys, "demo", "--out", str(tmp_path / "out"), "--no-design", "--no-learned"
    )
    assert code == 0
    for name in ("li2015_intrarow", "xiong2017_laser", "zhang2025_corn"):
        folder = tmp_path / "out" / name
        assert json.loads((folder / "report.json").read_text())["rig"] == name
        png = (folder / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "| xiong2017_laser | ground resolution max (x, y) |" in summary
    assert "wrote 10 files" in out


def test_demo_solves_the_design_problems_with_both_solvers(capsys, tmp_path):
    code, _, _ = run(capsys, "demo", "--out", str(tmp_path / "out"), "--rig", XIONG, "--no-learned")
    assert code == 0
    folder = tmp_path / "out" / "xiong2017_laser" / "design"
    data = json.loads((folder / "xiong2017_laser_gimbal_height.json").read_text())
    assert data["status"] == "converged"
    assert (folder / "xiong2017_laser_gimbal_height_history.png").exists()
    summary = (tmp_path / "out" / "summary.md").read_text()
    row = next(line for line in summary.splitlines() if "| gimbal_height |" in line)
    assert "converged" in row and "resolution" in row
    # AL vs IPOPT column: "<rel optimum> / <rel objective> (converged)", both below 1e-4
    rel_x, rel_f = (float(v) for v in row.split("|")[8].split("(")[0].split("/"))
    assert rel_x < 1e-4 and rel_f < 1e-4


def test_demo_validates_every_rig_before_writing(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[rig]\nname = 'x'\n")
    code, _, err = run(capsys, "demo", "--out", str(tmp_path / "o"), "--rig", LI, "--rig",
                       str(bad))  # fmt: skip
    assert code == 2 and "bad.toml" in err
    assert not (tmp_path / "o").exists()
