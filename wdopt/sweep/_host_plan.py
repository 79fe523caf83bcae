"""Host functions of the Xiong 2017 path-planning study (studies/xiong2017_path_planning/).

The planners (:mod:`wdopt.plan`) are not sweep functions: each call here plans one seeded
instance of one set-up. Instance ``i`` draws exactly the targets and random keys the
hand-written study drew for its i-th instance (numpy draws the first ``(i + 1) * n`` points of
the same stream; JAX's partitionable ``split(key, K)[i]`` does not depend on K), so sweeping
``option.instance`` over ``0..K-1`` reproduces its numbers.

Integer codes (options are numbers): ``split_axis`` 0 = machine y, 1 = x; ``direction``
0 = alternate, 1 = same; ``method`` 0 = segmentation, 1 = best (local search).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from wdopt.rigs import Rig
from wdopt.sweep.host_functions import HostFunction, options_with_defaults, register

AXES = ("y", "x")
DIRECTIONS = ("alternate", "same")
METHODS = ("segmentation", "best")
_ROUTE = {"targets": 40, "instance": 0, "seed": 2017, "split_axis": 0, "direction": 0}


def _code(name: str, value: Any, names: tuple[str, ...]) -> str:
    i = int(value)
    if i != value or not 0 <= i < len(names):
        codes = ", ".join(f"{k} = {n}" for k, n in enumerate(names))
        raise ValueError(f"option {name} must be one of the codes {codes}; got {value!r}")
    return names[i]


def _whole(name: str, value: Any, lo: int) -> int:
    i = int(value)
    if i != value or i < lo:
        raise ValueError(f"option {name} must be a whole number >= {lo}, got {value!r}")
    return i


def centred_gimbal(rig: Rig) -> Any:
    """The paper's single gimbal (the rig's first), centred over its 200 x 300 mm area."""
    from wdopt._numeric import scalar
    from wdopt.models.gimbal import Gimbal

    g = rig.gimbals[0]
    hx = 0.5 * (scalar(g.reach_x_max_m) - scalar(g.reach_x_min_m))
    hy = 0.5 * (scalar(g.reach_y_max_m) - scalar(g.reach_y_min_m))
    return Gimbal(
        height_m=g.height_m, step_rad=g.step_rad, speed_rad_per_s=g.speed_rad_per_s,
        reach_x_min_m=-hx, reach_x_max_m=hx, reach_y_min_m=-hy, reach_y_max_m=hy,
    )  # fmt: skip


def draw_targets(g: Any, n: int, instance: int, seed: int) -> np.ndarray:
    """Instance ``instance``'s n targets (n, 2), uniform over the gimbal's area, in metres."""
    from wdopt._numeric import scalar

    rng = np.random.default_rng([seed, n])
    lo = [scalar(g.reach_x_min_m), scalar(g.reach_y_min_m)]
    hi = [scalar(g.reach_x_max_m), scalar(g.reach_y_max_m)]
    return rng.uniform(lo, hi, size=(instance + 1, n, 2))[instance]


@functools.cache
def _keys(seed: int, count: int) -> Any:
    import jax

    return jax.random.split(jax.random.PRNGKey(seed), count)


def _key(seed: int, instance: int) -> Any:
    """``split(PRNGKey(seed), K)[instance]`` for any K > instance (one split program)."""
    return _keys(seed, max(4096, 1 << instance.bit_length()))[instance]


@functools.cache
def _programs() -> dict[str, Any]:
    import jax

    from wdopt.models.path_cost import move_cost_matrix_rad, route_angle_rad
    from wdopt.plan import local_search, ordering

    @functools.partial(jax.jit, static_argnames=("split_axis", "direction", "size_is"))
    def methods(g, pts, key, *, split_axis, direction, size_is):
        follow = route_angle_rad(g, pts, ordering.follow_axis_order(pts, axis=split_axis))
        size, order, values = ordering.select_segment_size(
            g, pts, split_axis=split_axis, direction=direction, size_is=size_is
        )
        _, rnd = ordering.best_random_order(g, pts, key, tries=100)
        return follow, values[size - 1], size, rnd, values, order

    @functools.partial(jax.jit, static_argnames=("kicks",))
    def best(g, pts, order, key, *, kicks):
        return local_search.solve_open_path(move_cost_matrix_rad(g, pts), order, key, kicks=kicks)[
            1
        ]

    return {"methods": methods, "best": best}


def _route_case(rig: Rig, opts: Mapping[str, Any], name: str) -> tuple[Any, Any, Any, dict]:
    import jax.numpy as jnp

    o = {k: opts[k] for k in _ROUTE}
    n = _whole("targets", o["targets"], 2)
    i = _whole("instance", o["instance"], 0)
    seed = _whole("seed", o["seed"], 0)
    case = {"split_axis": _code("split_axis", o["split_axis"], AXES),
            "direction": _code("direction", o["direction"], DIRECTIONS)}  # fmt: skip
    g = centred_gimbal(rig)
    return g, jnp.asarray(draw_targets(g, n, i, seed)), _key(seed, i), case


def order_angles(rig: Rig, options: Mapping[str, Any]) -> dict[str, float]:
    """Route angles (deg) of random (best of 100), follow, segmentation, and the best sizes."""
    opts = options_with_defaults(options, _ROUTE, "xiong_plan_angles")
    g, pts, key, case = _route_case(rig, opts, "xiong_plan_angles")
    run = _programs()["methods"]
    follow, seg, size, rnd, _, _ = run(g, pts, key, **case, size_is="targets")
    size_b = run(g, pts, key, **case, size_is="blocks")[2]
    return {"random_deg": math.degrees(float(rnd)), "follow_deg": math.degrees(float(follow)),
            "segmentation_deg": math.degrees(float(seg)), "size_targets": float(size),
            "size_blocks": float(size_b)}  # fmt: skip


_BEST = {**_ROUTE, "kicks": 300}


def best_angle(rig: Rig, options: Mapping[str, Any]) -> float:
    """Route angle (deg) of local search (2-opt + Or-opt, kicks) from the segmentation order."""
    opts = options_with_defaults(options, _BEST, "xiong_plan_best_angle")
    g, pts, key, case = _route_case(rig, opts, "xiong_plan_best_angle")
    order = _programs()["methods"](g, pts, key, **case, size_is="targets")[5]
    kicks = _whole("kicks", opts["kicks"], 0)
    return math.degrees(float(_programs()["best"](g, pts, order, key, kicks=kicks)))


_SEGMENT = {**_ROUTE, "segment_size": 1}


_CURVES: dict[tuple[Any, ...], tuple[np.ndarray, np.ndarray]] = {}


def _size_curves(rig: Rig, opts: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Every segment size's route angle (deg), both readings; kept for the next size's call."""
    import jax

    g, pts, k, case = _route_case(rig, opts, "xiong_plan_segment_angle")
    key = (tuple(float(v) for v in jax.tree_util.tree_leaves(g)),
           tuple(sorted((k_, float(opts[k_])) for k_ in _ROUTE)))  # fmt: skip
    if key not in _CURVES:
        if len(_CURVES) > 256:
            _CURVES.clear()
        run = _programs()["methods"]
        curves = [run(g, pts, k, **case, size_is=s)[4] for s in ("targets", "blocks")]
        _CURVES[key] = (np.degrees(np.asarray(curves[0])), np.degrees(np.asarray(curves[1])))
    return _CURVES[key]


def segment_angle(rig: Rig, options: Mapping[str, Any]) -> dict[str, float]:
    """Segmentation route angle (deg) at one segment size, read as targets per block and as the
    number of blocks (NaN for a size above the target count)."""
    opts = options_with_defaults(options, _SEGMENT, "xiong_plan_segment_angle")
    size = _whole("segment_size", opts["segment_size"], 1)
    targets, blocks = _size_curves(rig, opts)
    if size > targets.size:
        return {"targets_deg": math.nan, "blocks_deg": math.nan}
    return {"targets_deg": float(targets[size - 1]), "blocks_deg": float(blocks[size - 1])}


_FRAME = {"targets": 40, "instance": 0, "seed": 2017, "method": 0, "kicks": 300}


def frame_time(rig: Rig, options: Mapping[str, Any]) -> dict[str, float]:
    """Frame time (s) of one frame over the two gimbals' 200 x 600 mm area (Fig. 13 set-up).

    ``one_gimbal_s``: the first gimbal over half the area; ``two_gimbals_s``: both, split by
    position; ``overlap_naive_s`` / ``overlap_makespan_s``: both reaching the whole width, split
    by position or to balance the makespan. The gimbals' speed is the rig's (sweep it).
    """
    import equinox as eqx

    from wdopt.plan.allocation import allocate
    from wdopt.plan.planner import Settings

    opts = options_with_defaults(options, _FRAME, "xiong_plan_frame_time")
    n = _whole("targets", opts["targets"], 1)
    i = _whole("instance", opts["instance"], 0)
    seed = _whole("seed", opts["seed"], 0)
    method = _code("method", opts["method"], METHODS)
    if rig.laser is None:
        raise ValueError(f"{rig.source or rig.name}: xiong_plan_frame_time needs a [laser]")
    gimbals = list(rig.gimbals)
    names = [s.name or "" for s in rig.gimbals]
    overlap = [eqx.tree_at(lambda g: (g.reach_y_min_m, g.reach_y_max_m), g, (-0.3, 0.3))
               for g in gimbals]  # fmt: skip
    lo = np.array([-0.1, -0.3])
    pts = np.random.default_rng(seed).uniform(lo, -lo, size=(i + 1, n, 2))[i]
    st = Settings(seed=i, kicks=_whole("kicks", opts["kicks"], 0))
    dwell = rig.laser.dwell_s
    one = allocate(gimbals[:1], names[:1], pts * np.array([1.0, 0.5]) + np.array([0.0, 0.15]),
                   method, st, dwell_s=dwell)  # fmt: skip
    two = allocate(gimbals, names, pts, method, st, dwell_s=dwell)
    wide = allocate(overlap, names, pts, method, st, dwell_s=dwell)
    return {"one_gimbal_s": one.makespan_s, "two_gimbals_s": two.makespan_s,
            "overlap_naive_s": wide.naive_makespan_s or wide.makespan_s,
            "overlap_makespan_s": wide.makespan_s}  # fmt: skip


_TRAY = {"instance": 0, "seed": 2017}


def tray(rig: Rig, options: Mapping[str, Any]) -> dict[str, float]:
    """One whole tray (the rig's length and weeds, uniform), segmentation ordering, makespan
    split: total time (parallel and serial gimbals), dwell, travel, platform time, weeds treated.
    """
    from wdopt._numeric import scalar
    from wdopt.plan.static_row import simulate_row

    opts = options_with_defaults(options, _TRAY, "xiong_plan_tray")
    i = _whole("instance", opts["instance"], 0)
    if rig.laser is None or rig.platform is None:
        raise ValueError(f"{rig.source or rig.name}: xiong_plan_tray needs [laser] and [platform]")
    gimbals = list(rig.gimbals)
    length = rig.field.tray_length_m or 1.2
    weeds = rig.field.weeds_per_tray or 36
    y_lo = min(scalar(g.reach_y_min_m) for g in gimbals)
    y_hi = max(scalar(g.reach_y_max_m) for g in gimbals)
    rng = np.random.default_rng(_whole("seed", opts["seed"], 0))
    for _ in range(i + 1):  # tray i: the i-th draw of the seed's stream, as the old study drew
        w = np.stack([rng.uniform(0, length, weeds), rng.uniform(y_lo, y_hi, weeds)], -1)
    r = simulate_row(gimbals, [s.name or "" for s in gimbals], w, row_length_m=length,
                     step_m=rig.platform.step_m, step_time_s=rig.platform.step_time_s or 0.0,
                     dwell_s=rig.laser.dwell_s)  # fmt: skip
    return {"total_s": r.total_s, "total_serial_s": r.total_serial_s, "dwell_s": r.dwell_s,
            "travel_s": r.travel_s, "platform_s": r.platform_s, "treated": float(r.treated),
            "treated_fraction": r.treated / weeds, "stops": float(r.stops),
            "moves": float(r.moves)}  # fmt: skip


for _f in (
    HostFunction("xiong_plan_angles", order_angles, "gimbals", _ROUTE, order_angles.__doc__ or ""),
    HostFunction("xiong_plan_best_angle", best_angle, "gimbals", _BEST, best_angle.__doc__ or ""),
    HostFunction("xiong_plan_segment_angle", segment_angle, "gimbals", _SEGMENT,
                 segment_angle.__doc__ or ""),
    HostFunction("xiong_plan_frame_time", frame_time, "laser", _FRAME, frame_time.__doc__ or ""),
    HostFunction("xiong_plan_tray", tray, "laser", _TRAY, tray.__doc__ or ""),
):  # fmt: skip
    register(_f)
