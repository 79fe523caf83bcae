"""Vectorised 2-opt / Or-opt move evaluation and O(N) move application on a cycle.

Private to :mod:`wdopt.plan.local_search`. A tour of N nodes is held as ``tour`` (position ->
node), ``pos`` (node -> position) and ``edge`` (position p -> cost of the edge from tour[p] to
tour[p + 1]), so that almost every gather hits an N-sized table and only the new edges of a move
read the (N, N) cost matrix. Measured on XLA:CPU (one core), a kernel in a loop body costs ~35 ns
of executor overhead and a gathered element a few ns, so a sweep evaluates one node's ~100 moves in
about 20 kernels, each quantity gathered once at its own size (about 1.3 us per node at N = 141).

Every move, 2-opt, Or-opt and the double-bridge kick, is one *block move* in coordinates relative to
a start position u: the block X = [0, L1) and the block Y = [L1, L1 + L2) that follows it are
rewritten as Y X (X reversed if ``rev``). A 2-opt is X reversed with L2 = 0; an Or-opt moves a
segment X of 1..3 nodes behind the stretch Y, in either orientation; the double bridge swaps two
adjacent stretches without reversal. Applying one is a single O(N) gather.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array


# Variants per node a and candidate c (new edge (a, c)), one row each. The second new edge is
# (node at pos(a) + A_OFF, node at pos(c) + C_OFF); the removed edges leave positions pos(a) +
# E1_OFF, pos(a) + E2_OFF (Or-opt only) and pos(c) + min(C_OFF, 0); an Or-opt also adds the bridge
# over its segment [pos(a) + LO, pos(a) + LO + LEN). Rows 0-1: 2-opt on the successor and the
# predecessor side. Then per segment (length 1..3 with a first, 2..3 with a last) two rows: the
# segment goes between c and its successor, then between c's predecessor and c; a is next to c.
def _variant_table() -> dict[str, tuple[int, ...]]:
    rows = [
        # a_off, c_off, e1, e2, lo, length, is_two, rev, u_off
        (1, 1, 0, 0, 0, 0, 1, 1, 1),
        (-1, -1, -1, 0, 0, 0, 1, 1, 0),
    ]
    for length, is_first in ((1, True), (2, True), (3, True), (2, False), (3, False)):
        lo = 0 if is_first else 1 - length
        far = lo + length - 1 if is_first else lo
        for c_off in (1, -1):
            is_after = c_off == 1
            rows.append(
                (far, c_off, lo - 1, lo + length - 1, lo, length, 0, int(is_after != is_first), lo)
            )
    names = ("a_off", "c_off", "e1", "e2", "lo", "length", "is_two", "rev", "u_off")
    return {k: tuple(r[i] for r in rows) for i, k in enumerate(names)}


_VARIANTS = _variant_table()
_VARIANT_MATRIX = np.asarray([_VARIANTS[key] for key in _VARIANTS], np.int32)  # (fields, V)


class Tour(NamedTuple):
    """A cycle of N nodes: ``tour`` (N,) position -> node, ``pos`` (N,) node -> position and
    ``edge`` (N,) the cost of the edge leaving each position."""

    tour: Array
    pos: Array
    edge: Array


def make_tour(cost: Array, tour: Array) -> Tour:
    """Return the tables of the cycle ``tour`` (N,) over ``cost`` (N, N)."""
    idx = jnp.arange(tour.shape[0], dtype=tour.dtype)
    pos = jnp.zeros_like(tour).at[tour].set(idx, unique_indices=True)
    return Tour(tour, pos, cost[tour, jnp.roll(tour, -1)])


def block_move(tour: Array, u: Array, l1: Array, l2: Array, rev: Array) -> Array:
    """Return ``tour`` with the blocks X = [u, u+l1), Y = [u+l1, u+l1+l2) rewritten as Y X.

    Positions are cyclic; X is reversed where ``rev``. l1 = l2 = 0 leaves the tour unchanged.
    """
    n = tour.shape[0]
    r = (jnp.arange(n, dtype=tour.dtype) - u) % n
    k = r - l2
    in_x = (r >= l2) & (r < l1 + l2)
    src = jnp.where(r < l2, r + l1, jnp.where(in_x, jnp.where(rev, l1 - 1 - k, k), r))
    return tour[(src + u) % n]


def block_move_ends(tour: Array, u: Array, l1: Array, l2: Array) -> Array:
    """Return the (6,) nodes at the ends of the edges a :func:`block_move` changes."""
    n = tour.shape[0]
    rel = jnp.stack([-1, 0, l1 - 1, l1, l1 + l2 - 1, l1 + l2])
    return tour[(u + rel) % n]


class Move(NamedTuple):
    """A move as :func:`block_move` arguments and its cost change."""

    delta: Array
    u: Array
    l1: Array
    l2: Array
    rev: Array


def evaluate(cost: Array, t: Tour, a: Array, cand: Array, cand_cost: Array) -> Move:
    """Return the best 2-opt or Or-opt move that gives node ``a`` a candidate neighbour.

    For each candidate c of a the moves are: 2-opt adding (a, c) on the successor and on the
    predecessor side, and Or-opt moving a segment of 1..3 nodes with a at one end next to c, on
    either side of c (the segment's orientation follows): V = 12 variants per candidate, all
    evaluated at once as a (V, K) block.

    Args:
        cost: (N, N) cost matrix.
        t: the current tour.
        a: int scalar, the node to evaluate.
        cand: (N, K) int candidate neighbours of each node.
        cand_cost: (N, K) their costs, cost[i, cand[i]].

    Returns:
        The best move; +inf delta where no move is valid.
    """
    n = t.tour.shape[0]
    itype = t.tour.dtype
    var = {key: jnp.asarray(val, itype)[:, None] for key, val in _VARIANTS.items()}  # (V, 1)
    # Each quantity is materialised once at its own size (barrier) and broadcast; fused, XLA would
    # gather it again for every element of the (V, K) block.
    barrier = jax.lax.optimization_barrier
    pos_a = t.pos[a]
    pos_c = t.pos[cand[a]]  # (K,)
    d_ac = cand_cost[a]
    # a side: nodes at pos(a) - 3 .. pos(a) + 3 and the edges leaving pos(a) - 3 .. pos(a) + 2.
    near_a = pos_a + jnp.arange(-3, 4, dtype=itype)
    nodes_a, edges_a = t.tour[near_a % n], t.edge[near_a[:-1] % n]
    # c side, rows [predecessor, successor]: the neighbours of c and the edges to them.
    near_c = pos_c[None, :] + jnp.array([[-1], [1]], itype)
    nodes_c, edges_c = t.tour[near_c % n], t.edge[(near_c - jnp.array([[0], [1]], itype)) % n]
    rel_c = (pos_c - pos_a) % n  # 1..n-1
    nodes_a, edges_a, nodes_c, edges_c, rel_c, d_ac = barrier(
        (nodes_a, edges_a, nodes_c, edges_c, rel_c, d_ac)
    )

    # Per variant (V, 1): the second new edge's node near a, and the removed edges near a.
    is_or = var["is_two"] == 0
    x = nodes_a[var["a_off"] + 3]
    b1, b2 = nodes_a[var["lo"] + 2], nodes_a[var["lo"] + var["length"] + 3]
    bridge = edges_a[var["e2"] + 3] - cost[b1, b2]
    removed_a = edges_a[var["e1"] + 3] + jnp.where(is_or, bridge, 0)
    x, removed_a = barrier((x, removed_a))

    # Per (variant, candidate) (V, K).
    is_s = var["c_off"] > 0  # the second new edge uses c's successor (else its predecessor)
    y = jnp.where(is_s, nodes_c[1], nodes_c[0])
    removed_c = jnp.where(is_s, edges_c[1], edges_c[0])
    delta = d_ac + cost[x, y] - removed_a - removed_c
    in_seg = (rel_c - var["lo"]) % n < var["length"]
    next_to = jnp.where(is_s, (var["lo"] - 1) % n, var["lo"] + var["length"])
    bad_or = in_seg | (rel_c == next_to)
    bad_two = (rel_c == 1) | (rel_c == n - 1)
    is_bad = jnp.where(is_or, bad_or, bad_two)
    delta = barrier(jnp.where(is_bad, jnp.asarray(jnp.inf, cost.dtype), delta))

    best, flat = _min_argmin(delta.reshape(-1))
    v, k = flat // rel_c.shape[0], flat % rel_c.shape[0]
    row = jax.lax.dynamic_index_in_dim(_VARIANT_MATRIX, v, axis=1, keepdims=False)
    row = dict(zip(_VARIANTS, row.astype(itype), strict=True))
    rc = rel_c[k]
    is_two = row["is_two"] != 0
    # 2-opt reverses pos(a) + u_off .. c (successor side) or a .. pred c (predecessor side).
    rel_w = rc - row["lo"] - (row["c_off"] < 0)  # an Or-opt segment goes right after w
    l1 = jnp.where(is_two, rc, row["length"])
    l2 = jnp.where(is_two, 0, rel_w % n - row["length"] + 1)
    u = (pos_a + row["u_off"]) % n
    return Move(best, u, l1, l2, row["rev"] != 0)


def _min_argmin(x: Array) -> tuple[Array, Array]:
    """Return (min, index of a min) of a 1-D float array in one integer reduction.

    XLA:CPU reduces floats (NaN-aware) and variadic argmin pairs element by element; an integer
    min is vectorised. The float's bits are mapped to integers of the same order and the index
    replaces the lowest mantissa bits, so near-ties (within ~2^-16 relative) go to the lower index.
    """
    bits = 64 if x.dtype == jnp.float64 else 32
    itype = jnp.int64 if bits == 64 else jnp.int32
    key = jax.lax.bitcast_convert_type(x.astype(jnp.float64 if bits == 64 else jnp.float32), itype)
    key = jnp.where(key < 0, key ^ jnp.asarray(2 ** (bits - 1) - 1, itype), key)
    width = max(1, (x.shape[0] - 1).bit_length())
    low = jnp.asarray((1 << width) - 1, itype)
    key = (key & ~low) | jnp.arange(x.shape[0], dtype=itype)
    flat = (jnp.min(key) & low).astype(jnp.int32)
    return x[flat], flat
