"""Plan a laser frame: order the targets of each gimbal, and split targets between gimbals.

The runtime plans every image frame, so each method is compiled once per *bucket* of target counts
(8, 16, 32, 48, ...): a frame's targets are padded to the bucket with ``n_valid`` marking the real
ones (segmentation, follow, random) or with zero-cost twins of a real target (``best``), and the
padding is dropped from the result. Costs and times come from :mod:`wdopt.models.path_cost`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np

from wdopt._numeric import scalar
from wdopt.models.gimbal import Gimbal, Model, angles_from_ground, is_reachable
from wdopt.models.path_cost import (
    move_cost_matrix_rad,
    move_time_matrix_s,
    route_angle_rad,
    route_time_s,
)
from wdopt.plan import local_search, ordering

Method = Literal["random", "follow-x", "segmentation", "best"]
METHODS: tuple[str, ...] = ("random", "follow-x", "segmentation", "best")
# Perturbation rounds of "best": see benchmarks/bench_best_tour.py for the time/gap trade-off.
DEFAULT_KICKS = 300


@dataclass(frozen=True)
class Settings:
    """How to order targets.

    Attributes:
        split_axis: machine axis the paper's "x" stands for (follow-x and segmentation split on it).
        direction: segmentation block direction, "alternate" or "same".
        size_is: segmentation size as "targets" per block or number of "blocks".
        objective: minimise route "angle" or total "time" (travel with acceleration + dwell).
        model: gimbal kinematics, "exact" or the paper's "separable".
        tries: random orders drawn by the "random" method (the paper: 100).
        kicks: perturbation rounds of the "best" local search.
        seed: PRNG seed ("random", "best").
    """

    split_axis: ordering.Axis = "y"
    direction: ordering.Direction = "alternate"
    size_is: ordering.SizeIs = "targets"
    objective: ordering.Objective = "angle"
    model: Model = "exact"
    tries: int = 100
    kicks: int = DEFAULT_KICKS
    seed: int = 0


def bucket_size(n: int) -> int:
    """Return the padded size a frame of n targets is compiled for: 8, then multiples of 16.

    Fine buckets keep ``best``'s search close to the real n (its time grows with the node count);
    a frame compiles at most once per bucket.
    """
    return 8 if n <= 8 else 16 * -(-n // 16)


_STATIC = ("method", "split_axis", "direction", "size_is", "objective", "model", "tries", "kicks")


@functools.partial(jax.jit, static_argnames=_STATIC)
def _order_padded(
    g: Gimbal,
    targets: jax.Array,
    n_valid: jax.Array,
    dwell_s: jax.Array,
    key: jax.Array,
    *,
    method: str,
    split_axis: ordering.Axis,
    direction: ordering.Direction,
    size_is: ordering.SizeIs,
    objective: ordering.Objective,
    model: Model,
    tries: int,
    kicks: int,
) -> tuple[jax.Array, jax.Array]:
    """Order padded targets; returns (order with padding last, segment size or 0)."""
    zero = jnp.zeros((), jnp.int32)
    if method == "follow-x":
        return ordering.follow_axis_order(targets, axis=split_axis, n_valid=n_valid), zero
    if method == "random":
        order, _ = ordering.best_random_order(
            g, targets, key, tries=tries, objective=objective, model=model, dwell_s=dwell_s,
            n_valid=n_valid,
        )  # fmt: skip
        return order, zero
    if method == "segmentation":
        size, order, _ = ordering.select_segment_size(
            g, targets, split_axis=split_axis, direction=direction, size_is=size_is,
            objective=objective, model=model, dwell_s=dwell_s, n_valid=n_valid,
        )  # fmt: skip
        return order, size.astype(jnp.int32)
    # The local search's start matters little after its kicks: use one segmentation with the
    # block count of our fit of the best one (studies/xiong2017_path_planning) instead of a search.
    blocks = jnp.clip(jnp.round(0.0437 * n_valid + 3.24), 1, n_valid).astype(jnp.int32)
    order = ordering.segmentation_order(
        targets, blocks, split_axis=split_axis, direction=direction, size_is="blocks",
        n_valid=n_valid,
    )  # fmt: skip
    # best: local search from the segmentation order. Padding rows are twins of the last real
    # target (zero cost to it), which an optimal open path visits next to it at no cost.
    if objective == "angle":
        cost = move_cost_matrix_rad(g, targets, model=model)
    else:
        cost = move_time_matrix_s(g, targets, model=model)
    # segmentation_order is a permutation by construction: no run-time check (a host callback,
    # which would keep this program out of the persistent compilation cache).
    better, _ = local_search.solve_open_path(cost, order, key, kicks=kicks, check=False)
    return better, zero


def order_targets(
    g: Gimbal, targets_m: np.ndarray, method: str, settings: Settings, *, dwell_s: float = 0.0
) -> tuple[np.ndarray, int | None]:
    """Return the visiting order (n,) of targets (n, 2) for one gimbal, and the segment size.

    Raises:
        ValueError: unknown method.
    """
    if method not in METHODS:
        raise ValueError(f"unknown ordering method {method!r}; choose one of {list(METHODS)}")
    n = len(targets_m)
    if n == 0:
        return np.zeros(0, dtype=int), None
    b = bucket_size(n)
    padded = np.concatenate([targets_m, np.repeat(targets_m[-1:], b - n, axis=0)])
    order, size = _order_padded(
        g,
        jnp.asarray(padded),
        jnp.asarray(n, jnp.int32),
        jnp.asarray(dwell_s, float),
        jax.random.PRNGKey(settings.seed),
        method=method,
        split_axis=settings.split_axis,
        direction=settings.direction,
        size_is=settings.size_is,
        objective=settings.objective,
        model=settings.model,
        tries=settings.tries,
        kicks=settings.kicks,
    )
    order_np = np.asarray(order)
    if method == "best":
        # A twin stands for the last real target: keep each real target at its first visit.
        order_np = np.where(order_np >= n, n - 1, order_np)
        _, first = np.unique(order_np, return_index=True)
        order_np = order_np[np.sort(first)]
    else:
        order_np = order_np[order_np < n]
    return order_np, (int(size) if method == "segmentation" else None)


@dataclass(frozen=True)
class GimbalPlan:
    """The plan of one gimbal: which targets, in what order, and how long it takes."""

    name: str
    order: np.ndarray  # indices into the frame's targets, in visiting order
    angles_rad: np.ndarray  # (len(order), 2) [alpha, theta] of those targets, visiting order
    route_angle_rad: float
    travel_s: float
    dwell_s: float
    segment_size: int | None = None

    @property
    def total_s(self) -> float:
        return self.travel_s + self.dwell_s


@dataclass(frozen=True)
class Plan:
    """A frame's plan over one or more gimbals."""

    method: str
    targets_m: np.ndarray
    gimbals: tuple[GimbalPlan, ...]
    unreachable: tuple[int, ...] = ()
    naive_makespan_s: float | None = None
    settings: Settings = field(default_factory=Settings)

    @property
    def makespan_s(self) -> float:
        return max((g.total_s for g in self.gimbals), default=0.0)

    def to_json(self) -> dict[str, Any]:
        """Return the plan as JSON-ready data (SI, angles in degrees as the CLI promises)."""
        angles = np.full((len(self.targets_m), 2), np.nan)
        for gp in self.gimbals:
            angles[gp.order] = gp.angles_rad
        out: dict[str, Any] = {
            "method": self.method,
            "targets_m": self.targets_m.tolist(),
            "gimbals": [gp.name for gp in self.gimbals],
            "angles_deg": [
                None if np.isnan(a).any() else np.degrees(a).tolist() for a in angles
            ],
            "order": [gp.order.tolist() for gp in self.gimbals],
            "route_angle_deg": [math.degrees(gp.route_angle_rad) for gp in self.gimbals],
            "travel_s": [gp.travel_s for gp in self.gimbals],
            "dwell_s": [gp.dwell_s for gp in self.gimbals],
            "total_s": {"per_gimbal": [gp.total_s for gp in self.gimbals],
                        "makespan": self.makespan_s},
            "unreachable": list(self.unreachable),
        }  # fmt: skip
        if self.method == "segmentation":
            out["segment_size"] = [gp.segment_size for gp in self.gimbals]
        if self.naive_makespan_s is not None:
            out["naive_makespan_s"] = self.naive_makespan_s
        return out


@functools.partial(jax.jit, static_argnames=("model",))
def _costs_padded(
    g: Gimbal,
    targets: jax.Array,
    order: jax.Array,
    n_valid: jax.Array,
    dwell_s: jax.Array,
    *,
    model: Model,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Route angle, route time and visiting-order angles of a padded frame (padding last)."""
    absent = jnp.arange(targets.shape[0]) >= n_valid
    angle = route_angle_rad(g, targets, order, model=model, absent=absent)
    total = route_time_s(g, targets, order, dwell_s=dwell_s, model=model, absent=absent)
    return angle, total, angles_from_ground(g, targets[order], model=model)


def plan_gimbal(
    g: Gimbal,
    name: str,
    targets_m: np.ndarray,
    indices: np.ndarray,
    method: str,
    settings: Settings,
    *,
    dwell_s: float,
) -> GimbalPlan:
    """Order and cost the targets ``indices`` of a frame for one gimbal."""
    own = targets_m[indices]
    order, size = order_targets(g, own, method, settings, dwell_s=dwell_s)
    n = len(order)
    if n == 0:
        return GimbalPlan(name, np.zeros(0, int), np.zeros((0, 2)), 0.0, 0.0, 0.0, size)
    b = bucket_size(n)
    padded = np.concatenate([own, np.repeat(own[-1:], b - n, axis=0)])
    full_order = np.concatenate([order, np.arange(n, b)])
    angle, total, angles = _costs_padded(
        g, jnp.asarray(padded), jnp.asarray(full_order), jnp.asarray(n, jnp.int32),
        jnp.asarray(dwell_s, float), model=settings.model,
    )  # fmt: skip
    dwell_total = dwell_s * n
    return GimbalPlan(name, indices[order], np.asarray(angles)[:n], float(angle),
                      float(total) - dwell_total, dwell_total, size)  # fmt: skip


# One compiled program per target count, instead of one per eager comparison.
_is_reachable = jax.jit(is_reachable)


def reach_matrix(gimbals: list[Gimbal], targets_m: np.ndarray) -> np.ndarray:
    """Return (G, n) booleans: which gimbal can reach which target."""
    pts = jnp.asarray(targets_m)
    return np.stack([np.asarray(_is_reachable(g, pts)) for g in gimbals])


def split_by_position(gimbals: list[Gimbal], targets_m: np.ndarray) -> np.ndarray:
    """Assign each target to the nearest gimbal centre among those that reach it (-1: none)."""
    reach = reach_matrix(gimbals, targets_m)
    centres = np.array([[scalar(g.x_m), scalar(g.y_m)] for g in gimbals])
    dist = np.linalg.norm(targets_m[None, :, :] - centres[:, None, :], axis=-1)
    dist = np.where(reach, dist, np.inf)
    owner = np.argmin(dist, axis=0)
    return np.where(reach.any(axis=0), owner, -1)
