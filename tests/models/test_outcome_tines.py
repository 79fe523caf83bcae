"""The tine outcome model: jit/vmap/grad safety, its gradient against central differences, the
deterministic limit, damage growing with the position error, and E[P_C] against a brute-force
numpy Monte Carlo of the trial's definitions."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fdcheck import assert_grad_matches_fd

from wdopt.models import blade as bm
from wdopt.models import outcome as om

KEY = jax.random.PRNGKey(0)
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
SMALL = {"samples": 8, "weeds": 3, "tip_samples": 64}


def outcome(radius, spin_max, error, speed=0.45, **kw):
    rotor = dataclasses.replace(ROTOR, radius_m=radius)
    law = om.SpinLaw(0.75 * spin_max, spin_max)
    stats = dataclasses.replace(STATS, error_x_m=error)
    return om.expected_tine_outcome(rotor, stats, speed, KEY, law=law, **{**SMALL, **kw})


def test_jit_vmap_grad_safe_and_in_range():
    pc, pd = jax.jit(outcome)(0.12, 4.19, 0.01)
    assert 0.0 < float(pc) < 1.0 and 0.0 <= float(pd) < 1.0
    radii = jnp.array([0.11, 0.12, 0.14])
    pcs, _ = jax.vmap(lambda r: outcome(r, 4.19, 0.01))(radii)  # same sizes: one compile
    np.testing.assert_allclose(pcs[1], pc, rtol=1e-12)
    g = jax.grad(lambda x: outcome(x[0], x[1], x[2])[0])(jnp.array([0.12, 4.19, 0.01]))
    assert np.all(np.isfinite(g))


@pytest.mark.parametrize("which", [0, 1])
def test_gradient_matches_central_differences(which):
    # Slow travel (0.30 m/s): the spin sits on the drive's lower limit, so the phase slips and
    # every input matters; a large error makes the damage term non-negligible.
    def f(x):
        return outcome(x[0], x[1], x[2], speed=0.30)[which]

    assert_grad_matches_fd(f, np.array([0.13, 4.4, 0.02]), eps=1e-6, rtol=2e-5, atol=1e-8)


def test_zero_error_gives_the_deterministic_clearance_event():
    # Fixed spacing, synchronous spin in range, no error: every crop B passes at the slot phase,
    # so E[P_D] is the sigmoid of the exact clearance at that phase (per slot, softmax-mixed).
    stats = dataclasses.replace(STATS, spacing_width_m=0.0, error_x_m=0.0)
    v, s = 0.45, 0.25
    law = om.SpinLaw(3.0, 6.0)
    spin = float(om.synchronous_spin(ROTOR, law, v, s))
    assert spin == pytest.approx(2 * np.pi * v / (3 * s), rel=1e-6)
    soft = 5e-4
    _, pd = om.expected_tine_outcome(ROTOR, stats, v, KEY, law=law, samples=4, weeds=2,
                                     tip_samples=2048, contact_softness_m=soft,
                                     min_softness_m=1e-5)  # fmt: skip
    pitch = 2 * np.pi / 3
    clear = []
    for frac in (0.0, 0.5):
        r = dataclasses.replace(ROTOR, spin_rad_per_s=spin, forward_speed_m_per_s=v,
                                phase_rad=frac * pitch)  # fmt: skip
        clear.append(float(bm.stem_clearance_m(r, jnp.zeros(2), 0.008)))
    clear = np.array(clear)
    w = np.exp((clear - clear.max()) / 0.002)
    w /= w.sum()
    expect = float(np.sum(w / (1 + np.exp(clear / soft))))
    assert float(pd) == pytest.approx(expect, abs=1e-9)
    assert clear.max() > 0.02  # the stem is well clear at the best slot: P_D ~ 0


def test_damage_rises_with_the_position_error():
    pds = [float(outcome(0.12, 4.19, e, speed=0.30, samples=64)[1]) for e in (0.0, 0.015, 0.03)]
    assert pds[0] < 1e-3
    assert pds[0] < pds[1] < pds[2]
    assert pds[2] > 0.05


def brute_force_pc(rotor, spacing, band, n_weeds, rng, tips_per_tine=3000):
    """The trial's P_C on an endless row of crops every ``spacing`` (tine pattern periodic)."""
    w = float(rotor.tine_width_m)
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
        removed += int(np.sum(d < 0.5 * w))
        counted += len(q)
    return removed / counted, counted


@pytest.mark.slow
def test_weed_control_matches_a_brute_force_monte_carlo():
    v, s = 0.45, 0.25
    stats = dataclasses.replace(STATS, spacing_width_m=0.0, error_x_m=0.0)
    law = om.SpinLaw(3.0, 6.0)
    pc, _ = om.expected_tine_outcome(ROTOR, stats, v, KEY, law=law, samples=256, weeds=16,
                                     tip_samples=768)  # fmt: skip
    spin = float(om.synchronous_spin(ROTOR, law, v, s))
    # Which slot the model picks: the one with the larger clearance (the softmax is ~one-hot).
    pitch = 2 * np.pi / 3
    rotors = [dataclasses.replace(ROTOR, spin_rad_per_s=spin, forward_speed_m_per_s=v,
                                  phase_rad=f * pitch) for f in (0.0, 0.5)]  # fmt: skip
    clear = [float(bm.stem_clearance_m(r, jnp.array([s, 0.0]), 0.008)) for r in rotors]
    best = rotors[int(np.argmax(clear))]
    ref, n = brute_force_pc(best, s, 0.12, 2000, np.random.default_rng(1))
    se = np.sqrt(ref * (1 - ref) / n) + np.sqrt(ref * (1 - ref) / (256 * 16 * 0.8))
    assert abs(float(pc) - ref) < 4 * se, (float(pc), ref, se)
