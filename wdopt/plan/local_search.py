"""Near-optimal open paths over a cost matrix: 2-opt + Or-opt local search with double-bridge kicks.

The gimbal of Xiong 2017 visits its targets along an open path (free end; free start or a fixed
start pose) and pays max(|d alpha|, |d theta|) per move (:mod:`wdopt.models.path_cost`), a metric.
:func:`solve_open_path` improves a given order (e.g. the paper's segmentation order) by iterated
local search (Lourenco, Martin and Stuetzle 2003):

1. The path becomes a cycle through a dummy node at zero cost to everything; with a fixed start a
   start node (its row holds the start costs) is added and its edge to the dummy is locked, so the
   cycle reads start -> path -> dummy -> start. Cycle and path costs are then equal.
2. Local search: 2-opt and Or-opt (segments of 1..3 nodes, both orientations) over the K nearest
   neighbours of each node, with don't-look bits (Bentley 1992): active nodes are taken in turn,
   all moves giving one node a candidate neighbour (12 variants x K) are evaluated in one
   vectorised sweep, the best improving one is applied and the ends of the changed edges become
   active again. One node per sweep measured fastest on XLA:CPU, where a loop iteration's cost is
   mostly per-kernel overhead (see :mod:`wdopt.plan._local_search_moves`).
3. Kicks: a local double bridge (two adjacent stretches of 1..``kick_len`` nodes swap places)
   followed by local search from its six end nodes; the result is kept when it is no worse than
   the current tour (equal-cost tours are accepted: Chebyshev costs have plateaus). The best tour
   seen is returned, so the result never costs more than ``order0``.

Everything runs inside one compiled call (``lax.while_loop`` / ``fori_loop``, no Python loop per
move), is deterministic given the PRNG key, compiles once per n and vmaps over instances. Targets at
zero cost to each other (twins, e.g. padding) are solved correctly: a twin is left out of the other
nodes' candidate lists but keeps its original in its own, so it ends up next to it at no cost.
Speed and quality against LKH-3 are in ``benchmarks/bench_best_tour.py``.
"""

from __future__ import annotations

import itertools
from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from . import _local_search_moves as mv

_BRUTE_FORCE_MAX_N = 4  # below the smallest cycle the moves are written for; enumerate instead


def path_cost(cost: ArrayLike, order: ArrayLike, start_costs: ArrayLike | None = None) -> Array:
    """Return the cost of the open path ``order``: sum of cost[order[i], order[i + 1]].

    Args:
        cost: (n, n) move costs.
        order: (n,) int visiting order.
        start_costs: optional (n,) cost of the first move from a fixed start pose; the move to
            ``order[0]`` is then added.
    """
    cost = jnp.asarray(cost)
    order = jnp.asarray(order)
    total = jnp.sum(cost[order[:-1], order[1:]])
    if start_costs is not None:
        total = total + jnp.asarray(start_costs, cost.dtype)[order[0]]
    return total


@partial(jax.jit, static_argnames=("kicks", "k", "kick_len", "check"))
def solve_open_path(
    cost: ArrayLike,
    order0: ArrayLike,
    key: Array,
    *,
    kicks: int = 300,
    start_costs: ArrayLike | None = None,
    k: int = 8,
    kick_len: int = 50,
    check: bool = True,
) -> tuple[Array, Array]:
    """Return a near-optimal open path over ``cost``, improving on ``order0``.

    Args:
        cost: (n, n) symmetric move costs with a zero diagonal, satisfying the triangle inequality
            (float32 or float64; the search runs in this dtype).
        order0: (n,) int permutation to start from; a good one (segmentation order) saves work.
        key: PRNG key for the kicks; the result is a deterministic function of it.
        kicks: number of double-bridge kicks after the first descent; more buys quality (at n = 140
            about 50 us each on one CPU core). 0 gives the 2-opt + Or-opt local optimum.
        start_costs: optional (n,) cost of the first move from a fixed start pose to each target.
            None: the path may start anywhere.
        k: candidate neighbours per node.
        kick_len: longest stretch a kick moves, nodes.
        check: check at run time that ``order0`` is a permutation. The check is a host callback,
            which keeps the compiled program out of JAX's persistent compilation cache; callers
            whose ``order0`` is a permutation by construction pass False.

    Returns:
        (order (n,) int32, its path cost including the start move), never worse than ``order0``.

    Raises:
        ValueError: shapes disagree. A non-permutation ``order0`` raises at run time
            (``equinox.error_if``) unless ``check`` is False.
    """
    cost = jnp.asarray(cost)
    if not jnp.issubdtype(cost.dtype, jnp.floating):
        cost = cost.astype(float)
    n = cost.shape[0]
    sc = None if start_costs is None else jnp.asarray(start_costs, cost.dtype)
    order0 = jnp.asarray(order0, jnp.int32)
    if order0.shape != (n,) or cost.shape != (n, n):
        raise ValueError(f"cost must be (n, n) and order0 (n,), got {cost.shape}, {order0.shape}")
    if check:
        is_perm = jnp.all(jnp.zeros(n, jnp.int32).at[order0].add(1, mode="drop") == 1)
        order0 = jnp.asarray(
            eqx.error_if(order0, ~is_perm, "order0 must be a permutation of 0 .. n - 1")
        )
    if n <= _BRUTE_FORCE_MAX_N:
        order = _brute_force(cost, sc)
    else:
        order = _search(cost, sc, order0, key, kicks=kicks, k=k, kick_len=kick_len)
    # The search never worsens the start; the guard only matters for rounding in float32.
    cost0 = path_cost(cost, order0, sc)
    cost1 = path_cost(cost, order, sc)
    order = jnp.where(cost1 <= cost0, order, order0)
    return order, jnp.minimum(cost1, cost0)


def _search(
    cost: Array, sc: Array | None, order0: Array, key: Array, *, kicks: int, k: int, kick_len: int
) -> Array:
    """Return the best open path (n,) found by local search and kicks from ``order0``."""
    n = cost.shape[0]
    c = _cycle_matrix(cost, sc)
    big_n = c.shape[0]
    cand, cand_cost = _candidates(c, n, min(k, big_n - 1))
    head = [] if sc is None else [jnp.array([n + 1], jnp.int32)]
    tour0 = jnp.concatenate([*head, order0, jnp.array([n], jnp.int32)])
    scale = jnp.max(jnp.abs(cost)) if sc is None else jnp.max(jnp.abs(c))
    eps = jnp.finfo(cost.dtype).eps * jnp.maximum(scale, jnp.finfo(cost.dtype).tiny)
    search = partial(
        _local_search, c, cand, cand_cost, tol=16 * eps, max_steps=64 * big_n * (k + 4)
    )

    # At least one kick is drawn so the tables are never empty; round 0 does not use it.
    t_kicks = _kick_moves(key, max(kicks, 1), big_n, min(kick_len, (big_n - 2) // 2))
    inf = jnp.asarray(jnp.inf, c.dtype)

    # Round 0 is the first descent from order0 (no kick, every node active); rounds 1..kicks kick
    # the current tour first. One loop body holds the only copy of the local search: inlined twice
    # (descent, then kicks) it doubled what XLA compiles.
    def round_(i, state):
        cur, cur_cost, best, best_cost = state
        is_first = i == 0
        j = jnp.maximum(i - 1, 0)
        u, l1, l2 = t_kicks[0][j], t_kicks[1][j], t_kicks[2][j]
        if sc is None:
            u = u + t_kicks[3][j]
        else:  # cut no edge of the locked pair: u counts from the node after it
            is_fwd = cur.tour[(cur.pos[n] + 1) % big_n] == n + 1
            u = u + jnp.where(is_fwd, cur.pos[n + 1], cur.pos[n])
        l1, l2 = jnp.where(is_first, 0, l1), jnp.where(is_first, 0, l2)  # l1 = l2 = 0: no kick
        ends = mv.block_move_ends(cur.tour, u, l1, l2)
        kicked = mv.make_tour(c, mv.block_move(cur.tour, u, l1, l2, jnp.array(False)))
        active = is_first | jnp.zeros(big_n, bool).at[ends].set(True)
        new = search(kicked, active)
        new_cost = _cycle_cost(new)
        # accept equal cost, up to rounding; the first descent is always taken
        is_kept = is_first | (new_cost <= cur_cost + 4 * big_n * eps)
        cur = jax.tree.map(partial(jnp.where, is_kept), new, cur)
        is_best = is_first | (new_cost < best_cost)
        best = jnp.where(is_best, new.tour, best)
        cur_cost = jnp.where(is_kept, new_cost, cur_cost)
        return cur, cur_cost, best, jnp.where(is_best, new_cost, best_cost)

    t0 = mv.make_tour(c, tour0)
    _, _, best, _ = jax.lax.fori_loop(0, kicks + 1, round_, (t0, inf, tour0, inf))
    return _read_path(best, n, has_start=sc is not None)


def _cycle_matrix(cost: Array, start_costs: Array | None) -> Array:
    """Return the (N, N) cycle costs: targets, then the dummy n, then the start node n + 1.

    The locked start-dummy edge costs -big, with big above any move's gain, so no improving move
    removes it; kicks never cut it either. Tour costs leave it out (:func:`_cycle_cost`).
    """
    n = cost.shape[0]
    if start_costs is None:
        return jnp.pad(cost, ((0, 1), (0, 1)))
    big = 5.0 * jnp.maximum(jnp.max(jnp.abs(cost)), jnp.max(jnp.abs(start_costs))) + 1.0
    c = jnp.pad(cost, ((0, 2), (0, 2)))
    c = c.at[n + 1, :n].set(start_costs).at[:n, n + 1].set(start_costs)
    return c.at[n + 1, n].set(-big).at[n, n + 1].set(-big)


def _cycle_cost(t: mv.Tour) -> Array:
    return jnp.sum(jnp.where(t.edge < 0, 0, t.edge))


def _candidates(c: Array, n_targets: int, k: int) -> tuple[Array, Array]:
    """Return the (N, k) nearest neighbours of each node (int32) and their costs.

    A twin (a target at zero cost to a lower-numbered target) is ranked after all other nodes in
    everyone's list but its own, so clusters of duplicates do not crowd the lists.
    """
    big_n = c.shape[0]
    idx = jnp.arange(big_n)
    is_target = idx < n_targets
    is_zero = (c == 0) & is_target[:, None] & is_target[None, :] & (idx[:, None] < idx[None, :])
    is_twin = jnp.any(is_zero, axis=0)
    rank = jnp.where(c < 0, jnp.inf, c)  # the locked edge is never a candidate
    span = jnp.max(jnp.where(jnp.isfinite(rank), rank, 0)) + 1.0
    rank = rank + jnp.where(is_twin[None, :], span, 0.0)
    rank = jnp.where(jnp.eye(big_n, dtype=bool), jnp.inf, rank)
    _, cand = jax.lax.top_k(-rank, k)
    cand = cand.astype(jnp.int32)
    return cand, jnp.take_along_axis(c, cand, axis=1)


def _kick_moves(key: Array, kicks: int, big_n: int, max_len: int) -> tuple[Array, ...]:
    """Return (u, l1, l2, shift), each (kicks,) int32, of the kicks, drawn once before the loop.

    The kick swaps the stretches [u, u + l1) and [u + l1, u + l1 + l2). u in 1 .. N - 1 - l1 - l2
    is counted from the node after the locked edge, which is then never cut; without a start node
    it is counted from a uniform random ``shift`` instead.
    """

    # Kick i draws from fold_in(key, i): a run with more kicks extends one with fewer.
    def draw(i: Array) -> tuple[Array, Array, Array]:
        k_len, k_pos, k_shift = jax.random.split(jax.random.fold_in(key, i), 3)
        lengths = jax.random.randint(k_len, (2,), 1, max_len + 1, dtype=jnp.int32)
        return lengths, jax.random.uniform(k_pos), jax.random.randint(k_shift, (), 0, big_n)

    lengths, frac, shift = jax.vmap(draw, out_axes=(1, 0, 0))(jnp.arange(kicks))
    room = big_n - 1 - lengths[0] - lengths[1]  # >= 1
    u = 1 + jnp.floor(frac * room).astype(jnp.int32)
    return jnp.minimum(u, room), lengths[0], lengths[1], shift.astype(jnp.int32)


def _local_search(
    c: Array,
    cand: Array,
    cand_cost: Array,
    t: mv.Tour,
    active: Array,
    *,
    tol: Array,
    max_steps: int,
) -> mv.Tour:
    """Return the tour after 2-opt + Or-opt descent from the ``active`` (N,) bool nodes."""
    big_n = t.tour.shape[0]
    node_idx = jnp.arange(big_n, dtype=jnp.int32)

    def next_active(active: Array, ptr: Array) -> Array:
        """Return the first active node at or after ptr (cyclically), big_n if there is none."""
        rank = jnp.min(jnp.where(active, (node_idx - ptr) % big_n, big_n))
        return jnp.where(rank < big_n, (rank + ptr) % big_n, big_n)

    def find_move(t: mv.Tour, active: Array, a: Array, steps: Array):
        """Sweep active nodes from a on until one has an improving move or none is left."""
        none = mv.Move(jnp.zeros((), c.dtype), *(jnp.zeros((), jnp.int32),) * 3, jnp.array(False))

        def cond(state):
            _, a, steps, move = state
            return (a < big_n) & (steps < max_steps) & (move.delta >= -tol)

        def body(state):
            active, a, steps, _ = state
            move = mv.evaluate(c, t, a, cand, cand_cost)
            active = jnp.where(node_idx == a, move.delta < -tol, active)
            return active, next_active(active, a + 1), steps + 1, move

        return jax.lax.while_loop(cond, body, (active, a, steps, none))

    def cond(state):
        _, _, a, steps = state
        return (a < big_n) & (steps < max_steps)

    def body(state):
        t, active, a, steps = state
        active, a, steps, move = find_move(t, active, a, steps)
        # Without an improving move (the sweep ran dry) the block move is the identity.
        is_move = move.delta < -tol
        l1, l2 = jnp.where(is_move, move.l1, 0), jnp.where(is_move, move.l2, 0)
        ends = mv.block_move_ends(t.tour, move.u, l1, l2)
        t = mv.make_tour(c, mv.block_move(t.tour, move.u, l1, l2, move.rev))
        active = active.at[ends].set(active[ends] | is_move)
        return t, active, next_active(active, a), steps

    state = (t, active, next_active(active, jnp.int32(0)), jnp.int32(0))
    return jax.lax.while_loop(cond, body, state)[0]


def _read_path(tour: Array, n: int, *, has_start: bool) -> Array:
    """Return the (n,) targets of the cycle in path order (after the start node, away from the
    dummy; without a start, from the dummy's successor on)."""
    big_n = tour.shape[0]
    if not has_start:
        return jnp.roll(tour, -(jnp.argmax(tour == n) + 1))[:n]
    from_start = jnp.roll(tour, -jnp.argmax(tour == n + 1))
    backwards = jnp.roll(jnp.flip(from_start), 1)  # start, then the cycle the other way round
    is_forward = from_start[1] != n
    return jnp.where(is_forward, from_start, backwards)[1 : big_n - 1]


def _brute_force(cost: Array, start_costs: Array | None) -> Array:
    """Return the optimal order of a tiny instance by enumerating all orders."""
    n = cost.shape[0]
    perms = jnp.asarray(np.array(list(itertools.permutations(range(n))), np.int32))
    costs = jax.vmap(lambda p: path_cost(cost, p, start_costs))(perms)
    return perms[jnp.argmin(costs)]
