"""The Zhang tine_design optimum stays where it was, and the faster soft minimum is the same
function as the vmapped logsumexp it replaced, with the same derivatives of every order used."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wdopt import rigs
from wdopt.design import al
from wdopt.design.ipopt import solve_ipopt
from wdopt.design.optimise import start_point
from wdopt.design.problem import compile_problem
from wdopt.design.problems import build_problem, load_problem_file, problem_file_for
from wdopt.models import _trochoid as tr
from wdopt.models._blade_smooth import _soft_min_distance

ZH = Path(__file__).resolve().parents[2] / "rigs" / "zhang2025_corn.toml"
# (radius m, spin rad/s, swept fraction) of the AL optimum before the model was rewritten
# (commit 6b62799, benchmarks/bench_tine_design.py); tine counts 2 and 4 are infeasible.
REFERENCE = {
    0.0: (0.11567146234822079, 3.769911184274686, 0.24121780080546448),
    0.5: (0.10169869840728386, 3.7699111843837967, 0.25241587963658846),
}


def vmapped(points, tips, soft):
    return jax.vmap(lambda q: -soft * jax.nn.logsumexp(-tr.safe_norm(tips - q) / soft))(points)


def test_block_soft_min_is_the_vmapped_logsumexp_in_value_and_gradient():
    rng = np.random.default_rng(4)
    points = jnp.asarray(rng.uniform(-0.1, 0.1, (40, 2)))
    tips = jnp.asarray(rng.uniform(-0.2, 0.2, (300, 2)))
    tips = tips.at[7].set(points[3])  # a tip exactly on a point: finite, zero-gradient distance
    soft = jnp.asarray(0.002)
    a, b = _soft_min_distance(points, tips, soft), vmapped(points, tips, soft)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)

    def total(fn):
        return jax.jit(
            jax.grad(lambda t, s: jnp.sum(jnp.sin(40.0 * fn(points, t, s))), argnums=(0, 1))
        )

    (ga, sa), (gb, sb) = total(_soft_min_distance)(tips, soft), total(vmapped)(tips, soft)
    assert np.all(np.isfinite(ga))
    np.testing.assert_allclose(ga, gb, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(sa, sb, rtol=1e-10)


def test_written_out_derivative_matches_autodiff_forward_reverse_and_second_order():
    rng = np.random.default_rng(5)
    points = jnp.asarray(rng.uniform(-0.1, 0.1, (30, 2)))
    tips0 = jnp.asarray(rng.uniform(-0.2, 0.2, (200, 2)))
    move = jnp.asarray(rng.normal(size=(200, 2)))
    soft = jnp.asarray(0.002)

    def summed(fn, r, s):  # tips and softness driven by two scalars, as a design solve does
        tips = tips0 * (1.0 + 0.1 * r) + 0.01 * r**2 * move
        return jnp.sum(jnp.sin(40.0 * fn(points * (1.0 + 0.05 * r), tips, s)))

    r = jnp.asarray(0.3)
    ja = jax.jit(jax.jacfwd(lambda r, s: summed(_soft_min_distance, r, s), argnums=(0, 1)))(r, soft)
    jb = jax.jit(jax.jacfwd(lambda r, s: summed(vmapped, r, s), argnums=(0, 1)))(r, soft)
    np.testing.assert_allclose(ja, jb, rtol=1e-10)
    ha = jax.jit(jax.hessian(lambda r: summed(_soft_min_distance, r, soft)))(r)
    hb = jax.jit(jax.hessian(lambda r: summed(vmapped, r, soft)))(r)
    np.testing.assert_allclose(ha, hb, rtol=1e-9)


def test_problem_file_sets_the_al_penalty_start():
    spec = load_problem_file(problem_file_for(ZH))["tine_design"]
    assert spec.solver == al.ALSettings(rho0=1e3)


@pytest.mark.slow
def test_al_with_the_file_settings_reaches_the_reference_at_phase_one_half():
    spec = load_problem_file(problem_file_for(ZH))["tine_design"]
    c = compile_problem(build_problem(rigs.load(ZH), spec, choice={"blade.tine_count": 3}))
    p = {"phase_pitch_fraction": 0.5}
    sol = al.solve(c, x0_si=start_point(c, spec, p), params=p, settings=spec.solver)
    assert sol.status == "converged", sol.message
    np.testing.assert_allclose([*sol.x_si, sol.objective], REFERENCE[0.5], rtol=1e-6)


@pytest.mark.slow
def test_three_tine_optimum_at_both_phases_matches_the_reference():
    spec = load_problem_file(problem_file_for(ZH))["tine_design"]
    c = compile_problem(build_problem(rigs.load(ZH), spec, choice={"blade.tine_count": 3}))
    for phase, ref in REFERENCE.items():
        p = {"phase_pitch_fraction": phase}
        sol = solve_ipopt(c, x0_si=start_point(c, spec, p), params=p)
        assert sol.status == "converged", sol.message
        # Both solvers reach the reference to ~3e-10; 1e-6 (well inside the 1e-4) is
        # what a change of the model's numbers, not of rounding, would exceed.
        np.testing.assert_allclose([*sol.x_si, sol.objective], ref, rtol=1e-6)
