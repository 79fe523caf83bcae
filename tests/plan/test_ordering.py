"""Ordering methods against independent numpy implementations and invariants."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from paper_gimbal import xiong2017_gimbal

from wdopt.plan import ordering

G = xiong2017_gimbal()


_STATIC = ("split_axis", "direction", "size_is", "objective", "model")
select = jax.jit(ordering.select_segment_size, static_argnames=_STATIC)


def np_angles(p, h=0.32):
    x, y = p[:, 0], p[:, 1]
    return np.stack([np.arctan2(y, h), np.arctan2(x, np.sqrt(h * h + y * y))], -1)


def np_route(p, order):
    """Independent route angle: sum over moves of the larger servo angle change (Xiong 3.1.2)."""
    a = np_angles(p)[order]
    return float(sum(max(abs(a[i + 1] - a[i])) for i in range(len(a) - 1)))


def np_segmentation(p, size, split, direction, size_is="targets"):
    """Straight reading of Xiong 3.1.1: sort by the split axis, cut blocks, sort inside each."""
    n = len(p)
    idx = sorted(range(n), key=lambda i: (p[i, split], i))
    if size_is == "targets":
        k, count = size, max(n // size, 1)
    else:
        k, count = max(n // size, 1), size
    out = []
    for b in range(count):
        block = idx[b * k : (b + 1) * k] if b < count - 1 else idx[b * k :]
        block = sorted(block, key=lambda i: (p[i, 1 - split], i))
        if direction == "alternate" and b % 2 == 1:
            block = sorted(block, key=lambda i: (-p[i, 1 - split], i))
        out += block
    return np.array(out)


def rand_targets(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(-0.1, 0.1, n), rng.uniform(-0.15, 0.15, n)], -1)


@pytest.mark.parametrize("split", ["x", "y"])
@pytest.mark.parametrize("direction", ["alternate", "same"])
@pytest.mark.parametrize("size_is", ["targets", "blocks"])
def test_segmentation_matches_straight_reading(split, direction, size_is):
    p = rand_targets(23, seed=1)
    axis = {"x": 0, "y": 1}[split]
    for size in (1, 2, 3, 5, 7, 23):
        got = ordering.segmentation_order(p, size, split_axis=split, direction=direction,
                                          size_is=size_is)  # fmt: skip
        want = np_segmentation(p, size, axis, direction, size_is)
        np.testing.assert_array_equal(got, want)


def test_remainder_joins_the_last_block():
    p = rand_targets(10, seed=2)
    blocks = np.asarray(ordering.segment_blocks(p, 3, split_axis="y"))
    assert sorted(np.bincount(blocks).tolist()) == [3, 3, 4]  # 10 = 3 + 3 + (3 + 1)
    blocks = np.asarray(ordering.segment_blocks(p, 4, split_axis="y", size_is="blocks"))
    assert np.bincount(blocks).tolist() == [2, 2, 2, 4]  # 4 blocks of 10 // 4, remainder last


def test_follow_sorts_along_the_axis():
    p = rand_targets(30, seed=3)
    o = np.asarray(ordering.follow_axis_order(p, axis="x"))
    assert np.all(np.diff(p[o, 0]) >= 0)


def test_select_segment_size_equals_brute_force():
    p = rand_targets(31, seed=4)
    best_size, order, values = select(G, p, split_axis="y")
    brute = [np_route(p, np_segmentation(p, k, 1, "alternate")) for k in range(1, 32)]
    np.testing.assert_allclose(values, brute, rtol=1e-12)
    assert int(best_size) == 1 + int(np.argmin(brute))
    np.testing.assert_array_equal(order, np_segmentation(p, int(best_size), 1, "alternate"))


def test_best_random_order_is_best_of_its_draws():
    p = rand_targets(12, seed=5)
    key = jax.random.PRNGKey(7)
    order, value = ordering.best_random_order(G, p, key, tries=50)
    assert sorted(np.asarray(order).tolist()) == list(range(12))
    assert float(value) == pytest.approx(np_route(p, np.asarray(order)), rel=1e-12)
    perms = [np.random.default_rng(i).permutation(12) for i in range(50)]
    assert float(value) < np.median([np_route(p, q) for q in perms])


@pytest.mark.parametrize("method", ["follow", "segmentation", "random"])
def test_padding_with_n_valid_does_not_change_the_real_order(method):
    p = rand_targets(19, seed=6)
    padded = np.concatenate([p, np.repeat(p[-1:], 13, axis=0)])
    n = jnp.asarray(19)
    if method == "follow":
        a = ordering.follow_axis_order(p, axis="y")
        b = ordering.follow_axis_order(padded, axis="y", n_valid=n)
    elif method == "segmentation":
        sa, a, va = select(G, p)
        sb, b, vb = select(G, padded, n_valid=n)
        assert int(sa) == int(sb)
        np.testing.assert_allclose(va, vb[:19], rtol=1e-12)
        assert np.all(np.isinf(vb[19:]))
    else:
        _, va = ordering.best_random_order(G, padded, jax.random.PRNGKey(0), n_valid=n)
        b, _ = ordering.best_random_order(G, padded, jax.random.PRNGKey(0), n_valid=n)
        assert float(va) == pytest.approx(np_route(p, np.asarray(b)[:19]), rel=1e-12)
        a = b
    b = np.asarray(b)
    assert np.all(b[19:] >= 19)  # padding last
    np.testing.assert_array_equal(np.asarray(a)[:19], b[:19])


@settings(max_examples=20, deadline=None)
@given(n=st.integers(1, 40), size=st.integers(1, 40), seed=st.integers(0, 10**6),
       direction=st.sampled_from(["alternate", "same"]))  # fmt: skip
def test_every_order_visits_every_target_once(n, size, seed, direction):
    p = rand_targets(n, seed)
    for o in (ordering.segmentation_order(p, size, direction=direction),
              ordering.follow_axis_order(p)):  # fmt: skip
        assert sorted(np.asarray(o).tolist()) == list(range(n))


def test_segmentation_never_worse_than_follow_for_best_size():
    # size n is one block sorted along the inner axis; size 1 is n blocks = follow along split.
    for seed in range(5):
        p = rand_targets(40, seed)
        _, _, values = select(G, p)
        follow = np_route(p, np.asarray(ordering.follow_axis_order(p, axis="y")))
        assert float(np.min(values)) <= follow + 1e-12
        assert float(values[0]) == pytest.approx(follow, rel=1e-12)


def test_fit_line_recovers_a_line():
    x = np.arange(10.0)
    a, b, r2 = ordering.fit_line(x, 0.0545 * x + 2.1499)
    assert (a, b, r2) == pytest.approx((0.0545, 2.1499, 1.0), abs=1e-9)


def test_bad_options_raise():
    p = rand_targets(5)
    with pytest.raises(ValueError, match="split axis must be 'x' or 'y'"):
        ordering.segmentation_order(p, 2, split_axis="z")
    with pytest.raises(ValueError, match="direction must be"):
        ordering.segmentation_order(p, 2, direction="zigzag")
    with pytest.raises(ValueError, match="size_is must be"):
        ordering.segmentation_order(p, 2, size_is="rows")


def test_tiny_instances_brute_force_sanity():
    # The best segmentation is a valid order, so it can't beat the brute-force optimum.
    p = rand_targets(6, seed=9)
    best = min(np_route(p, np.array(o)) for o in itertools.permutations(range(6)))
    _, _, values = select(G, p)
    assert float(np.min(values)) >= best - 1e-12
