"""Host function ``xiong_tray_breakdown``: Xiong 2017's tray time split into its parts.

A stop-and-treat tray run (:mod:`wdopt.trial._laser`'s machine) without vision or simulation:
the trial's tray (:func:`wdopt.trial.field.trial_field`, the same weeds for the same seed), the
machine starting with its first coverage area at the tray's rear edge and stepping the rig's
``[platform] step`` in its ``step_time`` until the last weed has been in reach. At each stop every
gimbal takes the untreated weeds in its coverage area and visits them in the planner's order
(:func:`wdopt.plan.ordering.segmentation_order` at ``segment_size`` targets per block, or with
``segment_size = 0`` the size the laser controller picks, the best route angle of every size,
:func:`wdopt.plan.ordering.select_segment_size`); its time is the route time
(:func:`wdopt.models.path_cost.route_time_s`: servo moves at the gimbal's speed, from the
previous stop's last aim, plus a dwell per weed) plus the rig's ``gimbal_settle`` and
``overhead_per_weed_s`` (communication, the paper's MATLAB and serial line) per weed. The
gimbals work in parallel (``parallel = 1``, the paper's dual gimbal) or one after the other
(``parallel = 0``); the stop lasts as long as its slowest gimbal (or the sum).

Returns (seconds): ``tray_time_s`` = ``steps_s`` + ``dwell_s`` + ``moves_s`` + ``settle_s`` +
``overhead_s``, the last four on the critical gimbal of each stop, with ``stops`` and ``weeds``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from wdopt.sweep.host_functions import HostFunction, options_with_defaults, register

DEFAULTS: dict[str, Any] = {"seed": 0, "segment_size": 0, "overhead_per_weed_s": 0.0,
                            "parallel": 1}  # fmt: skip


_PAD = 64  # targets per gimbal and stop, padded: one compiled program for every stop


@functools.cache
def _stop_program() -> Any:
    import jax
    import jax.numpy as jnp

    from wdopt.models import gimbal as gm
    from wdopt.models import path_cost as pc
    from wdopt.plan import ordering

    def stop(g: Any, t: Any, n: Any, start: Any, size: Any) -> tuple[Any, Any]:
        _, best, _ = ordering.select_segment_size(g, t, n_valid=n)
        fixed = ordering.segmentation_order(t, jnp.clip(size, 1, n), n_valid=n)
        order = jnp.where(size == 0, best, fixed)
        absent = jnp.arange(t.shape[0]) >= n
        move = pc.route_time_s(g, t, order, dwell_s=0.0, start_angles=start, absent=absent)
        return move, gm.angles_from_ground(g, t[order[n - 1]])

    return jax.jit(stop)


def tray_breakdown(rig: Any, options: Mapping[str, Any]) -> dict[str, float]:
    """Return the tray time and its parts (module docstring) for a laser rig on a platform.

    Raises:
        ValueError: the rig is not a laser rig on a platform, or an option is out of range.
    """
    import jax.numpy as jnp

    from wdopt._numeric import scalar
    from wdopt.trial._laser import start_offset_m
    from wdopt.trial.field import trial_field
    from wdopt.trial.options import TrialOptions

    o = options_with_defaults(options, DEFAULTS, "xiong_tray_breakdown")
    if not rig.gimbals or rig.laser is None or rig.platform is None:
        raise ValueError(f"{rig.source}: xiong_tray_breakdown needs [[gimbal]]s, a [laser] and "
                         "a [platform]")  # fmt: skip
    size, overhead = int(o["segment_size"]), float(o["overhead_per_weed_s"])
    if size < 0 or size != o["segment_size"] or not (math.isfinite(overhead) and overhead >= 0):
        raise ValueError(
            f"xiong_tray_breakdown: segment_size must be a whole number >= 0 and "
            f"overhead_per_weed_s >= 0 s, got {o['segment_size']}, {overhead}"
        )
    field = trial_field(rig, TrialOptions(), int(o["seed"]))
    weeds = np.array([(p.x_m, p.y_m) for p in field.layout.weeds], float).reshape(-1, 2)
    x0 = start_offset_m(rig, field)
    p = rig.platform
    step = float(p.step_m)
    step_time = float(p.step_time_s or step / p.speed_max_m_per_s)
    dwell, settle = float(rig.laser.dwell_s), float(rig.runtime.gimbal_settle_s)
    x_hi = max(scalar(g.reach_x_max_m) for g in rig.gimbals)
    done = np.zeros(len(weeds), bool)
    last = [jnp.zeros(2) for _ in rig.gimbals]  # parked straight down
    parts = dict.fromkeys(("dwell_s", "moves_s", "settle_s", "overhead_s"), 0.0)
    k = 0
    while True:
        xm = weeds[:, 0] - (x0 + k * step)
        per = []
        for i, g in enumerate(rig.gimbals):
            mine = (~done & (xm >= scalar(g.reach_x_min_m)) & (xm <= scalar(g.reach_x_max_m))
                    & (weeds[:, 1] >= scalar(g.reach_y_min_m))
                    & (weeds[:, 1] <= scalar(g.reach_y_max_m)))  # fmt: skip
            idx = np.flatnonzero(mine)
            done[idx] = True
            if len(idx) == 0:
                per.append((0.0, 0.0, 0.0, 0.0))
                continue
            n = len(idx)
            if n > _PAD:
                raise ValueError(f"xiong_tray_breakdown: {n} weeds in one coverage area, more "
                                 f"than {_PAD}")  # fmt: skip
            t = np.zeros((_PAD, 2))
            t[:n] = np.stack([xm[idx], weeds[idx, 1]], axis=1)
            t[n:] = t[n - 1]  # padding: twins of the last target
            mv, last[i] = _stop_program()(g, jnp.asarray(t), n, last[i], size)
            move = float(mv)
            per.append((n * dwell, move, n * settle, n * overhead))
        totals = [sum(q) for q in per]
        pick = per if not int(o["parallel"]) else [per[int(np.argmax(totals))]]
        for q in pick:
            for key, v in zip(parts, q, strict=True):
                parts[key] += v
        if x0 + k * step + x_hi >= weeds[:, 0].max(initial=-math.inf):
            break
        k += 1
    steps_s = k * step_time
    return {"tray_time_s": steps_s + sum(parts.values()), "steps_s": steps_s, **parts,
            "stops": float(k + 1), "weeds": float(len(weeds)),
            "weeds_reached": float(done.sum())}  # fmt: skip


register(HostFunction(
    name="xiong_tray_breakdown", fn=tray_breakdown, needs="laser", options=DEFAULTS,
    doc="Xiong 2017 tray time and its parts: platform steps, dwells, gimbal moves, settling "
        "and per-weed overhead (wdopt/sweep/_host_tray.py).",
))  # fmt: skip
