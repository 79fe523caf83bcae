"""The augmented-Lagrangian solver, the IPOPT cross-check and sensitivities on problems with
closed-form answers, and bad problems."""

import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from wdopt import rigs
from wdopt.design import al
from wdopt.design.ipopt import solve_ipopt
from wdopt.design.problem import Constraint, Problem, ProblemError, Variable, compile_problem
from wdopt.design.sensitivity import sensitivities

RIG = rigs.load(Path(__file__).resolve().parents[2] / "rigs" / "li2015_intrarow.toml")
DEG = math.pi / 180


def tilt(r, p):
    return r.camera.tilt_rad


def height(r, p):
    return r.camera.mount_height_m


def plane_problem(**params):
    """min (t - a)^2 + (h - b)^2  s.t.  t + h = c: t* = (a - b + c) / 2, h* = (b - a + c) / 2."""
    base = {"a": 0.4, "b": 1.6, "c": 2.0}
    base.update(params)
    return Problem(
        "plane", "plane", RIG,
        (Variable("camera.tilt_rad", 0.0, 1.0), Variable("camera.mount_height_m", 1.0, 2.5)),
        objective=lambda r, p: (tilt(r, p) - p["a"]) ** 2 + (height(r, p) - p["b"]) ** 2,
        constraints=(Constraint("sum", lambda r, p: tilt(r, p) + height(r, p) - p["c"], "=="),),
        params=base,
    )  # fmt: skip


def test_equality_optimum_multiplier_and_agreement():
    c = compile_problem(plane_problem())
    sol = al.solve(c)
    assert sol.status == "converged"
    np.testing.assert_allclose(sol.x_si, [0.4, 1.6], atol=1e-8)  # (0.4 - 1.6 + 2) / 2 = 0.4
    assert sol.lam[0] == pytest.approx(0.0, abs=1e-7)  # the constraint holds at the free optimum
    c2 = compile_problem(plane_problem(c=2.2))
    s_al, s_ip = al.solve(c2), solve_ipopt(c2)
    np.testing.assert_allclose(s_al.x_si, [0.5, 1.7], atol=1e-8)
    # stationarity: 2 (t - a) + lambda = 0 -> lambda = -0.2
    assert s_al.lam[0] == pytest.approx(-0.2, rel=1e-6)
    assert s_ip.status == "converged"
    np.testing.assert_allclose(s_ip.x_si, s_al.x_si, rtol=1e-4)
    assert s_ip.lam[0] == pytest.approx(s_al.lam[0], rel=1e-4)


def test_active_inequality_and_bound_multipliers():
    pb = Problem(
        "ineq", "ineq", RIG,
        (Variable("camera.tilt_deg", 0.0, 40.0), Variable("camera.mount_height_m", 1.0, 2.5)),
        objective=lambda r, p: (tilt(r, p) - 30 * DEG) ** 2 + (height(r, p) - 3.0) ** 2,
        constraints=(Constraint("tilt_max", tilt, "<=", 25 * DEG, unit="rad"),),
    )  # fmt: skip
    c = compile_problem(pb)
    for sol in (al.solve(c), solve_ipopt(c)):
        assert sol.status == "converged", sol.message
        np.testing.assert_allclose(sol.x_si, [25 * DEG, 2.5], rtol=1e-6)
        assert sol.mu[0] == pytest.approx(2 * 5 * DEG, rel=1e-4)  # -df/dt at the bound
        assert sol.bound_multipliers[1] == pytest.approx(2 * 0.5, rel=1e-4)  # upper bound on h
        assert sol.bound_multipliers[0] == 0.0


def test_sensitivities_match_closed_form_and_finite_differences():
    c = compile_problem(plane_problem(c=2.2))
    sol = al.solve(c)
    sens = sensitivities(c, sol)
    np.testing.assert_allclose(sens.dx_dp["c"], [0.5, 0.5], atol=1e-7)
    np.testing.assert_allclose(sens.dx_dp["a"], [0.5, -0.5], atol=1e-7)
    # objective: 2 ((t-a)^2) with t - a = (c - a - b)/2 -> f = (c - a - b)^2 / 2, df/dc = c - a - b
    assert sens.dobjective_dp["c"] == pytest.approx(2.2 - 0.4 - 1.6, rel=1e-6)
    eps = 1e-5
    hi = al.solve(c, params={"c": 2.2 + eps}).x_si
    lo = al.solve(c, params={"c": 2.2 - eps}).x_si
    np.testing.assert_allclose((hi - lo) / (2 * eps), sens.dx_dp["c"], atol=1e-5)


def test_sensitivities_of_an_optimum_held_by_duplicated_constraint_rows():
    # One constraint written twice (as a builder writes it per crop row): both rows active, the
    # KKT matrix with both is singular; the reduced system gives t* = t_max, dt*/dt_max = 1, and
    # df/dt_max = -2 (30 deg - t_max) by the envelope theorem.
    pb = Problem(
        "dup", "dup", RIG,
        (Variable("camera.tilt_deg", 0.0, 40.0), Variable("camera.mount_height_m", 1.0, 2.5)),
        objective=lambda r, p: (tilt(r, p) - 30 * DEG) ** 2 + (height(r, p) - 2.0) ** 2,
        constraints=(Constraint("tilt_max", lambda r, p: jnp.stack([tilt(r, p) - p["t_max"]] * 2),
                                "<=", 0.0, unit="rad"),),
        params={"t_max": 25 * DEG},
    )  # fmt: skip
    c = compile_problem(pb)
    sol = al.solve(c)
    assert sol.ok and sol.x_si[0] == pytest.approx(25 * DEG, rel=1e-7)
    sens = sensitivities(c, sol)
    assert sens.active_constraints == (0, 1)
    np.testing.assert_allclose(sens.dx_dp["t_max"], [1.0, 0.0], atol=1e-6)
    assert sens.dobjective_dp["t_max"] == pytest.approx(-2 * 5 * DEG, rel=1e-5)


def test_batch_equals_sequential():
    c = compile_problem(plane_problem())
    cs = np.linspace(1.9, 2.6, 7)
    batch = al.solve_batch(c, {"c": cs})
    assert np.all(batch["status"] == 0)
    for i, cv in enumerate(cs):
        np.testing.assert_allclose(batch["x"][i], al.solve(c, params={"c": cv}).x_si, atol=1e-9)


def test_infeasible_problem_is_reported_by_both_solvers():
    pb = Problem(
        "infeasible", "infeasible", RIG, (Variable("camera.tilt_deg", 0.0, 40.0),),
        objective=lambda r, p: tilt(r, p) ** 2,
        constraints=(
            Constraint("low", tilt, "<=", 10 * DEG), Constraint("high", tilt, ">=", 20 * DEG)
        ),
    )  # fmt: skip
    c = compile_problem(pb)
    s_al, s_ip = al.solve(c), solve_ipopt(c)
    assert s_al.status != "converged" and s_ip.status != "converged"
    assert s_al.status in ("infeasible", "max_iterations")
    assert "Infeasible" in s_ip.message or s_ip.status == "infeasible"


def test_nan_model_is_reported_not_returned():
    pb = Problem(
        "nan", "nan", RIG, (Variable("camera.tilt_deg", 0.0, 40.0),),
        objective=lambda r, p: -np.sqrt(1.0) * (tilt(r, p) - 30 * DEG) ** 2
        + 0.0 * (tilt(r, p) - 35 * DEG) ** 0.5,  # NaN below 35 deg: where the solve starts
    )  # fmt: skip
    with pytest.raises(ProblemError, match="objective is not finite at the initial design"):
        compile_problem(pb)


def test_nan_during_the_solve_is_a_status_of_both_solvers():
    # Finite at the start (20.8 deg), undefined below 15 deg, and the free minimum is at 10 deg.
    pb = Problem(
        "nan2", "nan2", RIG, (Variable("camera.tilt_deg", 0.0, 40.0),),
        objective=lambda r, p: (tilt(r, p) - 10 * DEG) ** 2 + jnp.log(tilt(r, p) - 15 * DEG),
    )  # fmt: skip
    c = compile_problem(pb)
    for sol in (al.solve(c), solve_ipopt(c, max_iter=50)):
        assert sol.status == "nonfinite" and not sol.ok
        assert "NaN or inf" in sol.message


@pytest.mark.parametrize(
    "variables, message",
    [
        ((Variable("camera.tilt_deg", 30.0, 10.0),), r"bounds must be finite with lower < upper"),
        ((Variable("camera.tlit_deg", 0.0, 10.0),), r"no field 'tlit_deg'"),
        ((Variable("blade.control_width_mm", 1.0, 10.0),), r"control_width_mm.*is not set"),
        ((Variable("gimbals.0.height_mm", 1.0, 10.0),), r"index 0 out of range"),
        ((Variable("camera.image_width_px", 100, 1000),), r"discrete \(static\) field"),
        ((), "at least one variable"),
    ],
)  # fmt: skip
def test_bad_problems_get_clear_errors(variables, message):
    pb = Problem("bad", "bad", RIG, variables, objective=lambda r, p: tilt(r, p) ** 2)
    with pytest.raises(ProblemError, match=message):
        compile_problem(pb)
