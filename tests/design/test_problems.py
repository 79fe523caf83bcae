"""The three seed design problems from the rigs' problem files: both solvers agree, the optima
obey closed forms, bad problem files and choices are reported."""

import math
from pathlib import Path

import numpy as np
import pytest

from wdopt import rigs
from wdopt.design import al, optimise
from wdopt.design.problem import ProblemError, compile_problem
from wdopt.design.problems import (
    ProblemFileError,
    build_problem,
    load_problem_file,
    problem_file_for,
)
from wdopt.design.sensitivity import sensitivities
from wdopt.report import outcome_report, write_outcome

ROOT = Path(__file__).resolve().parents[2]
LI = ROOT / "rigs" / "li2015_intrarow.toml"
XI = ROOT / "rigs" / "xiong2017_laser.toml"
ZH = ROOT / "rigs" / "zhang2025_corn.toml"


def spec(rig_path, name):
    return load_problem_file(problem_file_for(rig_path))[name]


def rel_diff(a, b):
    """Max relative difference of two optima, each variable against max(|x|, 1 % of its range)."""
    xa, xb = a.solution.x_si, b.solution.x_si
    scale = np.maximum(np.abs(xa), 0.01 * (a.compiled.upper - a.compiled.lower))
    return float(np.max(np.abs(xa - xb) / scale))


CASES = [
    (LI, "camera_tilt", None),
    (LI, "camera_pose", None),
    (XI, "gimbal_height", None),
    (ZH, "tine_design", {"blade.tine_count": 3, "phase_pitch_fraction": 0.5}),
]


@pytest.mark.parametrize(("rig_path", "name", "choice"), CASES, ids=[c[1] for c in CASES])
def test_al_and_ipopt_agree_on_every_seed_problem(rig_path, name, choice):
    rig = rigs.load(rig_path)
    a = optimise(rig, spec(rig_path, name), solver="al", choice=choice)
    b = optimise(rig, spec(rig_path, name), solver="ipopt", choice=a.choice)
    assert a.solution.status == "converged", a.solution.message
    assert b.solution.status == "converged", b.solution.message
    # 1e-4 relative (issue 5); both solve to ~1e-9, so a mismatch means a different optimum.
    assert rel_diff(a, b) < 1e-4
    assert a.solution.objective == pytest.approx(b.solution.objective, rel=1e-4)
    r = outcome_report(a)
    assert r["gradient_check"]["objective_max_rel_error"] < 1e-5
    # Each active constraint has a non-negative multiplier (inequalities) and zero margin.
    for cinfo in r["constraints"].values():
        if cinfo["kind"] != "==":
            assert cinfo["multiplier"] >= -1e-9
            assert cinfo["margin"] > -1e-7


def test_li_tilt_optimum_is_the_latency_limit_in_closed_form():
    rig = rigs.load(LI)
    out = optimise(rig, spec(LI, "camera_tilt"))
    cam = rig.camera
    p = out.solution.params
    # The near image edge (v = H - 0.5) maps to one ground line x = x_cam + h tan(tilt - beta).
    beta = math.atan((cam.image_height_px - 0.5 - float(cam.cy_px)) / float(cam.fy_px))
    need = p["speed_max_m_per_s"] * (p["processing_latency_s"] + p["actuation_latency_s"])
    need += p["lead_margin_m"]
    tilt = beta + math.atan((need - float(cam.x_m)) / float(cam.mount_height_m))
    assert out.solution.x_si[0] == pytest.approx(tilt, abs=1e-7)
    r = outcome_report(out)
    assert r["constraints"]["latency_lead"]["active"]
    assert not r["constraints"]["plants_in_view"]["active"]
    # The paper's 20.8 deg is feasible and less accurate: the optimum lies below it.
    assert math.degrees(out.solution.x_si[0]) < 20.8
    c = out.compiled
    paper = np.array([math.radians(20.8)])
    assert np.all(np.asarray(c.g(paper, c.params())) <= 0.0)
    assert float(c.f(paper, c.params())) > out.solution.objective


def test_xiong_height_sits_on_the_resolution_limit_and_its_sensitivity_matches_resolves():
    rig = rigs.load(XI)
    out = optimise(rig, spec(XI, "gimbal_height"))
    r = outcome_report(out)
    assert r["constraints"]["resolution"]["active"]
    assert r["constraints"]["resolution"]["multiplier"] > 0.0  # lower = longer routes
    assert out.choice["segment_size"] in {c["choice"]["segment_size"] for c in out.candidates}
    best = min(c["objective"] for c in out.candidates if c["status"] == "converged")
    assert out.solution.objective == best
    c, sol = out.compiled, out.solution
    sens = sensitivities(c, sol, ["resolution_max_m"])
    step, q = 1e-6, sol.params["resolution_max_m"]
    up = al.solve(c, params={**sol.params, "resolution_max_m": q + step})
    dn = al.solve(c, params={**sol.params, "resolution_max_m": q - step})
    fd = (up.x_si - dn.x_si) / (2 * step)
    np.testing.assert_allclose(sens.dx_dp["resolution_max_m"], fd, rtol=1e-4)
    assert sens.dx_dp["resolution_max_m"][0] > 0  # a coarser requirement allows a higher gimbal


def test_xiong_batch_over_requirements_equals_one_by_one():
    rig = rigs.load(XI)
    c = compile_problem(build_problem(rig, spec(XI, "gimbal_height")))
    req = np.array([0.5e-3, 0.6e-3, 0.7e-3])  # no height gives < 0.483 mm (at 164 mm)
    batch = al.solve_batch(c, {"resolution_max_m": req})
    assert np.all(batch["status"] == 0)
    for i, q in enumerate(req):
        one = al.solve(c, params={"resolution_max_m": float(q)})
        np.testing.assert_allclose(batch["x"][i], one.x_si, rtol=1e-7)
    assert np.all(np.diff(batch["x"][:, 0]) > 0)


def test_zhang_motor_range_makes_slow_travel_infeasible_for_three_tines_but_not_two():
    rig = rigs.load(ZH)
    s = spec(ZH, "tine_design")
    slow = {"forward_speed_m_per_s": 0.30}
    three = optimise(rig, s, solver="ipopt", params=slow, choice={"blade.tine_count": 3})
    assert three.solution.status == "infeasible"  # synchronous spin 24 rpm < 30 rpm
    two = optimise(rig, s, solver="ipopt", params=slow, choice={"blade.tine_count": 2})
    assert two.solution.status == "converged"
    spin = two.solution.x_si[1]
    assert spin == pytest.approx(2 * math.pi * 0.30 / (2 * 0.25), rel=1e-6)  # one tine per plant
    r = outcome_report(two)
    assert r["constraints"]["stem_clearance"]["margin"] > -1e-7


def test_al_reports_infeasible_for_the_motor_limited_case():
    rig = rigs.load(ZH)
    out = optimise(
        rig,
        spec(ZH, "tine_design"),
        params={"forward_speed_m_per_s": 0.55},
        choice={"blade.tine_count": 3},
    )
    assert out.solution.status == "infeasible"
    assert "violated" in out.solution.message


def test_outputs_are_written(tmp_path):
    rig = rigs.load(XI)
    out = optimise(rig, spec(XI, "gimbal_height"), choice={"segment_size": 3})
    paths = write_outcome(out, tmp_path)
    names = {p.name for p in paths}
    assert "xiong2017_laser_gimbal_height.json" in names
    assert "xiong2017_laser_gimbal_height_scan.png" in names
    assert all(p.stat().st_size > 0 for p in paths)


def write(tmp_path, text):
    rig = tmp_path / "r.toml"
    rig.write_text(XI.read_text())
    (tmp_path / "r.problems.toml").write_text(text)
    return rig


GOOD = """
[h]
builder = "gimbal_route"
variables = [{ path = "gimbals.0.height_mm", lower = 150.0, upper = 600.0 }]
"""


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (GOOD.replace("gimbal_route", "nope"), "builder must be one of"),
        (GOOD + "[h.params]\nfoo_mm = 1.0\n", "unknown parameter(s) ['foo_m']"),
        (GOOD + "[h.options]\nbar = 1\n", "unknown option(s) ['bar']"),
        (GOOD + "[h.discrete]\nsegment_size = []\n", "non-empty list"),
        (GOOD + "[h.params]\nresolution_max_mm = 'x'\n", "finite number"),
        (GOOD.replace("variables", "variabels"), "unknown key(s)"),
        (GOOD.replace("builder = ", 'in_demo = "no"\nbuilder = '), "in_demo must be true or false"),
        ("[h\n", "not valid TOML"),
        (GOOD + "[h.solver]\nrho_zero = 1e3\n", "[h].solver: unknown setting 'rho_zero'"),
        (GOOD + "[h.solver]\nrho0 = -1.0\n", "[h].solver: rho0 must be a number > 0"),
        (GOOD + "[h.solver]\nmax_outer = 2.5\n", "max_outer must be an integer, got 2.5"),
    ],
)
def test_bad_problem_files_name_the_file_and_key(tmp_path, text, message):
    rig_path = write(tmp_path, text)
    rig = rigs.load(rig_path)
    with pytest.raises(ProblemFileError, match=r"r\.problems\.toml") as exc:
        specs = load_problem_file(problem_file_for(rig_path))
        build_problem(rig, specs["h"])
    assert message in str(exc.value)


def test_a_solver_table_sets_only_its_al_settings(tmp_path):
    rig_path = write(tmp_path, GOOD + "[h.solver]\nrho0 = 1e3\nmax_outer = 12\n")
    s = load_problem_file(problem_file_for(rig_path))["h"]
    assert s.solver == al.ALSettings(rho0=1000.0, max_outer=12)
    assert isinstance(s.solver.max_outer, int)
    assert load_problem_file(problem_file_for(XI))["gimbal_height"].solver == al.ALSettings()


def test_bad_variable_paths_bounds_and_choices_are_problem_errors(tmp_path):
    rig_path = write(tmp_path, GOOD.replace("gimbals.0.height_mm", "gimbals.3.height_mm"))
    rig = rigs.load(rig_path)
    s = load_problem_file(problem_file_for(rig_path))["h"]
    with pytest.raises(ProblemError, match="out of range"):
        compile_problem(build_problem(rig, s))
    rig_path = write(tmp_path, GOOD.replace("lower = 150.0", "lower = 700.0"))
    s = load_problem_file(problem_file_for(rig_path))["h"]
    with pytest.raises(ProblemError, match="lower < upper"):
        compile_problem(build_problem(rig, s))
    s = load_problem_file(problem_file_for(XI))["gimbal_height"]
    with pytest.raises(ProblemFileError, match="neither a rig field nor a parameter"):
        optimise(rigs.load(XI), s, choice={"blade.wings": 2})


def test_a_rig_without_what_the_builder_needs_is_refused():
    with pytest.raises(ProblemError, match="needs a \\[blade\\] of kind 'tines'"):
        build_problem(rigs.load(LI), spec(ZH, "tine_design"))
