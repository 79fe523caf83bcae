"""The expected-outcome design problems (issue 11): both solvers agree on camera_cut (Li), whose
optimum is at least as good as the paper's pose and sits on the view constraints; tine_outcome
(Zhang) takes minutes per solve and is solved by the field trial study, not here."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from wdopt import rigs
from wdopt.design import optimise
from wdopt.design.problem import compile_problem
from wdopt.design.problems import build_problem, load_problem_file, problem_file_for
from wdopt.report import outcome_report

ROOT = Path(__file__).resolve().parents[2]
LI = ROOT / "rigs" / "li2015_intrarow.toml"
ZH = ROOT / "rigs" / "zhang2025_corn.toml"


def spec(rig_path, name, **options):
    s = load_problem_file(problem_file_for(rig_path))[name]
    return dataclasses.replace(s, options={**s.options, **options}) if options else s


def agree(a, b):
    assert a.solution.status == "converged", a.solution.message
    assert b.solution.status == "converged", b.solution.message
    xa, xb = a.solution.x_si, b.solution.x_si
    scale = np.maximum(np.abs(xa), 0.01 * (a.compiled.upper - a.compiled.lower))
    assert float(np.max(np.abs(xa - xb) / scale)) < 1e-4
    assert a.solution.objective == pytest.approx(b.solution.objective, rel=1e-4)


@pytest.mark.slow
def test_li_camera_cut_solvers_agree_and_beat_the_paper_pose():
    rig = rigs.load(LI)
    a = optimise(rig, spec(LI, "camera_cut"), solver="al")
    b = optimise(rig, spec(LI, "camera_cut"), solver="ipopt")
    agree(a, b)
    r = outcome_report(a)
    assert r["constraints"]["plants_in_view"]["active"]
    c = compile_problem(build_problem(rig, spec(LI, "camera_cut")))
    paper = np.array([math.radians(20.8), 1.85])
    assert -float(c.f(paper, c.params())) < a.solution.objective  # fewer nines at the paper's


def test_zhang_tine_outcome_is_solved_on_request_only():
    # Each solve takes minutes (study: studies/field_trials/optimum_check.py), so the problem
    # is kept out of the default job; the spec parses, with the paper's four speeds.
    s = spec(ZH, "tine_outcome")
    assert s.in_demo is False and list(s.options["speeds_m_per_s"]) == [0.30, 0.40, 0.45, 0.55]
    assert s.discrete == {"blade.tine_count": (3,)}
