"""`wdopt plan`: JSON fields, target files, random instances and every kind of bad input."""

import json
import re
from pathlib import Path

import pytest

from wdopt import cli

XIONG = str(Path(__file__).resolve().parent.parent / "rigs" / "xiong2017_laser.toml")
LI = str(Path(__file__).resolve().parent.parent / "rigs" / "li2015_intrarow.toml")


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def csv(tmp_path, text, name="t.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_plan_random_json(capsys):
    code, out, _ = run(capsys, "plan", "--rig", XIONG, "--random", "40", "--method",
                       "segmentation", "--seed", "3", "--json")  # fmt: skip
    assert code == 0
    plan = json.loads(out)
    assert set(plan) >= {"targets_m", "angles_deg", "order", "route_angle_deg", "travel_s",
                         "dwell_s", "total_s", "method", "segment_size"}  # fmt: skip
    assert len(plan["targets_m"]) == 40
    assert sorted(i for o in plan["order"] for i in o) == list(range(40))
    assert plan["total_s"]["makespan"] == max(plan["total_s"]["per_gimbal"])
    assert sum(plan["dwell_s"]) == pytest.approx(40 * 0.64)


def test_plan_instances_give_a_list_and_one_gimbal(capsys):
    code, out, _ = run(capsys, "plan", "--rig", XIONG, "--random", "10", "--instances", "3",
                       "--gimbals", "1", "--method", "follow-x", "--json")  # fmt: skip
    assert code == 0
    plans = json.loads(out)
    assert len(plans) == 3 and all(len(p["order"]) == 1 for p in plans)
    assert plans[0]["targets_m"] != plans[1]["targets_m"]


def test_plan_target_files(capsys, tmp_path):
    a = csv(tmp_path, "x_m,y_m\n0.0,0.1\n0.05,-0.1\n-0.05,0.2\n", "a.csv")
    b = csv(tmp_path, "id,y_m,x_m\n1,0.1,0.02\n2,-0.2,0.01\n", "b.csv")
    code, out, _ = run(capsys, "plan", "--rig", XIONG, "--targets", a, b, "--method", "best",
                       "--json")  # fmt: skip
    assert code == 0
    plans = json.loads(out)
    assert [p["source"] for p in plans] == [a, b]
    assert plans[1]["targets_m"] == [[0.02, 0.1], [0.01, -0.2]]
    code, out, _ = run(capsys, "plan", "--rig", XIONG, "--targets", a)
    assert code == 0 and "makespan" in out


@pytest.mark.parametrize(
    "text, message",
    [
        ("x,y\n0,0\n", r"t\.csv: line 1: missing column\(s\) x_m, y_m"),
        ("x_m,y_m\n0.0,0.1\nfoo,0.2\n", r"t\.csv: line 3: x_m is not a number: 'foo'"),
        ("x_m,y_m\n0.0,nan\n", r"t\.csv: line 2: y_m must be finite, got 'nan'"),
        ("x_m,y_m\n0.0\n", r"t\.csv: line 2: no value for y_m"),
        ("x_m,y_m\n", r"t\.csv: no target rows after the header"),
        ("", r"t\.csv: empty file"),
        ("x_m,y_m\n0.0,0.1\n0.9,0.1\n0.0,-0.5\n",
         r"t\.csv: 2 target\(s\) out of reach of every gimbal: line 3 \(0\.9, 0\.1\) m, "
         r"line 4 \(0, -0\.5\) m"),
    ],
)  # fmt: skip
def test_bad_target_files(capsys, tmp_path, text, message):
    code, out, err = run(capsys, "plan", "--rig", XIONG, "--targets", csv(tmp_path, text))
    assert code == 2 and out == ""
    assert re.search(message, err), err


def test_unreachable_targets_can_be_skipped_and_are_listed(capsys, tmp_path):
    path = csv(tmp_path, "x_m,y_m\n0.0,0.1\n0.9,0.1\n")
    code, out, _ = run(capsys, "plan", "--rig", XIONG, "--targets", path, "--skip-unreachable",
                       "--json")  # fmt: skip
    assert code == 0
    plan = json.loads(out)
    assert plan["unreachable"] == [1] and plan["angles_deg"][1] is None


def test_plan_argument_errors(capsys, tmp_path):
    code, _, err = run(capsys, "plan", "--rig", LI, "--random", "5")
    assert code == 2 and "has no [[gimbal]] section" in err
    code, _, err = run(capsys, "plan", "--rig", XIONG, "--targets", str(tmp_path / "no.csv"))
    assert code == 2 and "no.csv: no such targets file" in err
    for bad in (["--random", "0"], ["--random", "x"], ["--random", "5", "--method", "tsp"],
                ["--random", "5", "--gimbals", "3"], []):  # fmt: skip
        with pytest.raises(SystemExit) as exc:
            cli.main(["plan", "--rig", XIONG, *bad])
        assert exc.value.code == 2
