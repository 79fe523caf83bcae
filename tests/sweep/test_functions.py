"""The sweep output registry: each function equals the rig report's number at the nominal design,
runs under jit + vmap over substituted rigs, and differentiates."""

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fdcheck import assert_grad_matches_fd

from wdopt import rigs
from wdopt.design.problem import Variable, apply_variables, resolve_variable
from wdopt.design.problems import build_problem, load_problem_file
from wdopt.design.problems import camera_accuracy as ca
from wdopt.report import rig as report
from wdopt.sweep import _functions_models as fm
from wdopt.sweep.functions import FUNCTIONS, SweepFunction, sweep_function

RIGS = Path(__file__).resolve().parents[2] / "rigs"
SEEDS = ("li2015_intrarow", "xiong2017_laser", "zhang2025_corn")


@pytest.fixture(scope="module")
def loaded():
    return {name: rigs.load(RIGS / f"{name}.toml") for name in SEEDS}


def _camera_expected(rep: dict) -> dict[str, float]:
    fp = np.asarray(rep["footprint_m"])
    gsd = rep["gsd_m_per_px"]
    out = {
        "footprint_nearest_ahead_m": rep["nearest_ground_ahead_m"],
        "footprint_farthest_ahead_m": rep["farthest_ground_ahead_m"],
        "footprint_length_m": rep["farthest_ground_ahead_m"] - rep["nearest_ground_ahead_m"],
        "footprint_width_near_m": fp[3, 1] - fp[2, 1],
        "footprint_width_far_m": fp[0, 1] - fp[1, 1],
        "gsd_bottom_across_m_per_px": gsd["bottom"][0],
        "gsd_bottom_along_m_per_px": gsd["bottom"][1],
        "gsd_top_across_m_per_px": gsd["top"][0],
        "gsd_top_along_m_per_px": gsd["top"][1],
    }
    if "visible_row_length_m" in rep:
        out["visible_row_length_min_m"] = min(rep["visible_row_length_m"])
    return out


def _blade_expected(rep: dict) -> dict[str, float]:
    keys = ("theta_max_rad", "loop_length_m", "loop_depth_m", "advance_per_rev_m")
    out = {k: rep[k] for k in keys} | {"blade_speed_ratio": rep["speed_ratio"]}
    if "advance_per_tine_m" in rep:
        out["advance_per_tine_m"] = rep["advance_per_tine_m"]
    return out


def _gimbal_expected(rep: dict) -> dict[str, float]:
    per = rep["gimbals"]
    exact = np.max([g["ground_resolution_exact_m"]["max"] for g in per], axis=0)
    return {
        "gimbal_resolution_max_x_m": rep["ground_resolution_m"]["max"][0],
        "gimbal_resolution_max_y_m": rep["ground_resolution_m"]["max"][1],
        "gimbal_resolution_exact_max_x_m": exact[0],
        "gimbal_resolution_exact_max_y_m": exact[1],
        "gimbal_quantisation_error_max_m": max(g["quantisation_error_m"]["max"] for g in per),
        "gimbal_quantisation_error_mean_m": np.mean(
            [g["quantisation_error_m"]["mean"] for g in per]
        ),
    }  # fmt: skip


def _report_sections(rig) -> dict[str, float]:
    expected: dict[str, float] = {}
    if rig.camera is not None:
        expected |= _camera_expected(report.camera_report(rig))
    if rig.blade is not None:
        # Without a stem radius the report skips its stem clearance scans (seconds of tracing).
        bare = dataclasses.replace(rig, field=dataclasses.replace(rig.field, stem_radius_m=None))
        expected |= _blade_expected(report.blade_report(bare))
    if rig.gimbals:
        expected |= _gimbal_expected(report.gimbal_report(rig))
    return expected


@pytest.mark.slow  # 4-9 s each: the report sections trace eagerly, one compile of every output
@pytest.mark.parametrize("name", SEEDS)
def test_every_applicable_function_equals_the_rig_report(loaded, name):
    rig = loaded[name]
    expected = _report_sections(rig)
    assert len(expected) >= 6
    for key in expected:
        sweep_function(key).check(rig)
    fns = {key: sweep_function(key).fn for key in expected}
    got = jax.jit(lambda r: {key: fn(r) for key, fn in fns.items()})(rig)  # one compile
    for key, want in expected.items():
        assert float(got[key]) == pytest.approx(want, rel=1e-12, abs=1e-15), (name, key)


def test_crop_position_error_is_the_camera_tilt_objective(loaded):
    rig = loaded["li2015_intrarow"]
    spec = load_problem_file(RIGS / "li2015_intrarow.problems.toml")["camera_tilt"]
    problem = build_problem(rig, spec)
    defaults = ca.defaults(rig, ca.BUILDER.options)
    assert {k: defaults[k] for k in fm.LI_NOISE} == pytest.approx(fm.LI_NOISE, rel=1e-15)
    p = {k: jnp.asarray(v) for k, v in problem.params.items()}
    fn = FUNCTIONS["crop_position_error_rms_m"].fn
    want, got = jax.jit(lambda r: (problem.objective(r, p), fn(r)))(rig)
    assert float(got) == pytest.approx(float(want), rel=1e-5)  # the file: 1/sqrt(12) to 6 digits
    assert 0.005 < float(got) < 0.05


def _batched(rig, paths, bounds, name):
    resolved = tuple(
        resolve_variable(rig, Variable(p, lo, hi))
        for p, (lo, hi) in zip(paths, bounds, strict=True)
    )
    fn = FUNCTIONS[name].fn
    rng = np.random.default_rng(1)
    lo = np.array([rv.lower_si for rv in resolved])
    hi = np.array([rv.upper_si for rv in resolved])
    xs = jnp.asarray(lo + (hi - lo) * rng.random((5, len(paths))))
    return resolved, fn, xs  # fmt: skip


@pytest.mark.parametrize(
    ("rig_name", "paths", "bounds", "name"),
    [
        ("li2015_intrarow", ("camera.tilt_deg", "camera.mount_height_m"), ((5, 35), (1, 2.5)),
         "gsd_top_along_m_per_px"),
        ("zhang2025_corn", ("blade.radius_mm", "blade.spin_rpm", "blade.forward_speed_km_per_h"),
         ((40, 90), (25, 45), (0.9, 2.0)), "loop_depth_m"),
        ("xiong2017_laser", ("gimbals.0.height_mm", "gimbals.0.step_deg"),
         ((200, 500), (0.05, 0.2)), "gimbal_resolution_exact_max_x_m"),
    ],
)  # fmt: skip
def test_vmap_over_substituted_rigs_equals_one_at_a_time(loaded, rig_name, paths, bounds, name):
    rig = loaded[rig_name]
    resolved, fn, xs = _batched(rig, paths, bounds, name)
    batch = jax.jit(jax.vmap(lambda x: fn(apply_variables(rig, resolved, x))))(xs)
    one = jax.jit(lambda x: fn(apply_variables(rig, resolved, x)))
    singles = np.array([float(one(x)) for x in xs])
    np.testing.assert_allclose(np.asarray(batch), singles, rtol=1e-13)
    assert np.all(np.isfinite(singles)) and np.ptp(singles) > 0  # the variables move it


def test_gradients_are_finite_and_match_central_differences(loaded):
    rig = loaded["li2015_intrarow"]
    paths, bounds = ("camera.tilt_deg", "camera.mount_height_m"), ((5, 35), (1, 2.5))
    resolved, fn, xs = _batched(rig, paths, bounds, "gsd_bottom_along_m_per_px")
    grads = jax.jit(jax.vmap(jax.grad(lambda x: fn(apply_variables(rig, resolved, x)))))(xs)
    assert np.all(np.isfinite(np.asarray(grads))) and np.all(np.asarray(grads) != 0.0)
    zhang = loaded["zhang2025_corn"]
    resolved, fn, xs = _batched(zhang, ("blade.radius_mm", "blade.spin_rpm"), ((40, 90), (25, 45)),
                                "loop_depth_m")  # fmt: skip
    assert_grad_matches_fd(lambda x: fn(apply_variables(zhang, resolved, x)), xs[0], rtol=1e-6)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown sweep output 'gsd_m'; known: .*loop_length_m"):
        sweep_function("gsd_m")


def test_check_names_the_missing_section_and_field(loaded):
    with pytest.raises(
        ValueError, match=r"xiong2017_laser.toml.*'loop_length_m' needs a \[blade\]"
    ):
        sweep_function("loop_length_m").check(loaded["xiong2017_laser"])
    with pytest.raises(ValueError, match=r"xiong2017_laser.toml: \[field\] needs plant_spacing"):
        sweep_function("crop_position_error_rms_m").check(loaded["xiong2017_laser"])


def test_registry_entries_are_consistent():
    assert len(FUNCTIONS) >= 20
    for key, f in FUNCTIONS.items():
        assert isinstance(f, SweepFunction) and f.name == key
        assert f.needs in ("camera", "blade", "gimbals") and f.doc and f.unit
        unit_suffix = {"m": "_m", "m/px": "_m_per_px", "rad": "_rad", "1": ""}[f.unit]
        assert key.endswith(unit_suffix), key
