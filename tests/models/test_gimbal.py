"""Tests for wdopt.models.gimbal: Xiong et al. 2017 sec. 2.4.1 and independent numpy checks."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fdcheck import assert_grad_matches_fd
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from paper_gimbal import xiong2017_gimbal

from wdopt.models.gimbal import (
    angles_from_ground,
    check_gimbal,
    coverage_grid,
    ground_cell_m,
    ground_from_angles,
    ground_resolution_m,
    ground_resolution_smooth_m,
    is_reachable,
    mean_pointing_error_m,
    pointing_error_m,
    quantize_angles,
    resolution_map,
    worst_ground_resolution_m,
)

MODELS = ("exact", "separable")
STEP = math.radians(0.088)
# An off-centre gimbal so that the x_m, y_m offsets are exercised everywhere.
G = xiong2017_gimbal(height_m=0.41, x_m=0.03, y_m=-0.02, reach_x_min_m=-0.2, reach_x_max_m=0.25)
POINTS = np.array([[0.11, 0.07], [-0.13, 0.19], [0.02, -0.16], [0.21, -0.05], [-0.07, -0.12]])
MM = 1e-3


# --- independent references ----------------------------------------------------------------------


def np_ray_hit(h, x_m, y_m, alpha, theta):
    """Intersect the beam R_x(alpha) R_y(-theta) (0, 0, -1) from (x_m, y_m, h) with z = 0."""
    ca, sa, ct, st_ = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    ry_minus = np.array([[ct, 0.0, -st_], [0.0, 1.0, 0.0], [st_, 0.0, ct]])
    d = rx @ ry_minus @ np.array([0.0, 0.0, -1.0])
    t = -h / d[2]
    return np.array([x_m + t * d[0], y_m + t * d[1]])


def np_forward(model, h, alpha, theta):
    """Ground offset from the gimbal (numpy), for brute-force checks."""
    if model == "exact":
        return h * np.tan(theta) / np.cos(alpha), h * np.tan(alpha)
    return h * np.tan(theta), h * np.tan(alpha)


# --- kinematics -----------------------------------------------------------------------------------


def test_exact_forward_matches_ray_plane_intersection():
    angles = np.array([[0.3, -0.2], [-0.45, 0.5], [0.1, 0.05], [0.0, -0.6]])
    got = np.asarray(ground_from_angles(G, angles, model="exact"))
    for a, p in zip(angles, got, strict=True):
        np.testing.assert_allclose(p, np_ray_hit(0.41, 0.03, -0.02, *a), rtol=0, atol=1e-14)


def test_exact_inverse_points_the_ray_at_the_target():
    angles = np.asarray(angles_from_ground(G, POINTS, model="exact"))
    for a, p in zip(angles, POINTS, strict=True):
        np.testing.assert_allclose(np_ray_hit(0.41, 0.03, -0.02, *a), p, rtol=0, atol=1e-14)


def test_signs_positive_theta_forward_positive_alpha_left():
    g = xiong2017_gimbal()
    fwd, left = np.asarray(ground_from_angles(g, [[0.0, 0.1], [0.1, 0.0]]))
    assert fwd[0] > 0 and fwd[1] == 0
    assert left[1] > 0 and left[0] == 0


def test_separable_is_eqn1_tangent_law():
    angles = np.array([[0.3, -0.2], [-0.45, 0.5]])
    got = np.asarray(ground_from_angles(G, angles, model="separable"))
    want = np.stack([0.03 + 0.41 * np.tan(angles[:, 1]), -0.02 + 0.41 * np.tan(angles[:, 0])], -1)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    back = np.asarray(angles_from_ground(G, got, model="separable"))
    np.testing.assert_allclose(back, angles, rtol=0, atol=1e-15)


def test_unknown_model_and_mode_raise():
    with pytest.raises(ValueError, match="model must be one of"):
        angles_from_ground(G, POINTS, model="paraxial")
    with pytest.raises(ValueError, match="mode must be one of"):
        quantize_angles(G, POINTS, mode="ceil")


_round_trip = {
    m: jax.jit(
        lambda g, p, a, m=m: (
            ground_from_angles(g, angles_from_ground(g, p, model=m), model=m),
            angles_from_ground(g, ground_from_angles(g, a, model=m), model=m),
        )
    )
    for m in MODELS
}


@settings(max_examples=40, deadline=None)
@given(
    h=st.floats(0.05, 1.5),
    centre=arrays(np.float64, (2,), elements=st.floats(-0.5, 0.5)),
    offsets=arrays(np.float64, (8, 2), elements=st.floats(-2.0, 2.0)),
    angles=arrays(np.float64, (8, 2), elements=st.floats(-1.2, 1.2)),
)
def test_round_trips_are_identity(h, centre, offsets, angles):
    g = xiong2017_gimbal(height_m=h, x_m=centre[0], y_m=centre[1])
    points = centre + h * offsets
    for m in MODELS:
        ground, angles_back = _round_trip[m](g, points, angles)
        np.testing.assert_allclose(ground, points, rtol=0, atol=1e-9)
        np.testing.assert_allclose(angles_back, angles, rtol=0, atol=1e-12)


# --- quantisation and ground cells ----------------------------------------------------------------


def test_quantize_matches_numpy():
    a = np.array([[0.0, STEP * 2.5], [-STEP * 0.3, STEP * 7.9], [0.2, -0.31]])
    np.testing.assert_allclose(quantize_angles(G, a), np.floor(a / STEP) * STEP, atol=1e-15)
    np.testing.assert_allclose(
        quantize_angles(G, a, mode="round"), np.round(a / STEP) * STEP, atol=1e-15
    )


def test_separable_cell_matches_eqn1_by_search():
    lower, upper = (np.asarray(b) for b in ground_cell_m(G, POINTS, model="separable"))
    for p, lo, hi in zip(POINTS, lower, upper, strict=True):
        for axis, (rel, centre) in enumerate([(p[0] - 0.03, 0.03), (p[1] + 0.02, -0.02)]):
            # The step k whose ground interval [h tan(k Delta), h tan((k + 1) Delta)) holds rel.
            edges = 0.41 * np.tan(STEP * np.arange(-400, 401))
            k = np.searchsorted(edges, rel, side="right") - 1
            np.testing.assert_allclose([lo[axis], hi[axis]], centre + edges[k : k + 2], atol=1e-15)


@pytest.mark.parametrize("model", MODELS)
def test_cell_matches_dense_brute_force(model):
    lower, upper = (np.asarray(b) for b in ground_cell_m(G, POINTS, model=model))
    angles = np.asarray(angles_from_ground(G, POINTS, model=model))
    s = np.linspace(0.0, 1.0, 41)
    for a, lo, hi, p in zip(angles, lower, upper, POINTS, strict=True):
        k = np.floor(a / STEP)
        aa, tt = np.meshgrid((k[0] + s) * STEP, (k[1] + s) * STEP)
        x, y = np_forward(model, 0.41, aa, tt)
        np.testing.assert_allclose(lo, [x.min() + 0.03, y.min() - 0.02], rtol=0, atol=1e-13)
        np.testing.assert_allclose(hi, [x.max() + 0.03, y.max() - 0.02], rtol=0, atol=1e-13)
        assert np.all(lo <= p) and np.all(p <= hi)


@pytest.mark.parametrize("model", MODELS)
def test_smooth_resolution_is_step_times_jacobian_columns(model):
    angles = angles_from_ground(G, POINTS, model=model)
    jac = jax.vmap(jax.jacfwd(lambda a: ground_from_angles(G, a, model=model)))(angles)
    want = STEP * np.linalg.norm(np.asarray(jac), axis=-2)[:, ::-1]  # columns [alpha, theta]
    got = ground_resolution_smooth_m(G, POINTS, model=model)
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_smooth_and_cell_resolution_agree_to_first_order():
    cell = np.asarray(ground_resolution_m(G, POINTS, model="separable"))
    smooth = np.asarray(ground_resolution_smooth_m(G, POINTS, model="separable"))
    np.testing.assert_allclose(cell, smooth, rtol=3 * STEP)  # cell spans one step, O(Delta) apart
    # Exact model: y extent agrees; the box's x extent adds the waist's x shift (docstring).
    cell = np.asarray(ground_resolution_m(G, POINTS, model="exact"))
    a = np.asarray(angles_from_ground(G, POINTS, model="exact"))
    shift = 0.41 * STEP * np.abs(np.tan(a[:, 1]) * np.sin(a[:, 0])) / np.cos(a[:, 0]) ** 2
    smooth = np.asarray(ground_resolution_smooth_m(G, POINTS, model="exact"))
    np.testing.assert_allclose(cell[:, 0], smooth[:, 0] + shift, rtol=3 * STEP)


# --- Xiong 2017 reproduction ----------------------------------------------------------------------


def test_paper_resolution_range_with_centred_gimbal():
    """Xiong 2017 sec. 2.4.1: h = 320 mm, 200 x 300 mm area -> (0.49, 0.49) to (0.54, 0.60) mm.

    Reproduced by the separable model (the paper's eqn 1) with the rotation centre above the
    centre of its area, x in [-100, 100] mm, y in [-150, 150] mm; the paper rounds to 0.01 mm.
    """
    g = xiong2017_gimbal()
    for smooth in (False, True):
        res, grid = resolution_map(g, nx=21, ny=31, model="separable", smooth=smooth)
        res = np.asarray(res) / MM
        np.testing.assert_allclose(res.min(axis=(0, 1)), [0.49, 0.49], atol=0.005)
        np.testing.assert_allclose(res.max(axis=(0, 1)), [0.54, 0.60], atol=0.005)
        np.testing.assert_allclose(res[15, 10], [0.49, 0.49], atol=0.005)  # centre
        np.testing.assert_allclose(res[-1, -1], [0.54, 0.60], atol=0.005)  # corner
    np.testing.assert_allclose(grid[0, 0], [-0.1, -0.15])
    np.testing.assert_allclose(grid[-1, -1], [0.1, 0.15])
    # The exact model at the corner: 0.586 x 0.604 mm per step, 0.658 x 0.600 mm cell box.
    corner = np.array([0.1, 0.15])
    np.testing.assert_allclose(
        ground_resolution_smooth_m(g, corner) / MM, [0.586, 0.604], atol=0.0005
    )
    np.testing.assert_allclose(ground_resolution_m(g, corner) / MM, [0.658, 0.600], atol=0.0005)
    # A gimbal above a corner of its area does not reproduce the paper's range.
    g_corner = xiong2017_gimbal(reach_x_min_m=0.0, reach_x_max_m=0.2, reach_y_max_m=0.3)
    g_corner = eqx.tree_at(lambda g: g.reach_y_min_m, g_corner, 0.0)
    res, _ = resolution_map(g_corner, nx=21, ny=31, model="separable")
    assert np.all(np.asarray(res).max(axis=(0, 1)) / MM > [0.65, 0.9])


def test_paper_quantisation_pointing_error():
    """Round-to-step pointing error over the 200 x 300 mm area (module docstring of gimbal.py)."""
    g = xiong2017_gimbal()
    grid = coverage_grid(g, nx=401, ny=601)
    for model, mean_mm, max_mm in (("separable", 0.184, 0.387), ("exact", 0.194, 0.426)):
        err = np.asarray(pointing_error_m(g, grid, model=model)) / MM
        np.testing.assert_allclose([err.mean(), err.max()], [mean_mm, max_mm], atol=0.003)
        mean = mean_pointing_error_m(g, nx=401, ny=601, model=model)
        np.testing.assert_allclose(mean / MM, err.mean(), rtol=1e-12)
    # Driving the exact gimbal with the paper's separable inverse: x (1/cos alpha - 1) at worst.
    err = np.asarray(pointing_error_m(g, grid, model="separable", plant_model="exact")) / MM
    assert 10.3 < err.max() < 10.5
    assert 1.7 < err.mean() < 2.0


def test_pointing_error_matches_numpy_and_half_step_bound():
    for model in MODELS:
        got = np.asarray(pointing_error_m(G, POINTS, model=model))
        a = np.asarray(angles_from_ground(G, POINTS, model=model))
        q = np.round(a / STEP) * STEP
        x, y = np_forward(model, 0.41, q[:, 0], q[:, 1])
        want = np.hypot(x + 0.03 - POINTS[:, 0], y - 0.02 - POINTS[:, 1])
        np.testing.assert_allclose(got, want, rtol=1e-10)
        # Round mode: each angle is off by <= Delta / 2, so the error is within half a step cell.
        bound = 0.5 * np.linalg.norm(
            np.asarray(ground_resolution_m(G, POINTS, model=model)), axis=-1
        )
        assert np.all(got <= bound * 1.01)
    # A target on a step lattice point is hit exactly and its gradient stays finite.
    assert float(pointing_error_m(G, jnp.array([0.03, -0.02]))) == 0.0
    assert np.all(np.isfinite(jax.grad(lambda p: pointing_error_m(G, p))(jnp.array([0.03, -0.02]))))


def test_is_reachable_matches_numpy():
    pts = np.array([[0.0, 0.0], [0.25, 0.15], [0.2501, 0.0], [-0.2, -0.15], [0.0, -0.1501]])
    want = (pts[:, 0] >= -0.2) & (pts[:, 0] <= 0.25) & (np.abs(pts[:, 1]) <= 0.15)
    np.testing.assert_array_equal(is_reachable(G, pts), want)


# --- autodiff, jit, vmap --------------------------------------------------------------------------


def _scalar_of_points(fn, model):
    w = jnp.asarray(np.linspace(0.3, 1.7, POINTS.size).reshape(POINTS.shape))
    return lambda p: jnp.sum(w * fn(G, p, model=model))


@pytest.mark.parametrize("model", MODELS)
def test_grads_match_central_differences(model):
    assert_grad_matches_fd(_scalar_of_points(angles_from_ground, model), POINTS)
    assert_grad_matches_fd(_scalar_of_points(ground_resolution_smooth_m, model), POINTS, atol=1e-12)
    angles = np.asarray(angles_from_ground(G, POINTS, model=model))
    assert_grad_matches_fd(_scalar_of_points(ground_from_angles, model), angles)
    # The error is ~0.1 mm, so a 1e-6 m difference step would see its curvature; use 1e-8 m.
    assert_grad_matches_fd(
        lambda p: jnp.sum(pointing_error_m(G, p, model=model)), POINTS, eps=1e-8, atol=1e-7
    )

    def of_height(h, fn, x):
        return jnp.sum(fn(eqx.tree_at(lambda g: g.height_m, G, h), x, model=model))

    for fn, x in ((angles_from_ground, POINTS), (ground_from_angles, angles)):
        assert_grad_matches_fd(lambda h, fn=fn, x=x: of_height(h, fn, x), 0.41)
    assert_grad_matches_fd(lambda h: of_height(h, ground_resolution_smooth_m, POINTS), 0.41)
    assert_grad_matches_fd(lambda h: of_height(h, ground_resolution_m, POINTS), 0.41, atol=1e-12)
    assert_grad_matches_fd(
        lambda h: of_height(h, pointing_error_m, POINTS), 0.41, eps=1e-8, atol=1e-7
    )


_POINT_FUNCTIONS = {
    "angles_from_ground": lambda g, p: angles_from_ground(g, p),
    "ground_from_angles": lambda g, p: ground_from_angles(g, p, model="separable"),
    "quantize_angles": lambda g, p: quantize_angles(g, p, mode="round"),
    "ground_cell_m": lambda g, p: jnp.concatenate(ground_cell_m(g, p), axis=-1),
    "ground_resolution_m": lambda g, p: ground_resolution_m(g, p),
    "ground_resolution_smooth_m": lambda g, p: ground_resolution_smooth_m(g, p),
    "pointing_error_m": lambda g, p: pointing_error_m(g, p),
    "is_reachable": is_reachable,
}


@pytest.mark.parametrize("name", sorted(_POINT_FUNCTIONS))
def test_jit_and_vmap_equal_eager(name):
    fn = _POINT_FUNCTIONS[name]
    eager = np.asarray(fn(G, POINTS))
    np.testing.assert_allclose(jax.jit(fn)(G, POINTS), eager, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(
        jax.jit(jax.vmap(fn, in_axes=(None, 0)))(G, POINTS), eager, rtol=1e-13, atol=1e-15
    )
    heights = np.array([0.3, 0.41, 0.6])
    batched = jax.jit(jax.vmap(lambda h: fn(eqx.tree_at(lambda g: g.height_m, G, h), POINTS)))(
        heights
    )
    for h, b in zip(heights, batched, strict=True):
        eager_h = fn(eqx.tree_at(lambda g, h=h: g.height_m, G, h), POINTS)
        np.testing.assert_allclose(b, eager_h, rtol=1e-13, atol=1e-15)


def test_grid_helpers_jit_equal_eager():
    g = xiong2017_gimbal()
    res, grid = resolution_map(g, nx=5, ny=7)
    res_j, grid_j = jax.jit(lambda g: resolution_map(g, nx=5, ny=7))(g)
    assert res.shape == grid.shape == (7, 5, 2)
    np.testing.assert_allclose(res_j, res, rtol=1e-13)
    np.testing.assert_allclose(grid_j, grid, rtol=1e-13)
    mean = jax.jit(lambda g: mean_pointing_error_m(g, nx=5, ny=7))(g)
    np.testing.assert_allclose(mean, mean_pointing_error_m(g, nx=5, ny=7), rtol=1e-13)


# --- edge validation ------------------------------------------------------------------------------


def test_check_gimbal_accepts_good_and_returns_it():
    g = xiong2017_gimbal()
    assert check_gimbal(g) is g
    assert check_gimbal(xiong2017_gimbal(height_m=np.array([0.3, 0.4]), accel_rad_per_s2=50.0))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"height_m": -0.005}, r"Gimbal.height_m must be > 0 m, got -0.005"),
        ({"height_m": 0.0}, r"Gimbal.height_m must be > 0 m, got 0.0"),
        ({"step_rad": 0.0}, r"Gimbal.step_rad must be > 0 rad, got 0.0"),
        ({"speed_rad_per_s": -1.0}, r"Gimbal.speed_rad_per_s must be > 0 rad/s, got -1.0"),
        ({"accel_rad_per_s2": -math.inf}, r"accel_rad_per_s2 must be > 0 \(inf: no limit\)"),
        ({"x_m": math.nan}, r"Gimbal.x_m must be finite, got nan m"),
        ({"height_m": np.array([0.3, math.inf])}, r"Gimbal.height_m must be finite, got inf m"),
        ({"reach_x_min_m": 0.2}, r"reach_x_min_m must be < reach_x_max_m, got 0.2 m >= 0.1 m"),
        ({"reach_y_max_m": -0.15}, r"reach_y_min_m must be < reach_y_max_m, got -0.15 m >= -0.15"),
    ],
)
def test_check_gimbal_rejects_bad_fields(change, message):
    g = xiong2017_gimbal(**change)
    with pytest.raises(ValueError, match=message):
        check_gimbal(g)


@pytest.mark.parametrize(
    "changes",
    [
        {},  # the paper's: centred, |dx| < h, the corners are the worst
        {"height_m": 0.08, "x_m": 0.02, "y_m": 0.05},  # |dx| > h: along_x peaks at dy = 0
        {"y_m": 0.4},  # the gimbal beside its reach
    ],
)
def test_worst_resolution_is_the_supremum_of_a_dense_map(changes):
    g = xiong2017_gimbal(**changes)
    for model, smooth in (("separable", False), ("separable", True), ("exact", True)):
        worst = np.asarray(worst_ground_resolution_m(g, model=model, smooth=smooth))
        dense, _ = resolution_map(g, nx=201, ny=201, model=model, smooth=smooth)
        dense_max = np.asarray(dense).reshape(-1, 2).max(axis=0)
        assert np.all(worst >= dense_max * (1 - 1e-12)), (changes, model, smooth)
        np.testing.assert_allclose(worst, dense_max, rtol=1e-3)  # the map's spacing
    with pytest.raises(ValueError, match="exact model's eqn 1 cell"):
        worst_ground_resolution_m(g, model="exact", smooth=False)
