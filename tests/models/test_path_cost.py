"""Tests for wdopt.models.path_cost: Xiong et al. 2017 sec. 3.1.2 route angle and time."""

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

from wdopt.models.gimbal import angles_from_ground
from wdopt.models.path_cost import (
    move_angles_rad,
    move_cost_rad,
    move_time_s,
    route_angle_rad,
    route_time_s,
)

MODELS = ("exact", "separable")
G = xiong2017_gimbal(x_m=0.01, y_m=-0.02, accel_rad_per_s2=60.0)
SPEED = math.radians(330.0)
TARGETS = np.array(
    [[0.061, 0.112], [-0.083, -0.041], [0.027, 0.138], [0.094, -0.127], [-0.046, 0.019]]
)
ORDER = np.array([2, 0, 4, 1, 3])
START = np.array([0.05, -0.11])


N = 6
_route_angle = jax.jit(lambda g, t, o, m: route_angle_rad(g, t, o, absent=m))
_route_time = jax.jit(lambda g, t, o, d: route_time_s(g, t, o, dwell_s=d))
_angles = jax.jit(lambda g, t: angles_from_ground(g, t))

# --- independent references: plain Python loops --------------------------------------------------


def py_angles(h, x_m, y_m, point, model):
    dx, dy = point[0] - x_m, point[1] - y_m
    alpha = math.atan2(dy, h)
    theta = math.atan2(dx, math.hypot(h, dy) if model == "exact" else h)
    return alpha, theta


def py_move_time(angle, v, a):
    if math.isinf(a):
        return angle / v
    if angle >= v * v / a:
        return angle / v + v / a
    return 2.0 * math.sqrt(angle / a)


def py_route(g, targets, order, *, model, mask=None, start=None, dwell=0.0):
    """Return (route angle, route time) by walking the visits in order."""
    prev, angle_sum, time_sum = start, 0.0, 0.0
    for i in order:
        if mask is not None and mask[i]:
            continue
        a = py_angles(float(g.height_m), float(g.x_m), float(g.y_m), targets[i], model)
        if prev is not None:
            cost = max(abs(a[0] - prev[0]), abs(a[1] - prev[1]))
            angle_sum += cost
            time_sum += py_move_time(cost, float(g.speed_rad_per_s), float(g.accel_rad_per_s2))
        time_sum += float(np.broadcast_to(dwell, (len(targets),))[i])
        prev = a
    return angle_sum, time_sum


# --- values ---------------------------------------------------------------------------------------


def test_move_angles_and_cost_match_numpy():
    angles = np.array([[0.1, -0.2], [0.3, 0.1], [0.25, -0.4], [0.25, -0.4]])
    moves = np.asarray(move_angles_rad(angles))
    np.testing.assert_allclose(moves, np.abs(np.diff(angles, axis=0)), atol=1e-15)
    np.testing.assert_allclose(move_cost_rad(moves), [0.3, 0.5, 0.0], atol=1e-15)
    # Smooth versions are upper bounds within s (abs) and s log 2 (max).
    s = 1e-3
    smooth = np.asarray(move_angles_rad(angles, smoothing_rad=s))
    assert np.all(smooth >= moves) and np.all(smooth <= moves + s)
    soft = np.asarray(move_cost_rad(moves, smoothing_rad=s))
    assert np.all(soft >= moves.max(-1)) and np.all(soft <= moves.max(-1) + s * math.log(2) + 1e-15)


@pytest.mark.parametrize("accel", [math.inf, 60.0, 5.0])
def test_move_time_matches_piecewise_profile(accel):
    angles = np.array([0.0, 1e-4, 0.01, 0.2, 1.5, 3.0])
    got = np.asarray(move_time_s(angles, SPEED, accel))
    np.testing.assert_allclose(got, [py_move_time(a, SPEED, accel) for a in angles], rtol=1e-14)
    # The branches meet at v^2 / a, value and slope.
    if math.isfinite(accel):
        knee = SPEED**2 / accel
        lo, hi = move_time_s(knee * (1 - 1e-9), SPEED, accel), move_time_s(knee, SPEED, accel)
        np.testing.assert_allclose(lo, hi, rtol=1e-8)
        slopes = [jax.grad(move_time_s)(knee * f, SPEED, accel) for f in (1 - 1e-9, 1 + 1e-9)]
        np.testing.assert_allclose(slopes[0], slopes[1], rtol=1e-6)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("use_start", [False, True])
@pytest.mark.parametrize("use_mask", [False, True])
def test_route_matches_python_loop(model, use_start, use_mask):
    start = START if use_start else None
    mask = np.array([False, True, False, False, True]) if use_mask else None
    dwell = np.array([0.64, 0.5, 0.3, 0.2, 0.9])
    want_angle, want_time = py_route(
        G, TARGETS, ORDER, model=model, mask=mask, start=start, dwell=dwell
    )
    kw = {"model": model, "start_angles": start, "absent": mask}

    @jax.jit
    def both(targets):
        return route_angle_rad(G, targets, ORDER, **kw), route_time_s(
            G, targets, ORDER, dwell_s=dwell, **kw
        )

    got_angle, got_time = both(TARGETS)
    np.testing.assert_allclose(got_angle, want_angle, rtol=1e-13)
    np.testing.assert_allclose(got_time, want_time, rtol=1e-13)


def test_route_time_is_paper_conversion_without_acceleration_limit():
    """Xiong 2017 sec. 3.1.2: time = route angle / 330 deg/s (+ 0.64 s exposure per weed)."""
    g = xiong2017_gimbal()
    angle = _route_angle(g, TARGETS, ORDER, np.zeros(5, dtype=bool))
    time = _route_time(g, TARGETS, ORDER, 0.64)
    np.testing.assert_allclose(time, angle / SPEED + 5 * 0.64, rtol=1e-14)
    # 33 deg of route at 330 deg/s is 0.1 s.
    one_move = np.array([[0.0, 0.0], [0.32 * math.tan(math.radians(33.0)), 0.0]])
    np.testing.assert_allclose(_route_time(g, one_move, np.arange(2), 0.0), 0.1, rtol=1e-12)


def test_padding_with_nan_is_ignored_and_gradients_stay_finite():
    padded = np.concatenate([TARGETS, np.full((3, 2), np.nan)])
    order = np.array([2, 6, 0, 4, 5, 1, 3, 7])
    mask = np.arange(8) >= 5
    want = _route_angle(G, TARGETS, ORDER, np.zeros(5, dtype=bool))
    np.testing.assert_allclose(_route_angle(G, padded, order, mask), want, rtol=1e-14)
    grad = jax.jit(jax.grad(lambda t: route_time_s(G, t, order, dwell_s=0.1, absent=mask)))(padded)
    assert np.all(np.isfinite(grad)) and np.all(grad[5:] == 0.0)


def test_unknown_model_raises():
    with pytest.raises(ValueError, match="model must be one of"):
        route_angle_rad(G, TARGETS, ORDER, model="flat")


# --- autodiff, jit, vmap --------------------------------------------------------------------------


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("smoothing", [0.0, 2e-3])
def test_grads_match_central_differences(model, smoothing):
    kw = {"model": model, "start_angles": START, "smoothing_rad": smoothing}

    def unpack(x):
        """Targets (10), height, speed, accel, dwell (5) from one vector: one compile per cost."""
        g = xiong2017_gimbal(
            height_m=x[10], x_m=0.01, y_m=-0.02, speed_rad_per_s=x[11], accel_rad_per_s2=x[12]
        )
        return g, x[:10].reshape(5, 2), x[13:]

    def angle(x):
        g, targets, _ = unpack(x)
        return route_angle_rad(g, targets, ORDER, **kw)

    def time(x):
        g, targets, dwell = unpack(x)
        return route_time_s(g, targets, ORDER, dwell_s=dwell, **kw)

    x = np.concatenate([TARGETS.ravel(), [0.32, SPEED, 60.0], np.linspace(0.2, 0.6, 5)])
    assert_grad_matches_fd(angle, x)
    assert_grad_matches_fd(time, x)


def test_move_time_grads_match_central_differences_and_stay_finite():
    def f(x):
        return move_time_s(x[0], x[1], x[2])

    for angle in (0.01, 0.5):  # triangular and trapezoidal at 60 rad/s^2
        assert_grad_matches_fd(f, np.array([angle, SPEED, 60.0]), eps=1e-7, rtol=1e-6)
    grads = jax.jit(jax.grad(move_time_s, argnums=(0, 1, 2)))
    assert all(np.isfinite(grads(0.3, SPEED, jnp.inf)))
    assert all(np.isfinite(grads(0.0, SPEED, 60.0)))
    # A repeated target (zero move) under smoothing keeps gradients finite.
    repeat = np.array([0, 0, 1, 2, 3])
    cost = jax.jit(jax.grad(lambda t: route_time_s(G, t, repeat, dwell_s=0.1, smoothing_rad=1e-3)))
    grad = cost(TARGETS)
    assert np.all(np.isfinite(grad))


def test_jit_and_vmap_equal_eager():
    def both(g, targets, order, mask):
        kw = {"start_angles": START, "absent": mask}
        return jnp.stack(
            [
                route_angle_rad(g, targets, order, **kw),
                route_time_s(g, targets, order, dwell_s=0.2, **kw),
            ]
        )

    rng = np.random.default_rng(7)
    targets = rng.uniform([-0.1, -0.15], [0.1, 0.15], size=(4, 5, 2))
    orders = np.stack([rng.permutation(5) for _ in range(4)])
    masks = np.arange(5)[None, :] >= np.array([5, 4, 2, 0])[:, None]  # 5, 4, 2 and 0 targets
    eager = np.stack([both(G, *args) for args in zip(targets, orders, masks, strict=True)])
    np.testing.assert_allclose(jax.jit(both)(G, targets[0], orders[0], masks[0]), eager[0])
    batched = jax.jit(jax.vmap(both, in_axes=(None, 0, 0, 0)))(G, targets, orders, masks)
    np.testing.assert_allclose(batched, eager, rtol=1e-13)
    np.testing.assert_allclose(eager[3], [0.0, 0.0])
    # Stacked design variants: vmap over the gimbal height, checked against the Python loop.
    heights = np.array([0.25, 0.32, 0.5])
    args = (targets[1], orders[1], masks[1])
    by_height = jax.jit(jax.vmap(lambda h: both(eqx.tree_at(lambda g: g.height_m, G, h), *args)))(
        heights
    )
    for h, b in zip(heights, by_height, strict=True):
        g = eqx.tree_at(lambda g, h=h: g.height_m, G, float(h))
        want = py_route(
            g, targets[1], orders[1], model="exact", mask=masks[1], start=START, dwell=0.2
        )
        np.testing.assert_allclose(b, want, rtol=1e-13)
    angles = angles_from_ground(G, targets)
    np.testing.assert_allclose(jax.jit(move_angles_rad)(angles), move_angles_rad(angles))
    np.testing.assert_allclose(
        jax.vmap(move_time_s, in_axes=(0, None, None))(np.array([0.0, 0.1, 2.0]), SPEED, 60.0),
        move_time_s(np.array([0.0, 0.1, 2.0]), SPEED, 60.0),
    )


# --- invariants (hypothesis) ----------------------------------------------------------------------

targets_strategy = arrays(np.float64, (N, 2), elements=st.floats(-1.0, 1.0)).map(
    lambda u: u * np.array([0.1, 0.15])
)
gimbals = st.builds(
    lambda h, a: xiong2017_gimbal(height_m=h, accel_rad_per_s2=a),
    st.floats(0.15, 0.8),
    st.sampled_from([math.inf, 60.0, 8.0]),
)
NO_MASK = np.zeros(N, dtype=bool)


@settings(max_examples=40, deadline=None)
@given(g=gimbals, targets=targets_strategy, order=st.permutations(range(N)))
def test_route_angle_bounds_and_reversal(g, targets, order):
    order = np.array(order)
    total = float(_route_angle(g, targets, order, NO_MASK))
    reverse = float(_route_angle(g, targets, order[::-1], NO_MASK))
    a = np.asarray(_angles(g, targets))[order]
    moves = np.abs(np.diff(a, axis=0)).max(axis=-1)
    assert total >= 0.0
    assert total >= moves.max() - 1e-15
    assert total >= np.abs(a[-1] - a[0]).max() - 1e-12  # Chebyshev triangle inequality
    np.testing.assert_allclose(reverse, total, rtol=1e-12, atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(
    g=gimbals,
    targets=targets_strategy,
    order=st.permutations(range(N)),
    drop=st.integers(0, N - 1),
    extra=arrays(np.float64, (2,), elements=st.floats(-0.1, 0.1)),
    where=st.integers(0, N),
)
def test_masking_equals_deleting_and_inserting_never_shortens(
    g, targets, order, drop, extra, where
):
    order = np.array(order)
    mask = np.arange(N) == drop
    kept = order[order != drop]
    deleted = float(
        _route_angle(g, np.delete(targets, drop, axis=0), kept - (kept > drop), NO_MASK[:-1])
    )
    np.testing.assert_allclose(
        _route_angle(g, targets, order, mask), deleted, rtol=1e-12, atol=1e-15
    )
    longer = np.insert(order, where, N)
    with_extra = np.concatenate([targets, extra[None]])
    inserted = float(_route_angle(g, with_extra, longer, np.zeros(N + 1, dtype=bool)))
    assert inserted >= float(_route_angle(g, targets, order, NO_MASK)) - 1e-12


@settings(max_examples=30, deadline=None)
@given(
    g=gimbals,
    targets=targets_strategy,
    order=st.permutations(range(N)),
    dwell=arrays(np.float64, (N,), elements=st.floats(0.0, 2.0)),
    more=arrays(np.float64, (N,), elements=st.floats(0.0, 1.0)),
)
def test_longer_dwell_never_shortens_the_time(g, targets, order, dwell, more):
    order = np.array(order)
    base = float(_route_time(g, targets, order, dwell))
    assert base >= dwell.sum() - 1e-12
    assert float(_route_time(g, targets, order, dwell + more)) >= base
