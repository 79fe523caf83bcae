"""The tine outcome model: jit/vmap/grad safety, its gradient against central differences (the
quadrature makes it smooth), E[P_D] against a brute-force Monte Carlo of the controller's pass
on the blade model's exact clearance, E[P_C] against a brute-force Monte Carlo of the trial's
definitions (tine width and a wider working width), and damage growing with the error."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fdcheck import assert_grad_matches_fd

from wdopt.models import blade as bm
from wdopt.models import outcome as om

ROTOR = bm.TineRotor(
    radius_m=0.12,
    spin_rad_per_s=3.77,
    forward_speed_m_per_s=0.45,
    tine_width_m=0.01,
    tine_count=3,
    drive=bm.ToolDrive(spin_min_rad_per_s=3.1416, spin_max_rad_per_s=4.1888),
)
STATS = om.RowStats(spacing_m=0.25, spacing_width_m=0.05, stem_radius_m=0.008,
                    band_half_width_m=0.12, error_x_m=0.01)  # fmt: skip
SMALL = {"weed_grid": (8, 8), "gaps": 0}


def outcome(radius, spin_max, error, speed=0.45, **kw):
    rotor = dataclasses.replace(ROTOR, radius_m=radius)
    law = om.SpinLaw(0.75 * spin_max, spin_max)
    stats = dataclasses.replace(STATS, error_x_m=error)
    return om.expected_tine_outcome(rotor, stats, speed, law=law, **{**SMALL, **kw})


def test_jit_vmap_grad_safe_deterministic_and_in_range():
    pc, pd = outcome(0.12, 4.19, 0.01)  # the model is jitted inside
    assert 0.0 < float(pc) < 1.0 and 0.0 <= float(pd) < 1.0
    radii = jnp.array([0.11, 0.12, 0.14])
    pcs, _ = jax.vmap(lambda r: outcome(r, 4.19, 0.01))(radii)
    np.testing.assert_allclose(pcs[1], pc, rtol=1e-12)  # deterministic: no draws
    assert float(pcs[0]) != pytest.approx(float(pcs[2]), rel=1e-3)
    with pytest.raises(ValueError, match="gaps must be 0, 1 or 2, got 3"):
        om.expected_tine_outcome(ROTOR, STATS, 0.45, gaps=3)


def test_gradient_matches_central_differences():
    # Slow travel (0.30 m/s): the spin sits on the drive's lower limit, so the phase slips and
    # every input matters; the gap terms are on (gap rate 5 %). P_D weighted so both count.
    def f(x):
        stats = dataclasses.replace(STATS, error_x_m=x[2], gap_rate=0.05)
        rotor = dataclasses.replace(ROTOR, radius_m=x[0])
        law = om.SpinLaw(0.75 * x[1], x[1])
        pc, pd = om.expected_tine_outcome(rotor, stats, 0.30, law=law, weed_grid=(8, 8))
        return pc + 5.0 * pd

    assert_grad_matches_fd(f, np.array([0.11, 4.4, 0.015]), eps=1e-6, rtol=1e-4, atol=1e-8)


def brute_force_pd(rotor, law, stats, v, n, rng):
    """The controller's pass (module docstring) drawn n times, scored on bm.stem_clearance_m."""
    s = rng.uniform(stats.spacing_m - stats.spacing_width_m, stats.spacing_m +
                    stats.spacing_width_m, n)  # fmt: skip
    spin = np.asarray(om.synchronous_spin(rotor, law, v, s))
    pitch = 2 * np.pi / rotor.tine_count
    slip = pitch - spin * s / v
    xi = -stats.error_x_m * rng.standard_normal(n) + v / spin * slip * (rng.uniform(size=n) - 0.5)

    def clearance(w, frac, x):
        r = dataclasses.replace(rotor, spin_rad_per_s=w, forward_speed_m_per_s=v,
                                phase_rad=frac * pitch)  # fmt: skip
        return bm.stem_clearance_m(r, jnp.stack([x, 0.0]), stats.stem_radius_m, samples=512)

    c = jax.jit(jax.vmap(jax.vmap(clearance, (None, 0, None)), (0, None, 0)))
    fracs = jnp.array([0.0, 0.5])
    nominal = np.asarray(c(jnp.asarray(spin), fracs, jnp.zeros(n)))
    at = np.asarray(c(jnp.asarray(spin), fracs, jnp.asarray(xi)))
    hit = at[np.arange(n), np.argmax(nominal, axis=1)] < 0.0
    return hit.mean()


@pytest.mark.parametrize(("radius", "spin_max"), [(0.10, 4.19), (0.12, 5.24)])
def test_damage_matches_a_brute_force_monte_carlo_of_the_pass(radius, spin_max):
    # 0.30 m/s with the top spin high enough that the bottom of the range is above the
    # synchronous spin: the phase slips, so some stems land on a tine.
    rotor = dataclasses.replace(ROTOR, radius_m=radius)
    law = om.SpinLaw(0.75 * spin_max, spin_max)
    _, pd = om.expected_tine_outcome(rotor, STATS, 0.30, law=law, weed_grid=(4, 4), gaps=0,
                                     spacing_nodes=4, contact_softness_m=1e-5)  # fmt: skip
    n = 6000
    ref = brute_force_pd(rotor, law, STATS, 0.30, n, np.random.default_rng(0))
    se = np.sqrt(ref * (1 - ref) / n)
    assert 0.01 < ref < 0.5  # the case exercises the slip
    assert abs(float(pd) - ref) < 4 * se + 2e-3, (float(pd), ref, se)


def test_damage_rises_with_the_position_error_and_not_with_the_weed_width():
    pds = [float(outcome(0.12, 4.19, e, speed=0.30)[1]) for e in (0.0, 0.015, 0.03)]
    assert pds[0] < 1e-2
    assert pds[0] < pds[1] < pds[2]
    assert pds[2] > 0.05
    pc, pd = outcome(0.12, 4.19, 0.015, speed=0.30, weed_width_m=0.04)
    assert float(pd) == pytest.approx(pds[1], rel=1e-12)
    assert float(pc) > 1.4 * float(outcome(0.12, 4.19, 0.015, speed=0.30)[0])


def brute_force_pc(rotor, spacing, band, n_weeds, rng, half_work, tips_per_tine=3000):
    """The trial's P_C on an endless row of crops every ``spacing`` (tine pattern periodic)."""
    t = np.linspace(-0.3, spacing + 0.3, tips_per_tine) / float(rotor.forward_speed_m_per_s)
    tips = np.asarray(bm.tine_tip_positions(rotor, t)).reshape(-1, 2)
    removed = counted = 0
    while counted < n_weeds:
        q = np.stack([rng.uniform(0, spacing, 4096), rng.uniform(-band, band, 4096)], -1)
        rw = rng.uniform(0.004, 0.008, 4096)
        canopy = rng.uniform(0.05, 0.07, (4096, 2))
        ok = np.ones(4096, bool)
        for k, cx in enumerate((0.0, spacing)):
            ok &= np.hypot(q[:, 0] - cx, q[:, 1]) > canopy[:, k] + 0.01 + rw
        q = q[ok]
        d = np.min(np.linalg.norm(q[:, None, :] - tips[None, ::1, :], axis=-1), axis=1)
        removed += int(np.sum(d < half_work))
        counted += len(q)
    return removed / counted, counted


@pytest.mark.slow
@pytest.mark.parametrize("work", [None, 0.04])
def test_weed_control_matches_a_brute_force_monte_carlo(work):
    v, s = 0.45, 0.25
    stats = dataclasses.replace(STATS, spacing_width_m=0.0, error_x_m=0.0)
    law = om.SpinLaw(3.0, 6.0)
    pc, _ = om.expected_tine_outcome(ROTOR, stats, v, law=law, weed_grid=(64, 64),
                                     weed_width_m=work, gaps=0)  # fmt: skip
    spin = float(om.synchronous_spin(ROTOR, law, v, s))
    pitch = 2 * np.pi / 3
    rotors = [dataclasses.replace(ROTOR, spin_rad_per_s=spin, forward_speed_m_per_s=v,
                                  phase_rad=f * pitch) for f in (0.0, 0.5)]  # fmt: skip
    clear = [float(bm.stem_clearance_m(r, jnp.array([s, 0.0]), 0.008)) for r in rotors]
    best = rotors[int(np.argmax(clear))]
    half = 0.005 if work is None else 0.5 * work
    ref, n = brute_force_pc(best, s, 0.12, 4000, np.random.default_rng(1), half)
    se = np.sqrt(ref * (1 - ref) / n)
    # The soft removal edge (2 mm at this grid) widens each strip by ~0.1 mm a side: 3 % of 5 mm.
    assert abs(float(pc) - ref) < 4 * se + 0.03 * ref, (float(pc), ref, se)
