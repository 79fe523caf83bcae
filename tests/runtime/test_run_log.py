"""The run log: records round-trip, rotation bounds the disk, a cut last line is a value."""

import json
import math

import numpy as np
import pytest

from wdopt.runtime.log import BadLine, RunLog, read_log


def test_records_round_trip_with_time_distance_and_non_finite_as_null(tmp_path):
    path = tmp_path / "logs" / "run.jsonl"
    with RunLog(path) as log:
        log.write("detection", t_s=0.5, distance_m=0.2, x_m=np.float64(1.25), plants=[1, 2])
        log.write("fault", t_s=0.6, distance_m=float("nan"), what="odometry NaN")
    recs = list(read_log(path))
    assert recs[0] == {"t_s": 0.5, "distance_m": 0.2, "kind": "detection", "x_m": 1.25,
                       "plants": [1, 2]}  # fmt: skip
    assert recs[1]["distance_m"] is None and recs[1]["what"] == "odometry NaN"
    assert log.records == 2


def test_rotation_keeps_the_disk_bounded_and_the_newest_records(tmp_path):
    path = tmp_path / "run.jsonl"
    with RunLog(path, max_bytes=2000, backups=2) as log:
        for i in range(500):
            log.write("command", t_s=i * 0.01, distance_m=i * 0.001, spin_rad_per_s=3.7)
    files = sorted(tmp_path.iterdir())
    assert [f.name for f in files] == ["run.jsonl", "run.jsonl.1", "run.jsonl.2"]
    assert all(f.stat().st_size <= 2000 for f in files)
    recs = [r for r in read_log(path) if not isinstance(r, BadLine)]
    ts = [r["t_s"] for r in recs]
    assert ts == sorted(ts) and ts[-1] == pytest.approx(4.99)  # oldest first, newest kept
    assert len(recs) < 500  # the oldest were rotated away


def test_a_cut_last_line_and_garbage_are_reported_not_raised(tmp_path):
    path = tmp_path / "run.jsonl"
    with RunLog(path) as log:
        log.write("command", t_s=1.0, distance_m=0.3, laser="off")
    with open(path, "a") as fh:
        fh.write('{"t_s": 2.0, "distance_m": 0.4, "ki')  # a run killed mid-line
        fh.write("\n[1, 2]\n")
    out = list(read_log(path))
    assert out[0]["laser"] == "off"
    assert [type(o) for o in out[1:]] == [BadLine, BadLine]
    assert out[1].line == 2 and "not JSON" in out[1].reason
    assert "not a record" in out[2].reason


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="max_bytes must be > 0"):
        RunLog("unused.jsonl", max_bytes=0)


def test_lines_are_plain_json_without_nan(tmp_path):
    path = tmp_path / "run.jsonl"
    with RunLog(path) as log:
        log.write("x", t_s=math.inf, distance_m=0.0)
    (line,) = path.read_text().splitlines()
    assert json.loads(line)["t_s"] is None and "Infinity" not in line
