"""`wdopt optimise`: listing, JSON to stdout and file, plots, exit codes and bad arguments."""

import json
import shutil
from pathlib import Path

from wdopt import cli

RIGS = Path(__file__).resolve().parent.parent / "rigs"
LI = str(RIGS / "li2015_intrarow.toml")
XIONG = str(RIGS / "xiong2017_laser.toml")
ZHANG = str(RIGS / "zhang2025_corn.toml")


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_list_names_every_problem_with_its_variables(capsys):
    code, out, _ = run(capsys, "optimise", LI, "--list")
    assert code == 0
    assert "camera_tilt" in out and "camera_pose" in out
    assert "camera.tilt_deg" in out and "camera.mount_height_m" in out
    code, out, _ = run(capsys, "optimise", ZHANG, "--list")
    assert "tine_design" in out and "enumerates blade.tine_count" in out


def test_json_to_stdout_has_the_documented_keys(capsys, tmp_path):
    code, out, err = run(
        capsys, "optimise", XIONG, "--problem", "gimbal_height", "--json", "-",
        "--plots", str(tmp_path / "plots"),
    )  # fmt: skip
    assert code == 0
    data = json.loads(out)
    for key in ("optimum", "objective", "constraints", "status", "solver", "solve_time_s"):
        assert key in data
    assert data["status"] == "converged" and data["solver"] == "al"
    assert set(data["optimum"]) == {"gimbals.0.height_mm"}
    assert 250.0 < data["optimum"]["gimbals.0.height_mm"] < 400.0
    res = data["constraints"]["resolution"]
    assert res["active"] and res["multiplier"] > 0 and "margin" in res
    assert data["discrete"]["segment_size"] in [1, 2, 3, 4, 5, 6, 7, 8, 10, 12]
    assert (tmp_path / "plots" / "xiong2017_laser_gimbal_height_scan.png").stat().st_size > 5000
    assert "wrote" in err  # plot paths go to stderr when stdout carries the JSON


def test_json_file_and_ipopt_solver(capsys, tmp_path):
    target = tmp_path / "r" / "li.json"
    code, out, _ = run(
        capsys, "optimise", LI, "--problem", "camera_tilt", "--solver", "ipopt",
        "--json", str(target),
    )  # fmt: skip
    assert code == 0
    assert "camera.tilt_deg" in out and "(active)" in out
    data = json.loads(target.read_text())
    assert data["solver"] == "ipopt" and data["status"] == "converged"
    assert 15.0 < data["optimum"]["camera.tilt_deg"] < 20.8


def test_param_override_with_units_changes_the_optimum(capsys):
    _, out1, _ = run(capsys, "optimise", XIONG, "--problem", "gimbal_height", "--json", "-")
    _, out2, _ = run(
        capsys, "optimise", XIONG, "--problem", "gimbal_height", "--json", "-",
        "--param", "resolution_max_mm=0.7",
    )  # fmt: skip
    h1 = json.loads(out1)["optimum"]["gimbals.0.height_mm"]
    h2 = json.loads(out2)["optimum"]["gimbals.0.height_mm"]
    assert h2 > h1
    assert json.loads(out2)["params"]["resolution_max_m"] == 0.0007


def test_an_infeasible_design_exits_1_with_its_status(capsys):
    code, out, _ = run(
        capsys, "optimise", XIONG, "--problem", "gimbal_height", "--json", "-",
        "--param", "resolution_max_mm=0.3",
    )  # fmt: skip
    assert code == 1
    assert json.loads(out)["status"] == "infeasible"


def test_bad_arguments_get_one_line_and_status_2(capsys, tmp_path):
    code, _, err = run(capsys, "optimise", LI, "--problem", "nope")
    assert code == 2 and "no problem 'nope'" in err and "camera_tilt" in err
    code, _, err = run(capsys, "optimise", LI)
    assert code == 2 and "--problem" in err
    code, _, err = run(capsys, "optimise", LI, "--problem", "camera_tilt", "--param", "x")
    assert code == 2 and "NAME=NUMBER" in err
    code, _, err = run(capsys, "optimise", LI, "--problem", "camera_tilt", "--param", "foo_mm=1")
    assert code == 2 and "unknown parameter(s) ['foo_m']" in err
    lone = tmp_path / "lone.toml"
    shutil.copy(LI, lone)
    code, _, err = run(capsys, "optimise", str(lone), "--list")
    assert code == 2 and "no design-problem file" in err
