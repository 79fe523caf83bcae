"""Batched AL solves without lock-step: one compiled loop of single solves over a padded chunk.

``jax.vmap`` of the AL solve runs every member's outer and inner ``while_loop`` until the slowest
member of the batch has converged (a batched loop predicate turns each iteration into a select
over all members), so a batch with a spread of iteration counts pays the maximum for everyone:
1.4-3x slower per solve than single solves on the seed problems. Here a chunk is instead solved
by a ``lax.fori_loop`` whose trip count is the chunk's real size, each iteration one unbatched
solve written into fixed-size output buffers:

* every member runs exactly its own iterations (bit-for-bit the single solve's arithmetic);
* the compiled program has one shape, the chunk capacity, so any batch size B >= 1 reuses it:
  B <= capacity runs once with the tail unused (never computed, the trip count is B), larger
  batches run in chunks of the capacity, so memory is flat in B beyond one chunk;
* one compile per (problem, settings, capacity), however many chunks of whatever sizes follow.

The alternative measured in ``benchmarks/bench_solve_batch.py`` (vmapped lock-step, with and
without active-set compaction) is described in ``benchmarks/README.md``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

# Outputs of the AL core that a batch returns (the rest, history and multipliers, stay per solve).
_KEEP = ("x", "f", "status", "outer", "steps", "viol")


def chunked_core(core: Callable[..., dict[str, Any]], capacity: int) -> Callable[..., Any]:
    """Return ``run(x0s, params, count) -> dict`` solving members ``0..count-1`` one by one.

    Args:
        core: the single-problem solve ``core(x0, params) -> dict`` (``al.make_core``).
        capacity: the padded chunk length every argument has along axis 0.

    Returns:
        A jittable function of ``x0s`` (capacity, n), ``params`` (name -> (capacity,)) and
        ``count`` (a traced int <= capacity); its outputs have leading axis ``capacity``, rows
        at and past ``count`` left at zero.
    """

    def run(x0s: jax.Array, params: Mapping[str, jax.Array], count: jax.Array) -> dict[str, Any]:
        shapes = jax.eval_shape(core, x0s[0], {k: v[0] for k, v in params.items()})
        bufs = {k: jnp.zeros((capacity, *shapes[k].shape), shapes[k].dtype) for k in _KEEP}

        def body(i: jax.Array, acc: dict[str, Any]) -> dict[str, Any]:
            # Barriers keep XLA from fusing the slicing into the solve (and the solve into the
            # writes): the solve compiles as it does alone, so its rounding, and so its iterates,
            # are the single solve's.
            x0, p = jax.lax.optimization_barrier((x0s[i], {k: v[i] for k, v in params.items()}))
            out = jax.lax.optimization_barrier(core(x0, p))
            return {k: acc[k].at[i].set(out[k]) for k in _KEEP}

        return jax.lax.fori_loop(0, count, body, bufs)

    return run


def batch_inputs(
    base: Mapping[str, jax.Array],
    params: Mapping[str, Any],
    x0: np.ndarray,
    what: str,
) -> tuple[int, dict[str, np.ndarray], np.ndarray]:
    """Validate a batch and return (B, name -> (B,) float values, (B, n) starts).

    Raises:
        ValueError: naming the parameter (or ``x0_si``) whose length or shape is wrong.
    """
    unknown = set(params) - set(base)
    if unknown:
        raise ValueError(f"{what}: unknown parameter(s) {sorted(unknown)}; known: {sorted(base)}")
    sizes = {}
    for k, v in params.items():
        arr = np.asarray(v, dtype=float)
        if arr.ndim != 1:
            raise ValueError(f"{what}: parameter {k!r} must be a 1-D batch, got shape {arr.shape}")
        sizes[k] = arr.shape[0]
    lengths = set(sizes.values())
    if len(lengths) > 1:
        raise ValueError(f"{what}: parameter batches differ in length: {sizes}")
    x0 = np.asarray(x0, dtype=float)
    b = next(iter(lengths)) if lengths else (x0.shape[0] if x0.ndim == 2 else 1)
    if b < 1:
        raise ValueError(f"{what}: empty batch (B = {b}); give at least one member")
    n = x0.shape[-1]
    if x0.ndim == 1:
        x0s = np.broadcast_to(x0, (b, n))
    elif x0.shape[0] == b:
        x0s = x0
    else:
        raise ValueError(f"{what}: x0_si has shape {x0.shape}; expected ({n},) or ({b}, {n})")
    values = {
        k: np.asarray(params[k], dtype=float) if k in params else np.full(b, float(v))
        for k, v in base.items()
    }
    return b, values, x0s


def run_singles(
    exe: Callable[..., Any], b: int, values: Mapping[str, np.ndarray], x0s: np.ndarray
) -> dict[str, np.ndarray]:
    """Call the compiled single solve once per member (the exact path: ``al.solve``'s program).

    Returns:
        name -> (b, ...) numpy arrays of the kept outputs.
    """
    rows = []
    for i in range(b):
        p = {k: jnp.asarray(v[i]) for k, v in values.items()}
        rows.append(exe(jnp.asarray(x0s[i]), p))
    return {k: np.stack([np.asarray(r[k]) for r in rows]) for k in _KEEP}


def run_chunks(
    exe: Callable[..., Any],
    capacity: int,
    b: int,
    values: Mapping[str, np.ndarray],
    x0s: np.ndarray,
) -> dict[str, np.ndarray]:
    """Run the compiled chunk solve over ``b`` members in chunks of ``capacity``.

    Returns:
        name -> (b, ...) numpy arrays of the kept outputs.
    """
    parts: dict[str, list[np.ndarray]] = {k: [] for k in _KEEP}
    for start in range(0, b, capacity):
        m = min(capacity, b - start)
        pad = capacity - m

        def padded(a: np.ndarray, start: int = start, m: int = m, pad: int = pad) -> jax.Array:
            piece = a[start : start + m]
            if pad:  # repeat the first member: never solved (the trip count is m)
                piece = np.concatenate([piece, np.repeat(piece[:1], pad, axis=0)])
            return jnp.asarray(piece)

        out = exe(padded(x0s), {k: padded(v) for k, v in values.items()}, jnp.asarray(m))
        for k in _KEEP:
            parts[k].append(np.asarray(out[k])[:m])
    return {k: np.concatenate(v) for k, v in parts.items()}
