"""al.solve_batch: each member its own solve (results, statuses and counts of the single solve),
any batch size on one compiled program, per-member starts, and the errors of a bad batch."""

import math
from pathlib import Path

import numpy as np
import pytest

from wdopt import rigs
from wdopt.design import al
from wdopt.design.problem import Constraint, Problem, Variable, compile_problem

RIG = rigs.load(Path(__file__).resolve().parents[2] / "rigs" / "li2015_intrarow.toml")
DEG = math.pi / 180


def tilt(r, p):
    return r.camera.tilt_rad


def height(r, p):
    return r.camera.mount_height_m


def window_problem():
    """min (t - a)^2 + (h - 1.5)^2 s.t. lo <= t + h / 10 <= hi: infeasible where lo > hi."""
    s = lambda r, p: tilt(r, p) + 0.1 * height(r, p)  # noqa: E731
    return Problem(
        "window", "window", RIG,
        (Variable("camera.tilt_rad", 0.0, 1.0), Variable("camera.mount_height_m", 1.0, 2.5)),
        objective=lambda r, p: (tilt(r, p) - p["a"]) ** 2 + (height(r, p) - 1.5) ** 2,
        constraints=(
            Constraint("low", lambda r, p: s(r, p) - p["lo"], ">="),
            Constraint("high", lambda r, p: s(r, p) - p["hi"], "<="),
        ),
        params={"a": 0.3, "lo": 0.2, "hi": 0.6},
    )  # fmt: skip


# Members: free optimum, upper and lower constraint active, and two infeasible windows.
A = np.array([0.3, 0.9, 0.02, 0.3, 0.5, 0.7])
LO = np.array([0.2, 0.2, 0.2, 0.9, 0.5, 0.45])
HI = np.array([0.6, 0.6, 0.6, 0.8, 0.4, 0.65])


@pytest.fixture(scope="module")
def compiled():
    return compile_problem(window_problem())


@pytest.fixture(scope="module")
def singles(compiled):
    return [
        al.solve(compiled, params={"a": a, "lo": lo, "hi": hi})
        for a, lo, hi in zip(A, LO, HI, strict=True)
    ]


def test_mixed_batch_reports_each_members_own_status_and_solution(compiled, singles):
    out = al.solve_batch(compiled, {"a": A, "lo": LO, "hi": HI})
    assert [al.STATUS[k] for k in out["status"]] == [s.status for s in singles]
    assert [s.status for s in singles].count("converged") == 4  # the mix the test is about
    assert {s.status for s in singles} - {"converged"} <= {"infeasible", "max_iterations"}
    assert out["status"][3] != 0 and out["status"][4] != 0
    np.testing.assert_array_equal(out["outer"], [s.outer_iterations for s in singles])
    np.testing.assert_array_equal(out["inner_steps"], [s.inner_steps for s in singles])
    for i, s in enumerate(singles):
        np.testing.assert_allclose(out["x"][i], s.x_si, rtol=1e-10, atol=0)
        assert out["objective"][i] == pytest.approx(s.objective, rel=1e-10)
    np.testing.assert_allclose(out["x"][0], [0.3, 1.5], atol=1e-7)  # the free optimum
    assert out["x"][1, 0] + 0.1 * out["x"][1, 1] == pytest.approx(0.6, abs=1e-8)  # high active
    assert np.all(out["violation"][out["status"] == 0] <= al.ALSettings().feas_tol)
    assert np.all(out["violation"][out["status"] != 0] > 1e-3)


def test_exact_path_is_bit_identical_to_single_solves(compiled, singles):
    out = al.solve_batch(compiled, {"a": A, "lo": LO, "hi": HI}, exact=True)
    np.testing.assert_array_equal(out["x"], np.stack([s.x_si for s in singles]))
    np.testing.assert_array_equal(out["status"], [al.STATUS.index(s.status) for s in singles])
    np.testing.assert_array_equal(out["outer"], [s.outer_iterations for s in singles])


def test_any_batch_size_reuses_one_program_and_results_do_not_depend_on_the_chunk(compiled):
    params = {"a": A, "lo": LO, "hi": HI}
    ref = al.solve_batch(compiled, params, chunk=4)  # two chunks: 4 + 2 (padded)
    before = len(al._CORES)
    for b in (1, 3, 6, 2, 5):
        part = al.solve_batch(compiled, {k: v[-b:] for k, v in params.items()}, chunk=4)
        for k in ref:
            np.testing.assert_array_equal(part[k], ref[k][-b:])
    assert len(al._CORES) == before  # no compile for any of those sizes
    wide = al.solve_batch(compiled, params, chunk=16)
    assert len(al._CORES) == before + 1  # a new chunk capacity is one compile
    for k in ref:
        np.testing.assert_array_equal(wide[k], ref[k])


def test_per_member_starts_and_parameters_left_at_the_problems_values(compiled):
    starts = np.array([[0.05, 1.1], [0.95, 2.4], [0.5, 1.8]])
    out = al.solve_batch(compiled, {}, x0_si=starts, chunk=4)
    assert out["x"].shape == (3, 2)
    for i, x0 in enumerate(starts):
        one = al.solve(compiled, x0_si=x0)
        assert al.STATUS[out["status"][i]] == one.status == "converged"
        np.testing.assert_allclose(out["x"][i], one.x_si, rtol=1e-10)
    np.testing.assert_allclose(out["x"], [[0.3, 1.5]] * 3, atol=1e-7)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"params": {"a": A, "lo": LO[:3]}}, "differ in length"),
        ({"params": {"speed": A}}, "unknown parameter"),
        ({"params": {"a": np.zeros((2, 2))}}, "'a' must be a 1-D batch"),
        ({"params": {"a": A[:0]}}, "empty batch"),
        ({"params": {"a": A}, "chunk": 0}, "chunk = 0"),
        ({"params": {"a": A}, "x0_si": np.zeros((2, 2))}, r"x0_si has shape \(2, 2\)"),
    ],
)
def test_bad_batches_name_what_is_wrong(compiled, kwargs, match):
    with pytest.raises(ValueError, match=match):
        al.solve_batch(compiled, **kwargs)
