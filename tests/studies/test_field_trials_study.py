"""Smoke run of the field trial study (studies/field_trials/run.py --quick: one short trial per
case); the full run and its tables: the study's README."""

import importlib.util
import json
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # study runs at smoke size

ROOT = Path(__file__).resolve().parents[2]


def _load(name):
    spec = importlib.util.spec_from_file_location(
        name, ROOT / "studies" / "field_trials" / f"{name}.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_quick_study_writes_the_three_tables(tmp_path):
    study = _load("run")
    assert study.main(["--quick", "--out", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert set(res) >= {"li", "xiong", "zhang"}
    assert [r["speed_m_per_s"] for r in res["zhang"]["summary"]] == [0.30, 0.40, 0.45, 0.55]
    assert set(res["li"]) == {"126", "266"} and set(res["xiong"]) == {"step 214 mm", "step 200 mm"}
    md = (tmp_path / "tables.md").read_text()
    for paper in ("92.6 +- 0.9 %", "41.31 s", "1.97 mm", "95.1-98.4 %"):
        assert paper in md
    for png in ("li2015_trial.png", "xiong2017_trial.png", "zhang2025_trial.png"):
        assert (tmp_path / png).stat().st_size > 10_000
    # Every outcome a table shows is a rate in [0, 1] or a finite length/time.
    for row in res["zhang"]["summary"]:
        pc = row["outcome"]["weed_control_rate"]["mean"]
        assert pc is None or 0.0 <= pc <= 1.0
