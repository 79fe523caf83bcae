"""Split a frame's targets between gimbals that treat in parallel, minimising the makespan.

Xiong et al. 2017 (sec. 2.2) allocate the centroids to the two gimbals and treat in parallel; the
frame is done when the slower gimbal is. Here the makespan is max over gimbals of (travel + dwell).
The naive split gives every target to the nearest gimbal centre that reaches it; the makespan split
then moves targets that another gimbal also reaches away from the slowest gimbal while the
estimated makespan (cheapest insertion / removal of the move costs) falls, re-planning both gimbals
after each move and keeping it only if the re-planned makespan really fell.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from wdopt.models.gimbal import Gimbal, Model
from wdopt.models.path_cost import move_time_matrix_s
from wdopt.plan.planner import GimbalPlan, Plan, Settings, bucket_size, plan_gimbal, reach_matrix
from wdopt.plan.planner import split_by_position as split_by_position


@functools.partial(jax.jit, static_argnames=("model",))
def _time_matrix(g: Gimbal, pts: jax.Array, *, model: Model) -> jax.Array:
    return move_time_matrix_s(g, pts, model=model)


def _times(g: Gimbal, pts: np.ndarray, model: Model) -> np.ndarray:
    """Move-time matrix (n, n) of a frame, compiled per bucket of target counts."""
    n = len(pts)
    if n == 0:
        return np.zeros((0, 0))
    padded = np.concatenate([pts, np.repeat(pts[-1:], bucket_size(n) - n, axis=0)])
    return np.asarray(_time_matrix(g, jnp.asarray(padded), model=model))[:n, :n]


def _removal_saving(times: np.ndarray, order: np.ndarray, pos: int) -> float:
    """Travel time saved by dropping the target at position pos of an open path."""
    n = len(order)
    c = order[pos]
    prev = order[pos - 1] if pos > 0 else None
    nxt = order[pos + 1] if pos + 1 < n else None
    saved = (times[prev, c] if prev is not None else 0.0) + (times[c, nxt] if nxt is not None
                                                               else 0.0)  # fmt: skip
    if prev is not None and nxt is not None:
        saved -= times[prev, nxt]
    return float(saved)


def _insertion_cost(times: np.ndarray, order: np.ndarray, c: int) -> float:
    """Cheapest extra travel time of inserting node c into an open path (ends included)."""
    if len(order) == 0:
        return 0.0
    ends = min(times[c, order[0]], times[order[-1], c])
    if len(order) == 1:
        return float(ends)
    a, b = order[:-1], order[1:]
    middle = np.min(times[a, c] + times[c, b] - times[a, b])
    return float(min(ends, middle))


def allocate(
    gimbals: list[Gimbal],
    names: list[str],
    targets_m: np.ndarray,
    method: str,
    settings: Settings,
    *,
    dwell_s: float,
    strategy: str = "makespan",
    max_moves: int | None = None,
) -> Plan:
    """Plan a frame over several gimbals.

    Args:
        gimbals, names: the gimbals and their names.
        targets_m: (n, 2) targets in the machine frame.
        method: ordering method for each gimbal (see :mod:`wdopt.plan.planner`).
        settings: ordering settings.
        dwell_s: laser dwell per target, s.
        strategy: "position" (nearest gimbal that reaches the target) or "makespan".
        max_moves: cap on reallocation moves (default: n).

    Returns:
        The plan; ``unreachable`` lists targets no gimbal reaches (they are not planned), and
        ``naive_makespan_s`` the makespan of the position split for comparison.
    """
    if strategy not in ("position", "makespan"):
        raise ValueError(f"allocation strategy must be 'position' or 'makespan', got {strategy!r}")
    targets_m = np.asarray(targets_m, dtype=float)
    owner = split_by_position(gimbals, targets_m)
    unreachable = tuple(int(i) for i in np.flatnonzero(owner < 0))

    def plan_all(own: np.ndarray) -> list[GimbalPlan]:
        return [
            plan_gimbal(g, nm, targets_m, np.flatnonzero(own == i), method, settings,
                        dwell_s=dwell_s)
            for i, (g, nm) in enumerate(zip(gimbals, names, strict=True))
        ]  # fmt: skip

    plans = plan_all(owner)
    naive = max((p.total_s for p in plans), default=0.0)
    if strategy == "makespan" and len(gimbals) > 1:
        reach = reach_matrix(gimbals, targets_m)
        times = [_times(g, targets_m, settings.model) for g in gimbals]
        tabu: set[tuple[int, int]] = set()
        for _ in range(max_moves if max_moves is not None else len(targets_m)):
            totals = np.array([p.total_s for p in plans])
            slow = int(np.argmax(totals))
            current = float(totals.max())
            best: tuple[float, int, int] | None = None
            order = plans[slow].order
            for pos, c in enumerate(order):
                saving = _removal_saving(times[slow], order, pos)
                for j in (int(x) for x in np.flatnonzero(reach[:, c])):
                    if j == slow or (int(c), j) in tabu:
                        continue
                    est = totals.copy()
                    est[slow] -= dwell_s + saving
                    est[j] += dwell_s + _insertion_cost(times[j], plans[j].order, int(c))
                    if best is None or est.max() < best[0]:
                        best = (float(est.max()), int(c), int(j))
            if best is None or best[0] >= current - 1e-9:
                break
            _, c, j = best[0], int(best[1]), int(best[2])
            trial = owner.copy()
            trial[c] = j
            new = plans.copy()
            for i in (slow, j):
                new[i] = plan_gimbal(gimbals[i], names[i], targets_m, np.flatnonzero(trial == i),
                                     method, settings, dwell_s=dwell_s)  # fmt: skip
            if max(p.total_s for p in new) < current - 1e-9:
                owner, plans = trial, new
            else:
                tabu.add((c, j))
    return Plan(
        method=method,
        targets_m=targets_m,
        gimbals=tuple(plans),
        unreachable=unreachable,
        naive_makespan_s=naive if len(gimbals) > 1 else None,
        settings=settings,
    )
