"""The laser controller's control law: a frame's weeds -> per gimbal, the order and servo angles.

One pure JAX function of the shared models, compiled ahead of time per bucket of weed counts
(:func:`wdopt.plan.planner.bucket_size`: 8, 16, 32, 48, 64 ...) at the controller's start-up, so a
stop makes one compiled call:

1. reachability per gimbal (:func:`wdopt.models.gimbal.is_reachable`) and the split of
   :func:`wdopt.plan.planner.split_by_position` (each weed to the nearest gimbal centre among those
   that reach it; -1: none);
2. per gimbal, its weeds moved to the front (stable) and ordered by the planner's method
   (``segmentation`` with the best segment size, ``follow-x`` or ``random``, the functions of
   :mod:`wdopt.plan.ordering` with the arguments :func:`wdopt.plan.planner.order_targets` gives
   them: the same order, tested);
3. angles: :func:`~wdopt.models.gimbal.angles_from_ground` snapped to the servo step
   (:func:`~wdopt.models.gimbal.quantize_angles`, ``round``: where a position servo settles), the
   point those angles aim at (:func:`~wdopt.models.gimbal.ground_from_angles`) and whether it lies
   inside the gimbal's coverage area within ``tolerance_m`` of the weed (the interlock's "aim is a
   planned target inside the coverage area"); the route's move and dwell time
   (:func:`wdopt.models.path_cost.route_time_s`).

Padding rows (index >= n_valid) are never assigned. The host side (:class:`PlanLaw`) pads, calls,
and returns numpy arrays; non-finite angles are the caller's ``model`` fault.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from wdopt.models.gimbal import (
    Gimbal,
    angles_from_ground,
    ground_from_angles,
    is_reachable,
    quantize_angles,
)
from wdopt.models.path_cost import route_angle_rad, route_time_s
from wdopt.plan import ordering
from wdopt.plan.planner import Settings, bucket_size
from wdopt.runtime.controllers._laser_book import METHODS


@dataclass(frozen=True)
class FramePlan:
    """One stop's plan, numpy.

    Attributes:
        owner: (n,) gimbal index of each weed, -1 where no gimbal reaches it.
        orders: per gimbal, the weed indices in visiting order.
        angles_rad: per gimbal, (k, 2) quantised [alpha, theta] in visiting order.
        aim_m: per gimbal, (k, 2) machine (x, y) the quantised angles aim at.
        aim_ok: per gimbal, (k,) aim inside the coverage area and within the tolerance.
        route_angle_rad, route_s: per gimbal, the route's angle and time (moves + dwell).
        finite: per gimbal, whether every output of that gimbal is finite.
    """

    owner: np.ndarray
    orders: tuple[np.ndarray, ...]
    angles_rad: tuple[np.ndarray, ...]
    aim_m: tuple[np.ndarray, ...]
    aim_ok: tuple[np.ndarray, ...]
    route_angle_rad: np.ndarray
    route_s: np.ndarray
    finite: np.ndarray


def _owner(gimbals: tuple[Gimbal, ...], targets: jax.Array, valid: jax.Array) -> jax.Array:
    """split_by_position in JAX: nearest gimbal centre among those that reach (-1: none)."""
    reach = jnp.stack([is_reachable(g, targets) for g in gimbals]) & valid[None, :]
    centres = jnp.stack([jnp.stack([g.x_m, g.y_m]) for g in gimbals]).astype(targets.dtype)
    dist = jnp.linalg.norm(targets[None, :, :] - centres[:, None, :], axis=-1)
    dist = jnp.where(reach, dist, jnp.inf)
    return jnp.where(reach.any(axis=0), jnp.argmin(dist, axis=0), -1).astype(jnp.int32)


def _order(
    g: Gimbal, t: jax.Array, n: jax.Array, dwell_s: jax.Array, method: str, s: Settings
) -> jax.Array:
    """The planner's order of the first n rows of t (planner._order_padded, same arguments)."""
    if method == "follow-x":
        return ordering.follow_axis_order(t, axis=s.split_axis, n_valid=n)
    if method == "random":
        order, _ = ordering.best_random_order(
            g, t, jax.random.PRNGKey(s.seed), tries=s.tries, objective=s.objective,
            model=s.model, dwell_s=dwell_s, n_valid=n,
        )  # fmt: skip
        return order
    _, order, _ = ordering.select_segment_size(
        g, t, split_axis=s.split_axis, direction=s.direction, size_is=s.size_is,
        objective=s.objective, model=s.model, dwell_s=dwell_s, n_valid=n,
    )  # fmt: skip
    return order


def plan_frame(
    gimbals: tuple[Gimbal, ...],
    targets_m: jax.Array,
    n_valid: jax.Array,
    dwell_s: jax.Array,
    tolerance_m: jax.Array,
    *,
    method: str,
    settings: Settings,
) -> tuple[jax.Array, ...]:
    """The control law (module docstring) on a padded frame of weeds.

    Args:
        gimbals: the rig's gimbals (static count).
        targets_m: (B, 2) weeds, machine frame, metres; rows >= n_valid are padding.
        n_valid: number of real rows.
        dwell_s: laser dwell per weed, s.
        tolerance_m: largest distance between a weed and where its quantised angles aim, m.
        method, settings: ordering (static).

    Returns:
        owner (B,), orders (G, B), counts (G,), angles (G, B, 2), aim (G, B, 2), aim_ok (G, B),
        route angle (G,), route time (G,), finite (G,); gimbal i's first counts[i] entries are
        its plan, and finite[i] says whether all of them (and its route time) are finite.
    """
    b = targets_m.shape[0]
    valid = jnp.arange(b) < n_valid
    owner = _owner(gimbals, targets_m, valid)
    outs: list[tuple[jax.Array, ...]] = []
    for i, g in enumerate(gimbals):
        own = owner == i
        count = jnp.sum(own).astype(jnp.int32)
        front = jnp.argsort(~own, stable=True)  # own weeds first, in frame order
        local = front[_order(g, targets_m[front], count, dwell_s, method, settings)]
        in_plan = jnp.arange(b) < count
        points = targets_m[local]
        angles = quantize_angles(g, angles_from_ground(g, points, model=settings.model),
                                 mode="round")  # fmt: skip
        aim = ground_from_angles(g, angles, model=settings.model)
        near = jnp.linalg.norm(aim - points, axis=-1) <= tolerance_m
        aim_ok = in_plan & is_reachable(g, aim) & near
        # The route over the plan's own rows (the order is local: rows of targets_m[local]).
        absent = ~in_plan
        route = jnp.arange(b)
        angle = route_angle_rad(g, points, route, model=settings.model, absent=absent)
        time = route_time_s(g, points, route, dwell_s=dwell_s, model=settings.model,
                            absent=absent)  # fmt: skip
        values = jnp.isfinite(angles).all(axis=-1) & jnp.isfinite(aim).all(axis=-1)
        finite = jnp.all(values | ~in_plan) & jnp.isfinite(time)
        outs.append((local.astype(jnp.int32), count, angles, aim, aim_ok, angle, time, finite))
    return (owner, *(jnp.stack(x) for x in zip(*outs, strict=True)))


class PlanLaw:
    """:func:`plan_frame` compiled ahead of time for every bucket up to ``capacity``.

    The compiled programs are kept for the process, keyed by the gimbals, method, settings and
    bucket, so a second controller of the same rig (a replay, the next test) does not trace
    them again.

    Args:
        gimbals: the rig's gimbals.
        dwell_s: laser dwell per weed, s.
        tolerance_m: aim tolerance (see :func:`plan_frame`), m.
        capacity: most weeds planned per call (the caller plans more in batches).
        method: ordering method, one of :data:`~._laser_book.METHODS`.
        settings: the planner's settings.

    Attributes:
        buckets: the compiled sizes.
    """

    def __init__(
        self,
        gimbals: tuple[Gimbal, ...],
        *,
        dwell_s: float,
        tolerance_m: float,
        capacity: int,
        method: str,
        settings: Settings,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"laser controller: method must be one of {list(METHODS)}, "
                             f"got {method!r}")  # fmt: skip
        if capacity < 1:
            raise ValueError(f"laser controller: capacity must be >= 1 weeds, got {capacity}")
        self.capacity = capacity
        dtype = jnp.asarray(0.0).dtype
        self._dwell = np.asarray(dwell_s, dtype)
        self._tol = np.asarray(tolerance_m, dtype)
        sizes: list[int] = []
        n = 1
        while not sizes or sizes[-1] < capacity:
            sizes.append(bucket_size(n))
            n = sizes[-1] + 1
        self.buckets = tuple(sizes)
        self._buffers = {size: np.zeros((size, 2), dtype) for size in sizes}
        key = (tuple(_key(g) for g in gimbals), method, settings, dtype.name)
        self._compiled = {}
        for size in sizes:
            exe = _COMPILED.get((*key, size))
            if exe is None:
                exe = _compile(gimbals, method, settings, self._buffers[size], self._dwell,
                               self._tol)  # fmt: skip
                _COMPILED[(*key, size)] = exe
            self._compiled[size] = exe

    def __call__(self, targets_m: np.ndarray) -> FramePlan:
        """Plan weeds (n, 2), machine frame, n <= capacity."""
        n = len(targets_m)
        if n > self.capacity:
            raise ValueError(f"laser controller: {n} weeds exceed the plan capacity "
                             f"{self.capacity}")  # fmt: skip
        size = next(s for s in self.buckets if s >= max(n, 1))
        buf = self._buffers[size]
        buf[:n] = targets_m
        buf[n:] = 0.0
        out = self._compiled[size](buf, np.int32(n), self._dwell, self._tol)
        owner, orders, counts, angles, aim, aim_ok, angle, time, finite = jax.device_get(out)
        k = range(len(counts))
        return FramePlan(
            owner=owner[:n],
            orders=tuple(orders[i, : counts[i]] for i in k),
            angles_rad=tuple(angles[i, : counts[i]] for i in k),
            aim_m=tuple(aim[i, : counts[i]] for i in k),
            aim_ok=tuple(aim_ok[i, : counts[i]] for i in k),
            route_angle_rad=angle,
            route_s=time,
            finite=finite,
        )


_COMPILED: dict[tuple[Any, ...], Any] = {}


def _compile(gimbals: tuple[Gimbal, ...], method: str, settings: Settings, targets: np.ndarray,
             dwell: np.ndarray, tol: np.ndarray) -> Any:  # fmt: skip
    """``jax.jit(law).lower(...).compile()`` for one bucket; the rig's gimbals are constants of
    the program (fewer arguments per call)."""

    def law(targets: jax.Array, n: jax.Array, dwell: jax.Array,
            tol: jax.Array) -> tuple[jax.Array, ...]:  # fmt: skip
        return plan_frame(gimbals, targets, n, dwell, tol, method=method, settings=settings)

    return jax.jit(law).lower(targets, np.int32(0), dwell, tol).compile()


def _key(g: Gimbal) -> tuple[Any, ...]:
    leaves, treedef = jax.tree.flatten(g)
    return treedef, tuple(tuple(np.asarray(leaf, float).ravel().tolist()) for leaf in leaves)
