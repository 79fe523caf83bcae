"""The tine controller's control law: reachable phase increments, the DP against brute force, the
planned profile's limits, and its clearances against the blade model.

References are independent: a spin profile integrated step by step, an exhaustive search over
the DP's grid, and :func:`wdopt.models.blade.stem_clearance_m` for a constant spin.
"""

from __future__ import annotations

import math
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wdopt import rigs
from wdopt.models import blade as bl
from wdopt.runtime.controllers import _tines_law as law
from wdopt.runtime.controllers._tines_solver import LawSettings, TineLaw

RIG = rigs.load(Path(__file__).resolve().parents[2] / "rigs" / "zhang2025_corn.toml")
V = 0.45


@pytest.fixture(scope="module")
def tl() -> TineLaw:
    t = TineLaw(RIG, LawSettings())
    t.compile()
    return t


def profile_integral(wa: float, wb: float, t: float, p: float, a: float, n: int = 20000) -> float:
    """Phase turned by the ramp-plateau-ramp profile, integrated on a fine grid."""
    r1, r2 = abs(p - wa) / a, abs(p - wb) / a
    ts = (np.arange(n) + 0.5) * t / n
    w = np.where(ts < r1, wa + np.sign(p - wa) * a * ts,
                 np.where(ts > t - r2, wb - np.sign(wb - p) * a * (t - ts), p))  # fmt: skip
    return float(np.sum(w) * t / n)


@pytest.mark.parametrize(("wa", "wb", "t"), [(3.3, 4.0, 0.5), (4.1, 3.2, 0.5), (3.6, 3.6, 0.6),
                                             (3.2, 3.25, 0.2)])  # fmt: skip
def test_increment_range_is_the_extreme_profiles(tl: TineLaw, wa, wb, t):
    c = tl.consts
    a, lo, hi = (float(x) for x in (c.accel, c.lo, c.hi))
    i_min, i_max, ok = (float(x) for x in law.increment_range(c, jnp.asarray(wa), jnp.asarray(wb),
                                                              jnp.asarray(t)))  # fmt: skip
    assert ok
    # Every plateau the limits allow (both ramps fit in t) gives an increment inside the range,
    # and the extreme plateaus give its ends.
    plateaus = np.linspace(lo, hi, 201)
    fits = (np.abs(plateaus - wa) + np.abs(plateaus - wb)) / a <= t
    got = [profile_integral(wa, wb, t, p, a) for p in plateaus[fits]]
    assert min(got) >= i_min - 1e-4 and max(got) <= i_max + 1e-4
    assert min(got) == pytest.approx(i_min, abs=0.02) and max(got) == pytest.approx(i_max, abs=0.02)
    assert np.all(np.diff(got) >= -1e-9)  # I(p) increases with the plateau


def test_dp_equals_exhaustive_search():
    # A small grid (3 spin levels x 12 bins, 4 stems, random costs): the DP's optimum and its
    # back-tracked path must equal the best of all 36^4 state sequences the windows allow.
    c = TineLaw(RIG, LawSettings(phase_bins=12, spin_levels=3))
    lo, hi = c.lo, c.hi
    consts = law.LawConsts(rotor=RIG.blade, table=jnp.zeros((2, 12, 2)), lam0=jnp.asarray(0.5),
                           dlam=jnp.asarray(1.0), y0=jnp.asarray(0.0), dy=jnp.asarray(1.0),
                           spins=jnp.linspace(lo, hi, 3), accel=jnp.asarray(1.9),
                           lo=jnp.asarray(lo), hi=jnp.asarray(hi), tail_spin=jnp.asarray(lo),
                           sigma=jnp.asarray(1.0), reach=jnp.asarray(0.1),
                           stem_clear=jnp.asarray(0.0))  # fmt: skip
    rng = np.random.default_rng(0)
    n_k, n_q, n_g = 4, 3, 12
    pitch = 2 * math.pi / 3
    dpsi = pitch / n_g
    spins = np.linspace(lo, hi, n_q)
    q_of, g_of = np.arange(n_q * n_g) // n_g, np.arange(n_q * n_g) % n_g

    ranges = jax.jit(lambda wa, wb, t: law.increment_range(consts, wa, wb, t))
    best_path = jax.jit(lambda *a: law._best_path(consts, *a))

    def allowed(wa, wb, t, rel_rad):  # the window rule, elementwise over numpy arrays
        wa, wb = np.broadcast_arrays(np.asarray(wa, float), np.asarray(wb, float))
        i_min, i_max, ok = (np.asarray(x) for x in ranges(wa, wb, np.full(wa.shape, t)))
        return ok & (np.mod(rel_rad - (i_min - 0.5 * dpsi), pitch) <= i_max - i_min + dpsi)

    for _ in range(4):
        cost = rng.uniform(0.0, 1.0, (n_k, n_q, n_g))
        tau = np.cumsum(rng.uniform(0.3, 0.7, n_k))
        phi0, w0 = float(rng.uniform(0, 6)), float(rng.uniform(lo, hi))
        qs, gs, total = best_path(phi0, w0, tau, cost, np.ones(n_k, bool))
        flat = cost.reshape(n_k, -1)
        acc = np.where(allowed(w0, spins[q_of], tau[0], g_of * dpsi - phi0), flat[0], np.inf)
        for i in range(1, n_k):
            step = allowed(spins[q_of][:, None], spins[q_of][None, :], tau[i] - tau[i - 1],
                           (g_of[None, :] - g_of[:, None]) * dpsi)  # fmt: skip
            acc = acc[..., None] + np.where(step, flat[i][None, :], np.inf).reshape(
                (1,) * (i - 1) + step.shape)  # fmt: skip
        best = np.unravel_index(np.argmin(acc), acc.shape)
        assert float(total) == pytest.approx(float(acc[best]), abs=1e-12)
        path = [int(q) * n_g + int(g) for q, g in zip(qs, gs, strict=True)]
        assert float(acc[tuple(path)]) == pytest.approx(float(total), abs=1e-12)


def run_plan(tl: TineLaw, xs, *, phase=0.7, spin=3.5, ys=None):
    gaps = np.diff(xs, prepend=0.0)
    gaps[0] = 0.0  # no stem before the first
    stems = [(i, float(x), 0.0 if ys is None else ys[i], float(gaps[i])) for i, x in enumerate(xs)]
    return tl.collect(*tl.dispatch(d_start_m=0.0, phase_rad=phase, spin_rad_per_s=spin,
                                   speed_m_per_s=V, stems=stems))  # fmt: skip


def test_plan_profile_respects_the_drive_and_passes_through_its_phases(tl: TineLaw):
    xs = 0.3 + np.cumsum([0.21, 0.29, 0.22, 0.26, 0.20])
    p = run_plan(tl, xs)
    assert p.finite
    t, phi, w, acc = (np.array(a) for a in (p.seg_t, p.seg_phi, p.seg_w, p.seg_acc))
    assert np.all(np.diff(t) >= -1e-12)
    assert phi[0] == pytest.approx(0.7) and w[0] == pytest.approx(3.5)
    assert np.all(np.abs(acc) <= tl.accel * (1 - tl.settings.accel_margin) + 1e-12)
    # Continuity: each segment starts where the previous one ends.
    dt = np.diff(t)
    np.testing.assert_allclose(phi[:-1] + w[:-1] * dt + 0.5 * acc[:-1] * dt**2, phi[1:],
                               atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(w[:-1] + acc[:-1] * dt, w[1:], atol=1e-9)
    assert np.all(w >= tl.lo - 1e-9) and np.all(w <= tl.hi + 1e-9)
    # Profile.at (what the controller follows) at each pass gives the pass phase.
    for x in xs:
        phase_at, _ = p.at(float(x))
        seg_phase = float(law.profile_phase((jnp.asarray(t), jnp.asarray(phi), jnp.asarray(w),
                                             jnp.asarray(acc)), jnp.asarray(x / V)))  # fmt: skip
        assert phase_at == pytest.approx(seg_phase, abs=1e-9)
    assert p.stem_ids == list(range(5)) and p.pass_d_m == pytest.approx(list(xs))


def constant_rotor(spin: float, phase_at_stem: float) -> bl.TineRotor:
    return eqx.tree_at(lambda r: (r.spin_rad_per_s, r.phase_rad, r.forward_speed_m_per_s),
                       RIG.blade, (jnp.asarray(spin), jnp.asarray(phase_at_stem),
                                   jnp.asarray(V)))  # fmt: skip


@pytest.mark.parametrize(("phase", "y"), [(0.3, 0.0), (1.05, 0.0), (2.0, 0.02), (0.6, -0.03)])
def test_clearances_equal_the_blade_model_at_constant_spin(tl: TineLaw, phase, y):
    c, w = tl.consts, 3.77
    ref = float(bl.stem_clearance_m(constant_rotor(w, phase), jnp.array([0.0, y]), 0.008))
    # A one-segment profile at constant spin passing the stem at tau = 1 s with that phase.
    prof = tuple(jnp.asarray(a) for a in ([0.0], [phase - w], [w], [0.0]))
    got = float(jax.jit(lambda *a: law.plan_clearances(c, *a, samples=192))(
        prof, V, np.array([1.0]), np.array([y]))[0])  # fmt: skip
    assert got == pytest.approx(ref, abs=2e-4)  # 192 samples over the window: < 0.2 mm
    # The command record of that motion (one entry per 10 ms tick) gives it too.
    d = np.arange(-0.5, 0.5, V * 0.01)
    rec = float(tl.record_clearance(d, phase + w * d / V, np.ones_like(d), y))
    assert rec == pytest.approx(ref, abs=2e-4)
    ok = np.ones_like(d)
    ok[np.argmin(np.abs(d))] = 0.0  # one tick without a phase command inside the window
    assert tl.record_clearance(d, phase + w * d / V, ok, y) is None  # clearance unknown


def test_even_spacing_gets_the_best_phase_for_every_stem(tl: TineLaw):
    # Stems at the rig's spacing: one tine per plant at the nominal 36 rpm holds the best phase
    # for all of them; the table's best clearance at that speed ratio is what each gets (the bins
    # are 0.033 rad apart and the clearance changes by about 0.1 m/rad: within 2 mm).
    s = float(RIG.field.plant_spacing_m)
    xs = 0.6 + s * np.arange(6)
    w_nom = float(bl.spin_for_plant_spacing(V, s, 3))
    clear_at = jax.vmap(lambda ph: bl.stem_clearance_m(constant_rotor(w_nom, ph),
                                                       jnp.array([0.0, 0.0]), 0.008))  # fmt: skip
    best = float(jnp.max(clear_at(jnp.linspace(0, 2 * math.pi / 3, 241))))
    p = run_plan(tl, xs, spin=w_nom)
    assert min(p.clearance_m) >= best - 2e-3
    assert p.required_w[1:] == pytest.approx([w_nom] * 5)


def test_short_spacing_spreads_the_damage(tl: TineLaw):
    # 0.20 m needs 45 rpm, past the 40 rpm drive: no plan keeps the best phase, and the one of
    # least predicted damage shares the phase error rather than sacrificing one stem.
    xs = 0.6 + 0.20 * np.arange(6)
    p = run_plan(tl, xs, spin=tl.hi)
    assert p.finite
    assert all(r > tl.spin_max for r in p.required_w[1:])
    clear = np.array(p.clearance_m)
    assert clear.min() > 0.0  # no stem hit over these six
    assert clear.max() - clear.min() < 0.03
