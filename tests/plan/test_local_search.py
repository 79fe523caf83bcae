"""Tests for wdopt.plan.local_search: open paths by 2-opt + Or-opt iterated local search.

References are independent: plain Python loops for path costs, itertools enumeration for the
exact optimum of tiny instances, and LKH-3 (elkai) where installed. Instances are the benchmark's:
Chebyshev distances of servo angles of random targets under the Xiong 2017 gimbal. Compilations
are shared (one n per group, the default static options) to keep the file fast.
"""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wdopt.plan import _local_search_moves as mv
from wdopt.plan.local_search import _cycle_cost, _cycle_matrix, path_cost, solve_open_path

H_M = 0.32
N_SMALL = 8
N_MID = 30


def servo_costs(n, seed, *, n_twins=0):
    """Return (cost (n, n), start costs (n,)): Chebyshev servo-angle distances of random targets
    over 200 x 300 mm; the last n_twins targets copy earlier ones."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.1, 0.1, n)
    y = rng.uniform(-0.15, 0.15, n)
    if n_twins:
        src = rng.integers(0, n - n_twins, n_twins)
        x[n - n_twins :], y[n - n_twins :] = x[src], y[src]
    angles = np.stack([np.arctan2(y, H_M), np.arctan2(x, np.hypot(H_M, y))], axis=1)
    cost = np.max(np.abs(angles[:, None] - angles[None]), axis=2)
    start = np.max(np.abs(angles - rng.uniform(-0.3, 0.3, 2)), axis=1)
    return cost, start


def py_path_cost(cost, order, start=None):
    total = 0.0 if start is None else float(start[order[0]])
    for i, j in itertools.pairwise(order):
        total += float(cost[i][j])
    return total


def brute_force(cost, start=None):
    n = len(cost)
    perms = np.array(list(itertools.permutations(range(n))))
    costs = cost[perms[:, :-1], perms[:, 1:]].sum(axis=1)
    if start is not None:
        costs = costs + start[perms[:, 0]]
    return costs.min()


def is_permutation(order, n):
    return sorted(np.asarray(order).tolist()) == list(range(n))


_solve_batch = jax.jit(jax.vmap(lambda c, o, k: solve_open_path(c, o, k)))
_solve_batch_start = jax.jit(jax.vmap(lambda c, o, k, s: solve_open_path(c, o, k, start_costs=s)))


def batch(n, seeds, *, n_twins=0):
    costs, starts = zip(*(servo_costs(n, s, n_twins=n_twins) for s in seeds), strict=True)
    rng = np.random.default_rng(0)
    orders = np.stack([rng.permutation(n) for _ in seeds])
    keys = jax.random.split(jax.random.key(1), len(seeds))
    return np.stack(costs), np.stack(starts), orders, keys


# --- path cost and the cycle reduction ----------------------------------------------------------


def test_path_cost_matches_python_loop():
    cost, start = servo_costs(12, 3)
    order = np.random.default_rng(1).permutation(12)
    assert float(path_cost(cost, order)) == pytest.approx(py_path_cost(cost, order), rel=1e-12)
    assert float(path_cost(cost, order, start)) == pytest.approx(
        py_path_cost(cost, order, start), rel=1e-12
    )


@pytest.mark.parametrize("has_start", [False, True])
def test_cycle_through_dummy_costs_the_open_path(has_start):
    cost, start = servo_costs(9, 4)
    start = start if has_start else None
    order = np.random.default_rng(2).permutation(9)
    head = [10] if has_start else []
    tour = jnp.asarray([*head, *order, 9], jnp.int32)
    c = _cycle_matrix(jnp.asarray(cost), None if start is None else jnp.asarray(start))
    cycle = float(_cycle_cost(mv.make_tour(c, tour)))
    assert cycle == pytest.approx(py_path_cost(cost, order, start), rel=1e-12)


def test_every_evaluated_move_changes_the_cycle_by_its_delta(monkeypatch):
    # The sweep picks the best move; pick a pseudo-random valid one instead, so every variant and
    # its block move are checked against the cycle cost they produce.
    def some_valid_pick(x):
        is_ok = jnp.isfinite(x)
        r = jnp.mod(jnp.floor(jnp.abs(jnp.sum(jnp.where(is_ok, x, 0))) * 1e7), jnp.sum(is_ok))
        i = jnp.argmax(jnp.cumsum(is_ok) == r + 1).astype(jnp.int32)
        return x[i], i

    monkeypatch.setattr(mv, "_min_argmin", some_valid_pick)

    @jax.jit
    def move_and_change(c, tour, a):
        big_n = c.shape[0]
        cand = jnp.argsort(c + jnp.eye(big_n) * 1e9, axis=1)[:, :5].astype(jnp.int32)
        move = mv.evaluate(c, mv.make_tour(c, tour), a, cand, jnp.take_along_axis(c, cand, 1))
        new = mv.block_move(tour, move.u, move.l1, move.l2, move.rev)
        return new, move.delta, _cycle_cost_raw(c, new) - _cycle_cost_raw(c, tour)

    rng = np.random.default_rng(5)
    for trial in range(200):
        n = (5, 11)[trial % 4 // 2]
        cost, start = servo_costs(n, trial)
        c = _cycle_matrix(jnp.asarray(cost), jnp.asarray(start) if trial % 2 else None)
        tour = jnp.asarray(rng.permutation(c.shape[0]), jnp.int32)
        new, delta, change = move_and_change(c, tour, jnp.int32(rng.integers(c.shape[0])))
        assert is_permutation(new, c.shape[0])
        assert float(change) == pytest.approx(float(delta), abs=1e-12)


def _cycle_cost_raw(c, tour):
    return jnp.sum(c[tour, jnp.roll(tour, -1)])


# --- exact optimum on tiny instances ------------------------------------------------------------


def test_finds_the_brute_force_optimum_free_start():
    seeds = range(6)
    costs, _, orders, keys = batch(N_SMALL, seeds)
    order, total = _solve_batch(costs, orders, keys)
    for i in range(len(seeds)):
        assert is_permutation(order[i], N_SMALL)
        assert float(total[i]) == pytest.approx(py_path_cost(costs[i], np.asarray(order[i])))
        assert float(total[i]) == pytest.approx(brute_force(costs[i]), rel=1e-9)


def test_finds_the_brute_force_optimum_fixed_start():
    seeds = range(10, 16)
    costs, starts, orders, keys = batch(N_SMALL, seeds)
    order, total = _solve_batch_start(costs, orders, keys, starts)
    for i in range(len(seeds)):
        o = np.asarray(order[i])
        assert is_permutation(o, N_SMALL)
        assert float(total[i]) == pytest.approx(py_path_cost(costs[i], o, starts[i]))
        assert float(total[i]) == pytest.approx(brute_force(costs[i], starts[i]), rel=1e-9)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_tiny_instances_are_enumerated(n):
    cost, start = servo_costs(n, 7)
    for s in (None, start):
        order, total = solve_open_path(cost, np.arange(n), jax.random.key(0), start_costs=s)
        assert is_permutation(order, n)
        assert float(total) == pytest.approx(brute_force(cost, s), rel=1e-12)


def test_twins_cost_nothing_next_to_their_originals():
    # 5 distinct targets padded to 8 with copies (the bucket padding of studies).
    seeds = range(20, 26)
    costs, starts, orders, keys = batch(N_SMALL, seeds, n_twins=3)
    for solve, extra in ((_solve_batch, ()), (_solve_batch_start, (starts,))):
        order, total = solve(costs, orders, keys, *extra)
        for i in range(len(seeds)):
            distinct = np.unique(costs[i], axis=0, return_index=True)[1]
            sub = costs[i][np.ix_(distinct, distinct)]
            sub_start = None if not extra else starts[i][distinct]
            assert is_permutation(order[i], N_SMALL)
            assert float(total[i]) == pytest.approx(brute_force(sub, sub_start), rel=1e-9)


def test_many_copies_of_one_target():
    # Padding by repeating one target: 3 distinct targets, the first copied 5 times.
    seeds = range(30, 36)
    costs, starts, orders, keys = batch(N_SMALL, seeds)
    src = np.array([0, 1, 2, 0, 0, 0, 0, 0])
    costs, starts = costs[:, src][:, :, src], starts[:, src]
    for solve, extra in ((_solve_batch, ()), (_solve_batch_start, (starts,))):
        order, total = solve(costs, orders, keys, *extra)
        for i in range(len(seeds)):
            sub_start = starts[i][:3] if extra else None
            assert is_permutation(order[i], N_SMALL)
            assert float(total[i]) == pytest.approx(
                brute_force(costs[i][:3, :3], sub_start), abs=1e-12
            )


# --- mid-size instances ---------------------------------------------------------------------------


def nearest_neighbour_order(cost):
    """A weak but sensible start: the nearest-neighbour chain from target 0."""
    n = len(cost)
    order, left = [0], set(range(1, n))
    while left:
        nxt = min(left, key=lambda j: cost[order[-1], j])
        order.append(nxt)
        left.remove(nxt)
    return np.array(order)


def test_never_worse_than_the_start_and_a_permutation():
    for seed in range(3):
        cost, _ = servo_costs(N_MID, 40 + seed)
        for order0 in (
            nearest_neighbour_order(cost),
            np.random.default_rng(seed).permutation(N_MID),
        ):
            order, total = solve_open_path(cost, order0, jax.random.key(seed))
            assert is_permutation(order, N_MID)
            assert float(total) <= py_path_cost(cost, order0) + 1e-12
            assert float(total) == pytest.approx(py_path_cost(cost, np.asarray(order)), rel=1e-12)


def test_more_kicks_never_cost_more():
    # Kick i draws from fold_in(key, i), so a run with more kicks extends one with fewer; 0 kicks
    # is the plain descent. (The fixed-start search is checked against brute force above.)
    cost, _ = servo_costs(N_MID, 45)
    cost = cost.astype(np.float32)  # shares its compilation with test_float32_costs
    order0 = np.random.default_rng(3).permutation(N_MID)
    descent = solve_open_path(cost, order0, jax.random.key(0), kicks=0)[1]
    kicked = solve_open_path(cost, order0, jax.random.key(0))[1]  # the default, 300 kicks
    totals = [float(descent), float(kicked)]
    assert totals[1] <= totals[0] < py_path_cost(cost, order0)


def test_bad_order_is_reported():
    cost, _ = servo_costs(4, 1)
    with pytest.raises(Exception, match="order0 must be a permutation"):
        jax.block_until_ready(solve_open_path(cost, np.array([0, 1, 1, 3]), jax.random.key(0)))
    with pytest.raises(ValueError, match="cost must be"):
        solve_open_path(cost, np.arange(3), jax.random.key(0))


def test_float32_costs():
    cost, _ = servo_costs(N_MID, 50)
    order0 = nearest_neighbour_order(cost)
    order, total = solve_open_path(cost.astype(np.float32), order0, jax.random.key(0))
    assert total.dtype == jnp.float32
    assert is_permutation(order, N_MID)
    assert float(total) == pytest.approx(py_path_cost(cost, np.asarray(order)), rel=1e-5)
    assert float(total) <= py_path_cost(cost, order0) * (1 + 1e-6)


def test_jit_is_deterministic_given_the_key():
    cost, _ = servo_costs(N_MID, 60)
    order0 = nearest_neighbour_order(cost)
    a = solve_open_path(cost, order0, jax.random.key(7))
    b = solve_open_path(cost, order0, jax.random.key(7))
    np.testing.assert_array_equal(a[0], b[0])
    assert float(a[1]) == float(b[1])


def test_vmap_equals_per_instance():
    seeds = range(70, 73)
    costs, _, orders, keys = batch(N_MID, seeds)
    order, total = _solve_batch(costs, orders, keys)
    for i in range(len(seeds)):
        o, t = solve_open_path(costs[i], orders[i], keys[i])
        np.testing.assert_array_equal(order[i], o)
        assert float(total[i]) == float(t)


def test_close_to_lkh3():
    import elkai  # a dev dependency: the reference must run in CI, not skip

    gaps = []
    for seed in range(80, 83):
        cost, _ = servo_costs(N_MID, seed)
        ours = float(solve_open_path(cost, nearest_neighbour_order(cost), jax.random.key(seed))[1])
        # LKH-3 on the dummy-node cycle, integer costs at 1e-7 rad.
        m = np.zeros((N_MID + 1, N_MID + 1))
        m[:N_MID, :N_MID] = cost
        tour = elkai.DistanceMatrix(np.rint(m * 1e7).astype(int).tolist()).solve_tsp(runs=10)
        cycle = tour[:-1]
        p = cycle.index(N_MID)
        ref = py_path_cost(cost, cycle[p + 1 :] + cycle[:p])
        gaps.append(ours / ref - 1.0)
    assert max(gaps) < 0.005, gaps
    assert math.fsum(gaps) / len(gaps) < 0.002, gaps
