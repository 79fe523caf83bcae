"""Tests for wdopt.models.blade: trochoid geometry, stem clearance, swept band, C-type disc.

References are independent of the implementation: dense numpy sampling of the tip paths (extrema,
crossings, brute-force distances, hard grid counts), closed forms, float64 central differences.
"""

import functools
import logging
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fdcheck import central_difference as central_diff
from hypothesis import given, settings
from hypothesis import strategies as st

from wdopt.models import blade as bl

TAU = 2.0 * np.pi
HYP = settings(max_examples=25, deadline=None)


def rotor_with_ratio(lam, *, R=0.12, spin=10.0, **kw):
    """Return a rotor with speed ratio lam: v = lam * omega * R."""
    return bl.TineRotor(R, spin, lam * spin * R, **kw)


def numpy_fields(tool):
    """Return the tool with numpy fields, for the numpy references (the model stores JAX arrays)."""
    return jax.tree.map(np.asarray, tool)


def np_tips(R, spin, v, lateral, phase, n, t):
    """Return tip x, y (T, N) by the Zhang eq. (25) parametrisation, numpy."""
    th = spin * t[:, None] + phase + TAU * np.arange(n) / n
    return v * t[:, None] + R * np.sin(th), lateral + R * np.cos(th)


# --- Closed forms and shapes ----------------------------------------------------------------------


def test_speed_ratio_advance_and_spin_closed_form():
    rot = bl.TineRotor(0.12, 5.0, 0.45, tine_count=3)
    np.testing.assert_allclose(bl.speed_ratio(rot), 0.45 / (5.0 * 0.12), rtol=1e-15)
    np.testing.assert_allclose(bl.advance_per_rev_m(rot), TAU * 0.45 / 5.0, rtol=1e-15)
    np.testing.assert_allclose(bl.advance_per_tine_m(rot), TAU * 0.45 / 15.0, rtol=1e-15)
    spin = bl.spin_for_plant_spacing(0.45, 0.25, 3)
    np.testing.assert_allclose(spin, TAU * 0.45 / 0.75, rtol=1e-15)
    # With that spin one tine passes per plant: advance per tine = plant spacing.
    np.testing.assert_allclose(
        bl.advance_per_tine_m(bl.TineRotor(0.12, spin, 0.45, tine_count=3)), 0.25, rtol=1e-14
    )
    # The disc is one tine for the trochoid quantities.
    disc = bl.CutoutDisc(0.15, np.pi / 2, 4.0, 0.3, 0.1)
    np.testing.assert_allclose(bl.speed_ratio(disc), 0.3 / 0.6, rtol=1e-15)
    np.testing.assert_allclose(bl.advance_per_tine_m(disc), bl.advance_per_rev_m(disc))
    same = bl.TineRotor(0.15, 4.0, 0.3)  # the rim traces the trochoid of a one-tine rotor
    for f in (bl.theta_max_rad, bl.loop_length_m, bl.loop_depth_m, bl.self_intersection_rad):
        np.testing.assert_allclose(f(disc), f(same), rtol=1e-15)


def test_tine_tip_positions_shape_values_and_period():
    rot = bl.TineRotor(0.12, 7.0, 0.4, axis_lateral_m=0.03, phase_rad=0.3, tine_count=3)
    t = np.linspace(-1.0, 2.0, 20).reshape(4, 5)
    p = np.asarray(bl.tine_tip_positions(rot, t))
    assert p.shape == (4, 5, 3, 2)
    x, y = np_tips(0.12, 7.0, 0.4, 0.03, 0.3, 3, t.reshape(-1))
    np.testing.assert_allclose(p.reshape(-1, 3, 2)[..., 0], x, atol=1e-15)
    np.testing.assert_allclose(p.reshape(-1, 3, 2)[..., 1], y, atol=1e-15)
    # One revolution later every tip is one advance per revolution further along x.
    q = np.asarray(bl.tine_tip_positions(rot, t + TAU / 7.0))
    np.testing.assert_allclose(
        q - p, np.broadcast_to([float(bl.advance_per_rev_m(rot)), 0.0], p.shape), atol=1e-14
    )
    # A 1/N revolution later tine k is where tine k+1 was, shifted by the advance per tine.
    r = np.asarray(bl.tine_tip_positions(rot, t + TAU / 21.0))
    np.testing.assert_allclose(
        r[..., 0, :] - p[..., 1, :] - [float(bl.advance_per_tine_m(rot)), 0.0], 0.0, atol=1e-14
    )
    disc = bl.CutoutDisc(0.15, 1.0, 4.0, 0.3, 0.1)
    assert bl.tine_tip_positions(disc, jnp.zeros(7)).shape == (7, 1, 2)


# --- Loop geometry against dense sampling ---------------------------------------------------------

LAMBDAS = [0.05, 0.3, 0.6, 0.9, 0.995]


@pytest.mark.parametrize("lam", LAMBDAS)
def test_theta_max_and_loop_length_vs_dense_sampling(lam):
    R = 0.12
    rot = rotor_with_ratio(lam, R=R)
    th = np.linspace(0.0, TAU, 1_000_001)
    x = R * (lam * th + np.sin(th))  # x over one tine revolution, eq. (25) with t = theta / omega
    first = th <= np.pi
    # On [0, pi] x rises up to the first vertical tangent and then falls; on [pi, 2 pi] it falls to
    # the second tangent and rises again. Grid step 6.3e-6 rad: argmax is within one step.
    i_max = np.argmax(np.where(first, x, -np.inf))
    i_min = np.argmin(np.where(~first, x, np.inf))
    np.testing.assert_allclose(bl.theta_max_rad(rot), th[i_max], atol=1e-5)
    np.testing.assert_allclose(TAU - bl.theta_max_rad(rot), th[i_min], atol=1e-5)
    # The extremes are quadratic, so the sampled length is off by ~R * step^2 ~ 1e-12.
    np.testing.assert_allclose(bl.loop_length_m(rot), x[i_max] - x[i_min], atol=1e-10)
    assert bool(bl.has_loop(rot))


@pytest.mark.parametrize("lam", LAMBDAS)
def test_self_intersection_and_depth_vs_dense_crossing(lam):
    R, lateral = 0.12, 0.02
    rot = rotor_with_ratio(lam, R=R, axis_lateral_m=lateral)
    # Branch A: theta in (0, pi), y falling; branch B: theta in (pi, 2 pi), y rising. Both are
    # graphs x(y); the loop crossing is where they meet away from the shared bottom point.
    # Branch A stops 0.01 rad short of the bottom, where x(y) is singular and the interpolation
    # noise would exceed the tiny gap; the crossing is farther up (phi* > arccos(0.995) = 0.1).
    th = np.linspace(1e-9, np.pi - 1e-2, 1_000_001)
    xa, ya = R * (lam * th + np.sin(th)), lateral + R * np.cos(th)
    thb = np.linspace(np.pi + 1e-9, TAU - 1e-9, 1_000_001)
    xb, yb = R * (lam * thb + np.sin(thb)), lateral + R * np.cos(thb)
    gap = xa - np.interp(ya, yb, xb)  # yb increasing; xa - xb on branch A's samples
    k = np.nonzero((gap[:-1] < 0) != (gap[1:] < 0))[0]
    assert k.size == 1  # one crossing per loop
    k = k[0]
    w = gap[k] / (gap[k] - gap[k + 1])
    y_cross = ya[k] + w * (ya[k + 1] - ya[k])
    theta_cross = th[k] + w * (th[k + 1] - th[k])
    # Linear interpolation on a 3e-6 rad grid: crossing error ~ step^2 ~ 1e-11, amplified near
    # lambda -> 1 by the shallow crossing; 1e-7 is a safe bound for the five ratios here.
    np.testing.assert_allclose(bl.self_intersection_rad(rot), theta_cross, atol=1e-7)
    np.testing.assert_allclose(bl.loop_depth_m(rot), y_cross - (lateral - R), atol=1e-8)
    phi = float(bl.self_intersection_half_angle_rad(rot))
    np.testing.assert_allclose(np.sin(phi), lam * phi, atol=1e-14)


def test_no_loop_values_and_finite_gradients():
    for lam in (1.0, 1.3, 4.0):
        rot = rotor_with_ratio(lam)
        assert not bool(bl.has_loop(rot))
        assert float(bl.theta_max_rad(rot)) == np.pi
        assert float(bl.loop_length_m(rot)) == 0.0
        assert float(bl.loop_depth_m(rot)) == 0.0
        assert np.isnan(bl.self_intersection_half_angle_rad(rot))
        assert np.isnan(bl.self_intersection_rad(rot))
    for f in (bl.theta_max_rad, bl.loop_length_m, bl.loop_depth_m):
        g = jax.grad(lambda v, f=f: f(bl.TineRotor(0.1, 2.0, v)))(0.5)  # lambda = 2.5
        assert float(g) == 0.0
    # lambda = 0: the loop is the whole circle.
    rot = bl.TineRotor(0.1, 2.0, 0.0)
    np.testing.assert_allclose(bl.loop_length_m(rot), 0.2, rtol=1e-15)
    np.testing.assert_allclose(bl.loop_depth_m(rot), 0.2, rtol=1e-14)


@pytest.mark.parametrize("lam", [0.1, 0.45, 0.85])
def test_loop_gradients_vs_ift_and_central_differences(lam):
    R, spin = 0.12, 10.0

    def rot(v):
        return bl.TineRotor(R, spin, v)

    v = lam * spin * R
    phi = float(bl.self_intersection_half_angle_rad(rot(v)))
    ift = phi / (np.cos(phi) - lam)  # implicit function theorem on sin(phi) = lambda phi
    dlam_dv = 1.0 / (spin * R)
    g = jax.grad(lambda v: bl.self_intersection_half_angle_rad(rot(v)))(v)
    np.testing.assert_allclose(g, ift * dlam_dv, rtol=1e-10)
    # FD error: h^2 f''' + (solver tolerance ~1e-15) / h ~ 1e-9 relative.
    for f in (
        bl.self_intersection_half_angle_rad,
        bl.self_intersection_rad,
        bl.loop_depth_m,
        bl.loop_length_m,
        bl.theta_max_rad,
    ):
        fd = central_diff(lambda x, f=f: f(rot(x[0])), [v])[0]
        np.testing.assert_allclose(jax.grad(lambda v, f=f: f(rot(v)))(v), fd, rtol=1e-6)
    # d L / d lambda = -2 R arccos(lambda) (docstring derivation).
    g_len = jax.grad(lambda v: bl.loop_length_m(rot(v)))(v)
    np.testing.assert_allclose(g_len, -2 * R * np.arccos(lam) * dlam_dv, rtol=1e-12)


def test_trochoid_jit_vmap_equal_eager():
    vs = jnp.linspace(0.1, 1.5, 7)  # lambda from 0.083 to 1.25: both sides of the loop limit
    fns = (
        bl.speed_ratio,
        bl.theta_max_rad,
        bl.loop_length_m,
        bl.loop_depth_m,
        bl.self_intersection_rad,
        bl.advance_per_rev_m,
    )
    for f in fns:
        eager = np.array([float(f(bl.TineRotor(0.12, 10.0, v, tine_count=2))) for v in vs])
        batched = jax.jit(jax.vmap(lambda v, f=f: f(bl.TineRotor(0.12, 10.0, v, tine_count=2))))
        np.testing.assert_allclose(batched(vs), eager, rtol=1e-13, equal_nan=True)
        # Array-valued fields broadcast too.
        np.testing.assert_allclose(
            f(bl.TineRotor(0.12, 10.0, vs, tine_count=2)), eager, rtol=1e-13, equal_nan=True
        )


@jax.jit
def _loop_summary(R, lam):
    rot = bl.TineRotor(R, 10.0, lam * 10.0 * R)
    return (
        bl.loop_length_m(rot),
        bl.loop_depth_m(rot),
        bl.theta_max_rad(rot),
        bl.self_intersection_rad(rot),
        bl.self_intersection_half_angle_rad(rot),
    )


@HYP
@given(R=st.floats(0.01, 0.5), lam=st.floats(0.0, 0.999), dlam=st.floats(1e-3, 0.5))
def test_loop_invariants(R, lam, dlam):
    length, depth, theta_max, theta_j, phi = (float(a) for a in _loop_summary(R, lam))
    assert 0.0 <= length <= 2 * R * (1 + 1e-12)
    assert 0.0 < depth <= 2 * R * (1 + 1e-12)
    assert np.pi / 2 <= theta_max <= np.pi
    # The crossing comes before the first vertical tangent: arccos(lambda) < phi*.
    assert theta_j < theta_max
    assert abs(np.sin(phi) - lam * phi) < 1e-13
    # A larger speed ratio gives a shorter, shallower loop (d L / d lambda = -2 R arccos lambda).
    length2, depth2, *_ = (float(a) for a in _loop_summary(R, min(lam + dlam, 1.2)))
    assert length2 <= length + 1e-15
    assert depth2 <= depth + 1e-15


# --- Stem clearance -------------------------------------------------------------------------------

ROTOR = bl.TineRotor(
    0.12, 9.0, 0.45, axis_lateral_m=0.01, phase_rad=0.2, tine_width_m=0.01, tine_count=2
)  # lambda = 0.417
STEMS = np.array([[0.13, 0.0], [0.05, 0.02], [0.3, -0.09], [0.2, 0.2], [-0.1, 0.135], [0.0, 0.01]])
# ...and one stem centred on tine 1's path at t = 0.31 s, which is hit (clearance -r - w/2).
_X, _Y = np_tips(0.12, 9.0, 0.45, 0.01, 0.2, 2, np.array([0.31]))
STEMS = np.concatenate([STEMS, [[_X[0, 1], _Y[0, 1]]]])


def brute_min_distance(rot, c, n=1_000_001, span=0.8):
    """Minimum tip distance to c over axis x in c_x +- span, dense time sampling, numpy."""
    rot = numpy_fields(rot)
    t = np.linspace(
        (c[0] - span) / rot.forward_speed_m_per_s, (c[0] + span) / rot.forward_speed_m_per_s, n
    )
    x, y = np_tips(
        rot.radius_m,
        rot.spin_rad_per_s,
        rot.forward_speed_m_per_s,
        rot.axis_lateral_m,
        rot.phase_rad,
        rot.tine_count,
        t,
    )
    return np.sqrt(np.min((x - c[0]) ** 2 + (y - c[1]) ** 2))


_clearance = jax.jit(bl.stem_clearance_m)


def test_stem_clearance_vs_brute_force():
    r = 0.006
    ours = np.asarray(_clearance(ROTOR, STEMS, r))
    assert ours.shape == (len(STEMS),)
    for c, val in zip(STEMS, ours, strict=True):
        brute = brute_min_distance(ROTOR, c) - r - 0.005
        # Sampling only overestimates the minimum. dt = 3.6e-6 s, tip speed <= 1.53 m/s, so the
        # path step is 5.4e-6 m and the overestimate <= step^2 / (8 d) + (d'' rounding) < 1e-9 m
        # for stems > 1 mm from the path; on the path it is <= step / 2.
        assert val <= brute + 1e-12
        on_path = brute + r + 0.005 < 1e-3
        assert brute - val < (3e-6 if on_path else 1e-9)
    assert (ours < 0).any() and (ours > 0).any()  # both hit and clear stems are covered


def test_stem_clearance_vmap_jit_eager_and_shapes():
    many = np.stack(np.meshgrid(np.linspace(-0.2, 0.4, 9), np.linspace(-0.15, 0.15, 5)), -1)
    radii = np.linspace(0.002, 0.01, 5)[:, None]  # broadcasts against (5, 9)
    batched = np.asarray(_clearance(ROTOR, many, radii))
    assert batched.shape == (5, 9)
    eager = np.array(
        [
            [float(bl.stem_clearance_m(ROTOR, c, radii[i, 0])) for c in row]
            for i, row in enumerate(many[:3])
        ]
    )
    np.testing.assert_allclose(batched[:3], eager, atol=1e-15)
    vm = jax.vmap(lambda c: bl.stem_clearance_m(ROTOR, c, 0.004))(many.reshape(-1, 2))
    np.testing.assert_allclose(vm, _clearance(ROTOR, many.reshape(-1, 2), 0.004), atol=1e-15)


def _clearance_of_params(p, stem, r):
    R, spin, v, lat, phase, w = p
    rot = bl.TineRotor(R, spin, v, lat, phase, w, tine_count=2)
    return bl.stem_clearance_m(rot, stem, r)


@pytest.mark.parametrize("stem", [[0.13, 0.0], [0.3, -0.09], [0.2, 0.2]])
def test_stem_clearance_gradient_vs_central_differences(stem):
    p = np.array([0.12, 9.0, 0.45, 0.01, 0.2, 0.01])
    f = jax.jit(_clearance_of_params)
    g = jax.grad(f)(p, jnp.asarray(stem), 0.006)
    # The value is exact to ~1e-16, so FD with h = 1e-6 is good to ~1e-9 absolute.
    fd = central_diff(lambda q: f(q, jnp.asarray(stem), 0.006), p)
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8)
    gs = jax.grad(lambda c: f(p, c, 0.006))(jnp.asarray(stem))
    fds = central_diff(lambda c: f(p, jnp.asarray(c), 0.006), stem)
    np.testing.assert_allclose(gs, fds, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(jax.grad(lambda r: f(p, jnp.asarray(stem), r))(0.006), -1.0)


_clear_n1 = jax.jit(lambda v, spin, c, r: bl.stem_clearance_m(bl.TineRotor(0.1, spin, v), c, r))
_clear_n3 = jax.jit(
    lambda v, spin, c, r: bl.stem_clearance_m(bl.TineRotor(0.1, spin, v, tine_count=3), c, r)
)


@HYP
@given(
    v=st.floats(0.1, 1.0),
    spin=st.floats(3.0, 30.0),
    cx=st.floats(-0.3, 0.3),
    cy=st.floats(-0.2, 0.2),
    r=st.floats(0.0, 0.02),
    dr=st.floats(1e-4, 0.02),
)
def test_stem_clearance_invariants(v, spin, cx, cy, r, dr):
    c = jnp.array([cx, cy])
    one = float(_clear_n1(v, spin, c, r))
    # A thicker stem has exactly dr less clearance (the path distance does not depend on r).
    np.testing.assert_allclose(float(_clear_n1(v, spin, c, r + dr)), one - dr, atol=1e-12)
    # Tine 0 of the 3-tine rotor is the single tine: more tines never increase the clearance.
    assert float(_clear_n3(v, spin, c, r)) <= one + 1e-12
    # No tip comes closer than |c_y| - R to the row, nor farther than |c_y| + R (axis abeam).
    assert abs(cy) - 0.1 - r - 1e-12 <= one <= abs(cy) + 0.1 - r + 1e-12


def test_stem_clearance_zero_speed_is_the_circle():
    rot = bl.TineRotor(0.1, 5.0, 0.0, tine_count=3)
    c = jnp.array([[0.03, 0.04], [0.3, 0.0]])
    np.testing.assert_allclose(bl.stem_clearance_m(rot, c, 0.0), [0.05, 0.2], atol=1e-12)


# --- Swept band -----------------------------------------------------------------------------------

BAND_ROTOR = bl.TineRotor(
    0.12, 11.3, 0.45, axis_lateral_m=0.0, phase_rad=0.4, tine_width_m=0.02, tine_count=3
)
BAND = dict(plant_x0_m=0.0, plant_x1_m=0.25, band_half_width_m=0.05, protect_radius_m=0.03)
GRID = (32, 16)


@functools.partial(jax.jit, static_argnames=("grid", "samples"))
def _band(rotor, x0, x1, b, rp, sharpness, grid=GRID, samples=512):
    return bl.swept_band_fraction(
        rotor, x0, x1, b, rp, sharpness_m=sharpness, grid=grid, samples=samples
    )


def hard_fraction(rot, x0, x1, b, rp, nx, ny, samples_per_tine=40_000):
    """Hard swept fraction on the cell-centred (nx, ny) band grid by rasterising a dense path.

    Every grid node within w/2 of a dense path sample is marked; with a path step ds <= 5e-5 m the
    marked set differs from the exact one only for nodes within ds^2 / (4 w) ~ 3e-8 m of the strip
    boundary.
    """
    rot = numpy_fields(rot)
    w, R, v = rot.tine_width_m, rot.radius_m, rot.forward_speed_m_per_s
    t = np.linspace((x0 - R - w) / v, (x1 + R + w) / v, samples_per_tine)
    x, y = np_tips(R, rot.spin_rad_per_s, v, rot.axis_lateral_m, rot.phase_rad, rot.tine_count, t)
    x, y = x.ravel(), y.ravel()
    hx, hy = (x1 - x0) / nx, 2 * b / ny
    gx, gy = x0 + (np.arange(nx) + 0.5) * hx, -b + (np.arange(ny) + 0.5) * hy
    swept = np.zeros((nx, ny), bool)
    ix0, iy0 = np.round((x - gx[0]) / hx).astype(int), np.round((y - gy[0]) / hy).astype(int)
    reach_x, reach_y = int(np.ceil(w / 2 / hx)) + 1, int(np.ceil(w / 2 / hy)) + 1
    for di in range(-reach_x, reach_x + 1):
        for dj in range(-reach_y, reach_y + 1):
            i, j = ix0 + di, iy0 + dj
            ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
            i, j = i[ok], j[ok]
            near = (gx[i] - x[ok]) ** 2 + (gy[j] - y[ok]) ** 2 <= (w / 2) ** 2
            swept[i[near], j[near]] = True
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    in_band = (np.hypot(X - x0, Y) > rp) & (np.hypot(X - x1, Y) > rp)
    return swept[in_band].mean()


def test_swept_band_tends_to_hard_count_as_sharpness_vanishes():
    args = (BAND_ROTOR, *BAND.values())
    hard_same = hard_fraction(*args, *GRID)
    smooth = [float(_band(*args, s)) for s in (3e-3, 1e-3, 1e-4, 1e-9)]
    errs = np.abs(np.array(smooth) - hard_same)
    # Same grid, sharpness 1e-9 m: d is exact, so only nodes within ~1e-8 m of a strip boundary
    # (rasterisation error of the reference) may differ; allow one node of the ~450 in the band.
    assert errs[-1] <= 1.0 / 450
    assert np.all(np.diff(errs) <= 1e-12)  # monotone approach to the hard count
    # Against the area fraction (a 10x finer grid): a cell-centred count errs by at most about
    # (nodes whose cell a boundary crosses) / (nodes in band), ~20% on this 32x16 grid, but the
    # midpoint rule's errors largely cancel; 2e-2 bounds it with margin.
    hard_area = hard_fraction(*args, 320, 160)
    assert abs(smooth[-1] - hard_area) < 2e-2


def test_swept_band_limits_jit_vmap():
    args = (*BAND.values(), 1e-3)
    f = float(_band(BAND_ROTOR, *args))
    assert 0.0 < f < 1.0
    np.testing.assert_allclose(
        bl.swept_band_fraction(BAND_ROTOR, *BAND.values(), grid=GRID, samples=512), f, rtol=1e-13
    )
    thin = eqx.tree_at(lambda r: r.tine_width_m, BAND_ROTOR, 0.0)
    # A zero-width tine sweeps nothing (at sharpness s only nodes within ~s of a path count).
    assert float(_band(thin, *BAND.values(), 1e-7)) < 1e-3
    wide = eqx.tree_at(lambda r: r.tine_width_m, BAND_ROTOR, 0.5)
    assert float(_band(wide, *args)) > 1 - 1e-6  # a 0.5 m wide tine sweeps all
    vs = jnp.array([0.3, 0.45, 0.6])
    batched = jax.vmap(
        lambda v: _band(eqx.tree_at(lambda r: r.forward_speed_m_per_s, BAND_ROTOR, v), *args)
    )(vs)
    eager = [
        float(_band(eqx.tree_at(lambda r: r.forward_speed_m_per_s, BAND_ROTOR, v), *args))
        for v in vs
    ]
    np.testing.assert_allclose(batched, eager, rtol=1e-12)


def test_swept_band_gradient_vs_central_differences():
    def f(p):
        R, spin, v, phase, w, x1 = p
        rot = bl.TineRotor(R, spin, v, 0.0, phase, w, tine_count=3)
        return _band(rot, 0.0, x1, 0.05, 0.03, 3e-3)

    p = np.array([0.12, 11.3, 0.45, 0.4, 0.02, 0.25])
    g = jax.grad(f)(p)
    # d is the exact distance to the paths: smooth except on medial lines (nodes equidistant from
    # two path parts), which h = 1e-6 straddles only by chance; the value is exact to ~1e-15.
    np.testing.assert_allclose(g, central_diff(f, p), rtol=1e-6, atol=1e-8)


# --- C-type disc ----------------------------------------------------------------------------------

LI = dict(radius_m=0.15, cutout_rad=np.pi / 2, forward_speed_m_per_s=0.4167, axis_lateral_m=0.1)
LI_SPIN = 0.4167 / 0.1  # omega d = v: the disc rolls over the stem's row without slip


def li_disc(phase=np.pi, **kw):
    return bl.CutoutDisc(**{**LI, "spin_rad_per_s": LI_SPIN, "phase_rad": phase, **kw})


def np_disc_sd(R, beta, rho, ang):
    """Signed distance to disc-minus-sector in polar tool coordinates, law-of-cosines form."""

    def edge(cos_sep):  # distance to the segment [0, R] at angular separation sep
        u = np.clip(rho * cos_sep, 0.0, R)
        return np.sqrt(np.maximum(rho**2 + u**2 - 2 * rho * u * cos_sep, 0.0))

    e = np.minimum(edge(np.cos(ang - beta / 2)), edge(np.cos(ang + beta / 2)))
    in_cut = np.abs(ang) < beta / 2
    inside = (~in_cut) & (rho < R)
    sd_outside = np.where(in_cut, e, np.minimum(e, np.abs(rho - R)))
    return np.where(inside, -np.minimum(e, R - rho), sd_outside)


def test_disc_signed_distance_vs_reference_and_hand_values():
    disc = li_disc()
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.25, 0.25, (2000, 2))
    rho, ang = np.hypot(pts[:, 0], pts[:, 1]), np.arctan2(pts[:, 0], pts[:, 1])
    ref = np_disc_sd(0.15, np.pi / 2, rho, ang)
    np.testing.assert_allclose(bl.disc_signed_distance_m(disc, pts), ref, atol=1e-14)
    hand = np.array([[0.0, 0.1], [0.0, -0.1], [0.0, 0.2], [0.0, -0.2], [0.0, 0.0]])
    # On the bisector at rho: rho sin(beta / 2) while the foot rho cos(beta / 2) is on the edge;
    # opposite the cut-out, inside: R - rho; outside the rim on the solid side: rho - R.
    expect = [0.1 * np.sin(np.pi / 4), -0.05, 0.2 * np.sin(np.pi / 4), 0.05, 0.0]
    np.testing.assert_allclose(bl.disc_signed_distance_m(disc, hand), expect, atol=1e-15)


def brute_disc_clearance(disc, r, n=1_000_001):
    disc = numpy_fields(disc)
    R, beta, v, d = disc.radius_m, disc.cutout_rad, disc.forward_speed_m_per_s, disc.axis_lateral_m
    T = 2 * (R + abs(d)) / v  # wider than any window in which the stem can meet the solid
    t = np.linspace(-T, T, n)
    qx, qy = -v * t, -d * np.ones_like(t)  # the stem relative to the axis
    psi = disc.phase_rad + disc.spin_rad_per_s * t
    ang = np.angle(np.exp(1j * (np.arctan2(qx, qy) - psi)))  # wrapped to (-pi, pi]
    return np.min(np_disc_sd(R, beta, np.hypot(qx, qy), ang)) - r


_disc_clear = jax.jit(bl.disc_stem_clearance_m)


@pytest.mark.parametrize("phase", [np.pi, 0.0, 2.5, 3.5])
def test_disc_clearance_vs_brute_force(phase):
    disc = li_disc(phase)
    ours, brute = float(_disc_clear(disc, 0.008)), brute_disc_clearance(disc, 0.008)
    # dt = 1.2e-6 s, stem speed in the tool frame <= v + omega * 2 (R + d) = 2.5 m/s, signed
    # distance 1-Lipschitz: the sampled minimum overestimates by <= 1.5e-6 m (by ~1e-12 at a
    # smooth interior minimum, where the error is quadratic).
    assert ours <= brute + 1e-12
    assert brute - ours < 1.5e-6


def test_disc_li_example_clear_and_blocked():
    # Cut-out bisector towards the stem when abeam (phase = pi: the stem is on the -y side): clear.
    # The closest solid point is the trailing rim corner just after the stem leaves the disc.
    assert float(_disc_clear(li_disc(np.pi), 0.008)) > 0.04
    # Solid half towards the stem: the stem is cut, penetration up to the axis distance.
    assert float(_disc_clear(li_disc(0.0), 0.008)) < -0.04
    best = float(bl.disc_best_phase_rad(li_disc(0.0), 0.008, phases=72, samples=512))
    np.testing.assert_allclose(best, np.pi, atol=TAU / 72 / 2)


def test_disc_clearance_gradient_jit_vmap():
    def f(p, r=0.008):
        R, beta, spin, v, d, phase = p
        return _disc_clear(bl.CutoutDisc(R, beta, spin, v, d, phase), r)

    # Not at phase = pi: there the two symmetric closest approaches (entry and exit) tie and the
    # clearance has a kink in the phase. 3.3 is a smooth minimum (clear stem); 2.5 cuts the stem
    # and its deepest point is a kink (the medial line between the +edge and the rim).
    for phase in (3.3, 2.5):
        p = np.array([0.15, np.pi / 2, LI_SPIN, 0.4167, 0.1, phase])
        # Value exact to ~1e-15 (golden section); FD with h = 1e-6 good to ~1e-9.
        np.testing.assert_allclose(jax.grad(f)(p), central_diff(f, p), rtol=1e-6, atol=1e-8)
    radii = jnp.array([[0.0, 0.004], [0.008, 0.012]])
    batched = _disc_clear(li_disc(2.5), radii)
    assert batched.shape == (2, 2)
    eager = [float(bl.disc_stem_clearance_m(li_disc(2.5), r)) for r in radii.ravel()]
    np.testing.assert_allclose(batched.ravel(), eager, atol=1e-15)
    vm = jax.vmap(lambda ph: _disc_clear(li_disc(ph), 0.008))(jnp.array([np.pi, 2.5]))
    np.testing.assert_allclose(vm, [float(_disc_clear(li_disc(ph), 0.008)) for ph in (np.pi, 2.5)])


# --- Validation -----------------------------------------------------------------------------------


def test_check_rotor_and_disc_messages():
    good = bl.TineRotor(0.12, 5.0, 0.45, tine_count=3)
    assert bl.check_rotor(good) is good
    assert bl.check_disc(li_disc()) is not None
    bad_rotors = [
        (bl.TineRotor(-0.1, 5.0, 0.45), "TineRotor.radius_m must be > 0, got -0.1 m"),
        (bl.TineRotor(0.1, 0.0, 0.45), "TineRotor.spin_rad_per_s must be > 0, got 0.0 rad/s"),
        (
            bl.TineRotor(0.1, 5.0, -1.0),
            "TineRotor.forward_speed_m_per_s must be >= 0, got -1.0 m/s",
        ),
        (bl.TineRotor(0.1, 5.0, np.nan), "TineRotor.forward_speed_m_per_s must be finite, got nan"),
        (bl.TineRotor(0.1, 5.0, 0.4, tine_width_m=-0.01), "TineRotor.tine_width_m must be >= 0"),
        (bl.TineRotor(0.1, 5.0, 0.4, tine_count=0), "TineRotor.tine_count must be an integer >= 1"),
        (bl.TineRotor(0.1, 5.0, 0.4, phase_rad=np.inf), "TineRotor.phase_rad must be finite"),
    ]
    for rot, msg in bad_rotors:
        with pytest.raises(ValueError, match=re.escape(msg)):
            bl.check_rotor(rot)
    bad_discs = [
        (li_disc(cutout_rad=7.0), "CutoutDisc.cutout_rad must be in (0, 2 pi), got 7.0 rad"),
        (li_disc(cutout_rad=0.0), "CutoutDisc.cutout_rad must be in (0, 2 pi), got 0.0 rad"),
        (
            li_disc(axis_lateral_m=0.2),
            "CutoutDisc.axis_lateral_m must be |axis_lateral_m| < radius_m = 0.15 m, got 0.2 m",
        ),
        (li_disc(radius_m=0.0), "CutoutDisc.radius_m must be > 0, got 0.0 m"),
    ]
    for disc, msg in bad_discs:
        with pytest.raises(ValueError, match=re.escape(msg)):
            bl.check_disc(disc)


# --- Smooth sampled forms (design by gradient) ----------------------------------------------------

ZHANG_ROTOR = bl.TineRotor(0.10, 2 * np.pi * 0.45 / 0.75, 0.45, 0.0, 1.05, 0.01, tine_count=3)


def test_smooth_stem_clearance_is_conservative_and_close_to_the_exact_one():
    stems = np.array([[0.25, 0.0], [0.20, 0.03], [0.31, -0.02], [0.25, 0.05]])
    exact = np.asarray(bl.stem_clearance_m(ZHANG_ROTOR, stems, 0.018))
    smooth = np.asarray(bl.stem_clearance_smooth_m(ZHANG_ROTOR, stems, 0.018, samples=2048))
    # log-sum-exp <= min, plus the sampled minimum's error (arc 1 mm per sample: < 0.01 mm).
    assert np.all(smooth <= exact + 1e-5)
    # ... and it errs by a few softness (0.5 mm) times ln(samples near the closest approach).
    assert np.all(exact - smooth < 3e-3)
    sharper = np.asarray(
        bl.stem_clearance_smooth_m(ZHANG_ROTOR, stems, 0.018, softness_m=5e-5, samples=8192)
    )
    assert np.all(np.abs(sharper - exact) < 5e-4)  # tends to the exact value


def test_smooth_stem_clearance_gradient_is_smooth_where_the_exact_one_kinks():
    def f(p, fn):
        R, phase = p
        rot = eqx.tree_at(lambda r: (r.radius_m, r.phase_rad), ZHANG_ROTOR, (R, phase))
        return fn(rot, jnp.array([0.25, 0.0]), 0.018)

    smooth = functools.partial(f, fn=lambda r, s, rad: bl.stem_clearance_smooth_m(r, s, rad))
    for phase in (0.9, 1.0472, 1.2):  # 1.0472 = 60 deg: the stem centred between two crossings
        p = np.array([0.10, phase])
        np.testing.assert_allclose(
            jax.grad(smooth)(p), central_diff(smooth, p), rtol=1e-5, atol=1e-8
        )


def smooth_band_of(p, args):
    """Return the smooth swept band of ZHANG_ROTOR with (radius, phase, forward speed) = p."""
    R, phase, v = p
    rot = eqx.tree_at(
        lambda r: (r.radius_m, r.phase_rad, r.forward_speed_m_per_s), ZHANG_ROTOR, (R, phase, v)
    )
    return bl.swept_band_fraction_smooth(rot, *args)


def test_smooth_swept_band_tends_to_the_exact_form_and_has_fd_gradients():
    args = (0.0, 0.25, 0.12, 0.018)
    exact = float(bl.swept_band_fraction(ZHANG_ROTOR, *args, sharpness_m=1e-4, grid=(32, 16)))
    smooth = float(bl.swept_band_fraction_smooth(ZHANG_ROTOR, *args, sharpness_m=1e-4,
                                                 softness_m=1e-5, samples=4096))  # fmt: skip
    # Same grid (~490 nodes in the band); the sampled minimum is exact to < 1e-5 m here, so only
    # nodes within ~1e-4 m of a strip edge may differ: two at most.
    assert abs(smooth - exact) <= 2.0 / 490
    soft = float(bl.swept_band_fraction_smooth(ZHANG_ROTOR, *args))
    # Design defaults (2 mm edges, 0.5 mm softness): strips about 1 mm wider each side than 10 mm.
    assert exact < soft < 1.35 * exact

    f = functools.partial(smooth_band_of, args=args)
    p = np.array([0.10, 1.0472, 0.45])
    np.testing.assert_allclose(jax.grad(f)(p), central_diff(f, p), rtol=1e-5, atol=1e-8)


# --- Array fields and the compiled cores ----------------------------------------------------------


def test_fields_are_float_arrays_and_drive_fields_are_optional():
    rot = bl.TineRotor(0.1, 5, 0.4, tine_count=3)
    assert all(isinstance(x, jax.Array) and x.dtype == jnp.float64 for x in jax.tree.leaves(rot))
    assert rot.drive is None and rot.control_width_m is None and rot.units == 1
    disc = bl.CutoutDisc(0.15, 1.0, 4.0, 0.3, 0.1, drive=bl.ToolDrive(power_w=250), units=4)
    assert disc.drive.power_w.dtype == jnp.float64 and disc.units == 4
    # The drive fields do not change the kinematics.
    plain = bl.CutoutDisc(0.15, 1.0, 4.0, 0.3, 0.1)
    assert float(bl.disc_stem_clearance_m(disc, 0.01)) == float(
        bl.disc_stem_clearance_m(plain, 0.01)
    )


def _compiles(caplog, name):
    return sum(f"Compiling jit({name})" in r.getMessage() for r in caplog.records)


def test_eager_calls_with_new_values_compile_each_core_once(caplog):
    # Odd sample counts: shapes no other test compiles, so the first call here compiles.
    caplog.set_level(logging.WARNING, logger="jax")
    stem = np.array([[0.1, 0.02]])
    with jax.log_compiles():
        for v in (0.3, 0.4, 0.5):
            rot = bl.TineRotor(0.1, 5.0, v, tine_width_m=0.01, tine_count=3)
            bl.stem_clearance_m(rot, stem, 0.005, samples=37)
            bl.swept_band_fraction(rot, 0.0, 0.2 + v, 0.05, 0.02, grid=(4, 3), samples=37)
            bl.disc_stem_clearance_m(bl.CutoutDisc(0.15, 1.0, 4.0, v, 0.1), 0.01, samples=37)
    assert _compiles(caplog, "_min_distances") == 1
    assert _compiles(caplog, "_swept_band") == 1
    assert _compiles(caplog, "disc_pass_clearances") == 1


def test_drive_field_messages():
    cases = [
        (bl.TineRotor(0.1, 5.0, 0.4, units=0), "TineRotor.units must be an integer >= 1, got 0"),
        (
            bl.TineRotor(0.1, 5.0, 0.4, drive=bl.ToolDrive(spin_min_rad_per_s=-1.0)),
            "TineRotor.drive.spin_min_rad_per_s must be > 0, got -1.0 rad/s",
        ),
        (
            bl.TineRotor(
                0.1, 5.0, 0.4, drive=bl.ToolDrive(spin_min_rad_per_s=9.0, spin_max_rad_per_s=5.0)
            ),
            "TineRotor.drive.spin_max_rad_per_s must be >= spin_min_rad_per_s = 9.0 rad/s, "
            "got 5.0 rad/s",
        ),
        (
            li_disc(working_depth_m=-0.01),
            "CutoutDisc.working_depth_m must be >= 0, got -0.01 m",
        ),
        (
            li_disc(drive=bl.ToolDrive(voltage_v=0.0)),
            "CutoutDisc.drive.voltage_v must be > 0, got 0.0 V",
        ),
    ]
    for tool, msg in cases:
        check = bl.check_rotor if isinstance(tool, bl.TineRotor) else bl.check_disc
        with pytest.raises(ValueError, match=re.escape(msg)):
            check(tool)
    drive = bl.ToolDrive(spin_min_rad_per_s=2.0, spin_max_rad_per_s=20.0)
    bl.check_rotor(
        bl.TineRotor(0.1, 5.0, 0.4, working_depth_m=0.0, units=2, control_width_m=0.2, drive=drive)
    )
    full = bl.ToolDrive(
        spin_min_rad_per_s=2.0, spin_max_rad_per_s=20.0, power_w=250.0, voltage_v=24
    )
    bl.check_disc(li_disc(control_width_m=0.2, drive=full))


# --- Forward speed zero: the smooth forms sample one revolution -----------------------------------


def test_smooth_stem_clearance_at_zero_speed_is_the_circle_with_finite_gradients():
    # At v = 0 the tips go round the circle of radius R about the axis: the exact clearance is
    # | |c - axis| - R | - r - w/2, here [0.05, 0.2] - 0.005 (as the exact form's v = 0 test).
    rot = bl.TineRotor(0.1, 5.0, 0.0, tine_width_m=0.01, tine_count=3)
    c = jnp.array([[0.03, 0.04], [0.3, 0.0]])
    exact = np.array([0.05, 0.2]) - 0.005
    np.testing.assert_allclose(bl.stem_clearance_m(rot, c, 0.0), exact, atol=1e-12)
    smooth = np.asarray(bl.stem_clearance_smooth_m(rot, c, 0.0, samples=2048))
    assert np.all(smooth <= exact + 1e-5) and np.all(exact - smooth < 3e-3)
    sharper = bl.stem_clearance_smooth_m(rot, c, 0.0, softness_m=5e-5, samples=8192)
    assert np.all(np.abs(np.asarray(sharper) - exact) < 5e-4)

    def f(p):
        R, v, phase = p
        moved = eqx.tree_at(
            lambda r: (r.radius_m, r.forward_speed_m_per_s, r.phase_rad), rot, (R, v, phase)
        )
        return bl.stem_clearance_smooth_m(moved, c, 0.0)

    p = jnp.array([0.1, 0.0, 0.0])
    jac = np.asarray(jax.jacrev(f)(p))
    assert np.all(np.isfinite(jac))
    # d clearance / dR: +1 for the stem inside the circle, -1 outside (weighted samples: ~1).
    np.testing.assert_allclose(jac[:, 0], [1.0, -1.0], atol=1e-2)


def test_smooth_swept_band_at_zero_speed_matches_the_exact_form():
    rot = eqx.tree_at(lambda r: r.forward_speed_m_per_s, ZHANG_ROTOR, 0.0)
    args = (0.0, 0.25, 0.12, 0.018)
    exact = float(bl.swept_band_fraction(rot, *args, sharpness_m=1e-4, grid=(32, 16)))
    smooth = float(bl.swept_band_fraction_smooth(rot, *args, sharpness_m=1e-4,
                                                 softness_m=1e-5, samples=4096))  # fmt: skip
    assert 0.0 < exact < 1.0
    assert abs(smooth - exact) <= 2.0 / 490  # as at v > 0: two grid nodes at most

    f = functools.partial(smooth_band_of, args=args)
    p = np.array([0.10, 1.0472, 0.0])
    g = np.asarray(jax.grad(f)(p))
    assert np.all(np.isfinite(g)) and np.isfinite(float(f(p)))
    # In R and phase (v stays 0) the gradient is the central difference's.
    fd = central_diff(lambda q: f(np.array([q[0], q[1], 0.0])), p[:2])
    np.testing.assert_allclose(g[:2], fd, rtol=1e-5, atol=1e-8)
