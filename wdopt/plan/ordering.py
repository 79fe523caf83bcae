"""Target ordering for one gimbal: the three fast methods of Xiong et al. 2017, sec. 3.1.

* ``random``: the best of many random orders (the paper: 100).
* ``follow``: targets sorted along one ground axis (the paper's "follow x-axis").
* ``segmentation``: targets split along one axis into blocks of k, the remainder joining the last
  block; inside each block ordered along the other axis, so the path sweeps strips.

Two things the paper leaves open are options here. ``split_axis``: which machine axis is the paper's
"x" (the image x axis is its long side; on our rigs it runs across the machine, machine y).
``direction``: what "re-sorted (neither ascend nor descend)" means: ``"alternate"`` reverses every
other block (a boustrophedon), ``"same"`` sorts every block the same way (the "Z" of Fig. 9c).
``size_is`` reads "segmentation size" either as targets per block (the paper's definition) or as
the number of blocks. ``studies/xiong2017_path_planning`` measures which readings reproduce the
paper.

All functions are pure JAX, jit- and vmap-safe for a fixed target count; segment sizes may be
traced, so every size is evaluated in one compiled call (:func:`select_segment_size`).
"""

from __future__ import annotations

from typing import Literal

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from wdopt.models.gimbal import Gimbal, Model
from wdopt.models.path_cost import route_angle_rad, route_time_s

Axis = Literal["x", "y"]
Direction = Literal["alternate", "same"]
SizeIs = Literal["targets", "blocks"]
Objective = Literal["angle", "time"]

_AXES = {"x": 0, "y": 1}


def _axis(name: Axis) -> int:
    if name not in _AXES:
        raise ValueError(f"split axis must be 'x' or 'y', got {name!r}")
    return _AXES[name]


def follow_axis_order(
    targets_m: ArrayLike, *, axis: Axis = "y", n_valid: ArrayLike | None = None
) -> Array:
    """Return the order (n,) that visits targets (n, 2) sorted ascending along one axis.

    With ``n_valid`` the padding rows come last.
    """
    t = jnp.asarray(targets_m)
    return jnp.argsort(_split_key(t, _axis(axis), _valid_count(t, n_valid)), stable=True)


def _valid_count(targets: Array, n_valid: ArrayLike | None) -> Array:
    return jnp.asarray(targets.shape[0] if n_valid is None else n_valid, dtype=jnp.int32)


def _split_key(targets: Array, axis: int, n_valid: Array) -> Array:
    # Padding (index >= n_valid) ranks after every real target.
    is_pad = jnp.arange(targets.shape[0]) >= n_valid
    return jnp.where(is_pad, jnp.inf, targets[:, axis])


def segment_blocks(
    targets_m: ArrayLike,
    size: ArrayLike,
    *,
    split_axis: Axis = "y",
    size_is: SizeIs = "targets",
    n_valid: ArrayLike | None = None,
) -> Array:
    """Return each target's block index (n,) for a segmentation of the given size.

    Targets are ranked along ``split_axis``; with ``size_is="targets"`` blocks hold ``size`` targets
    each and there are max(n // size, 1) of them, the remainder joining the last block (Xiong sec.
    3.1.1). With ``size_is="blocks"`` there are ``size`` blocks of n // size targets, the remainder
    again joining the last. ``n_valid`` (may be traced) marks the first n_valid rows as the real
    targets of a padded array; padding joins the last block and sorts after it.
    """
    t = jnp.asarray(targets_m)
    n = _valid_count(t, n_valid)
    size = jnp.clip(jnp.asarray(size, dtype=jnp.int32), 1, n)
    if size_is == "targets":
        per_block, count = size, jnp.maximum(n // size, 1)
    elif size_is == "blocks":
        per_block, count = jnp.maximum(n // size, 1), size
    else:
        raise ValueError(f"size_is must be 'targets' or 'blocks', got {size_is!r}")
    key = _split_key(t, _axis(split_axis), n)
    rank = jnp.argsort(jnp.argsort(key, stable=True), stable=True)
    return jnp.minimum(rank // per_block, count - 1)


def segmentation_order(
    targets_m: ArrayLike,
    size: ArrayLike,
    *,
    split_axis: Axis = "y",
    direction: Direction = "alternate",
    size_is: SizeIs = "targets",
    n_valid: ArrayLike | None = None,
) -> Array:
    """Return the segmentation order (n,) of targets (n, 2) for one segment size (may be traced).

    With ``n_valid`` the padding rows come last in the order.
    """
    t = jnp.asarray(targets_m)
    n = _valid_count(t, n_valid)
    block = segment_blocks(t, size, split_axis=split_axis, size_is=size_is, n_valid=n)
    inner = t[:, 1 - _axis(split_axis)]
    if direction == "alternate":
        inner = jnp.where(block % 2 == 1, -inner, inner)
    elif direction != "same":
        raise ValueError(f"direction must be 'alternate' or 'same', got {direction!r}")
    inner = jnp.where(jnp.arange(t.shape[0]) >= n, jnp.inf, inner)
    return jnp.lexsort((inner, block))


def _objective(
    g: Gimbal,
    targets: Array,
    order: Array,
    *,
    objective: Objective,
    model: Model,
    dwell_s: ArrayLike,
    n_valid: Array,
) -> Array:
    absent = jnp.arange(targets.shape[0]) >= n_valid
    if objective == "angle":
        return route_angle_rad(g, targets, order, model=model, absent=absent)
    if objective == "time":
        return route_time_s(g, targets, order, dwell_s=dwell_s, model=model, absent=absent)
    raise ValueError(f"objective must be 'angle' or 'time', got {objective!r}")


def best_random_order(
    g: Gimbal,
    targets_m: ArrayLike,
    key: Array,
    *,
    tries: int = 100,
    objective: Objective = "angle",
    model: Model = "exact",
    dwell_s: ArrayLike = 0.0,
    n_valid: ArrayLike | None = None,
) -> tuple[Array, Array]:
    """Return the best of ``tries`` random orders (Xiong: 100) and its objective value.

    With ``n_valid`` the random orders permute the real targets only; padding comes last.
    """
    t = jnp.asarray(targets_m)
    n = _valid_count(t, n_valid)
    is_pad = jnp.arange(t.shape[0]) >= n

    def draw(k: Array) -> Array:
        # Random keys for the real rows, +inf for padding: argsort is a uniform permutation.
        u = jnp.where(is_pad, jnp.inf, jax.random.uniform(k, (t.shape[0],)))
        return jnp.argsort(u)

    orders = jax.vmap(draw)(jax.random.split(key, tries))
    values = jax.vmap(
        lambda o: _objective(g, t, o, objective=objective, model=model, dwell_s=dwell_s, n_valid=n)
    )(orders)
    best = jnp.argmin(values)
    return orders[best], values[best]


def select_segment_size(
    g: Gimbal,
    targets_m: ArrayLike,
    *,
    split_axis: Axis = "y",
    direction: Direction = "alternate",
    size_is: SizeIs = "targets",
    objective: Objective = "angle",
    model: Model = "exact",
    dwell_s: ArrayLike = 0.0,
    n_valid: ArrayLike | None = None,
) -> tuple[Array, Array, Array]:
    """Evaluate every segment size 1..n at once (vmap) and return the best.

    Returns:
        (best size, its order (n,), the objective of every size (n,), index i for size i + 1).
        Ties go to the smallest size; with ``n_valid`` sizes above it score +inf.
    """
    t = jnp.asarray(targets_m)
    n = _valid_count(t, n_valid)
    sizes = jnp.arange(1, t.shape[0] + 1)

    def evaluate(size: Array) -> tuple[Array, Array]:
        order = segmentation_order(
            t, size, split_axis=split_axis, direction=direction, size_is=size_is, n_valid=n
        )
        value = _objective(
            g, t, order, objective=objective, model=model, dwell_s=dwell_s, n_valid=n
        )
        return order, jnp.where(size <= n, value, jnp.inf)

    orders, values = jax.vmap(evaluate)(sizes)
    best = jnp.argmin(values)
    return sizes[best], orders[best], values


def fit_line(x: ArrayLike, y: ArrayLike) -> tuple[float, float, float]:
    """Return the least-squares line y = a x + b through points and its R^2 (for best-size fits)."""
    xa, ya = jnp.asarray(x, dtype=float), jnp.asarray(y, dtype=float)
    a, b = jnp.polyfit(xa, ya, 1)
    resid = ya - (a * xa + b)
    r2 = 1.0 - jnp.sum(resid**2) / jnp.sum((ya - jnp.mean(ya)) ** 2)
    return float(a), float(b), float(r2)
