"""Reproduce Xiong et al. 2017 Fig. 10-12: route angle and time of the ordering methods.

Usage:
    python studies/xiong2017_path_planning/run.py [--instances K] [--quick] [--out DIR]

Writes results.json and fig10_route_angle.png, fig11_segment_size.png, fig12_time.png,
fig13_best_and_two_gimbals.png into --out (default: this folder's out/). See README.md here.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import time
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from wdopt import rigs
from wdopt._numeric import scalar
from wdopt.models.gimbal import Gimbal
from wdopt.models.path_cost import move_cost_matrix_rad, route_angle_rad
from wdopt.plan import local_search, ordering
from wdopt.plan.allocation import allocate
from wdopt.plan.planner import DEFAULT_KICKS, Settings
from wdopt.plan.static_row import simulate_row

HERE = Path(__file__).resolve().parent
RIG = HERE.parents[1] / "rigs" / "xiong2017_laser.toml"
PAPER = {
    "reduction_40": {"vs_random": 65.1, "vs_follow": 54.2},
    "reduction_140": {"vs_random": 81.4, "vs_follow": 73.8},
    "best_size": {18: 3, 28: 4, 38: 4, 48: 5},
    "best_size_fit": (0.0545, 2.1499, 0.9388),
    "tray_time_s": 41.31,
    "tray_success": 0.9630,
}
READINGS = [(a, d) for a in ("y", "x") for d in ("alternate", "same")]


def centred_gimbal(g: Gimbal) -> Gimbal:
    """The paper's single gimbal, centred over its 200 x 300 mm area (the frame's origin)."""
    hx = 0.5 * (scalar(g.reach_x_max_m) - scalar(g.reach_x_min_m))
    hy = 0.5 * (scalar(g.reach_y_max_m) - scalar(g.reach_y_min_m))
    return Gimbal(
        height_m=g.height_m, step_rad=g.step_rad, speed_rad_per_s=g.speed_rad_per_s,
        reach_x_min_m=-hx, reach_x_max_m=hx, reach_y_min_m=-hy, reach_y_max_m=hy,
    )  # fmt: skip


def draw(g: Gimbal, n: int, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng([seed, n])
    lo = [scalar(g.reach_x_min_m), scalar(g.reach_y_min_m)]
    hi = [scalar(g.reach_x_max_m), scalar(g.reach_y_max_m)]
    return rng.uniform(lo, hi, size=(k, n, 2))


@functools.partial(jax.jit, static_argnames=("split_axis", "direction", "size_is"))
def _methods(g, pts, key, *, split_axis, direction, size_is):
    """Route angles (K,) of follow, best-k segmentation, random (best of 100) + all-k curves."""

    def one(p, k):
        follow = route_angle_rad(g, p, ordering.follow_axis_order(p, axis=split_axis))
        size, order, values = ordering.select_segment_size(
            g, p, split_axis=split_axis, direction=direction, size_is=size_is
        )
        _, rnd = ordering.best_random_order(g, p, k, tries=100)
        return follow, values[size - 1], size, rnd, values, order

    return jax.vmap(one)(pts, jax.random.split(key, pts.shape[0]))


@functools.partial(jax.jit, static_argnames=("kicks",))
def _best(g, pts, orders, key, *, kicks):
    def one(p, o, k):
        cost = move_cost_matrix_rad(g, p)
        _, c = local_search.solve_open_path(cost, o, k, kicks=kicks)
        return c

    return jax.vmap(one)(pts, orders, jax.random.split(key, pts.shape[0]))


def fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    return ordering.fit_line(x, y)


def route_study(g: Gimbal, counts: list[int], k: int, seed: int, kicks: int) -> dict[str, Any]:
    """Fig. 10/11: per reading and method, mean route angle (deg) per target count."""
    out: dict[str, Any] = {"counts": counts, "readings": {}}
    key = jax.random.PRNGKey(seed)
    for split, direction in READINGS:
        rows: dict[str, list[float]] = {m: [] for m in ("random", "follow", "segmentation",
                                                        "best")}  # fmt: skip
        sizes_t, sizes_b, curves = [], [], {}
        for n in counts:
            pts = jnp.asarray(draw(g, n, k, seed))
            follow, seg, size, rnd, values, orders = _methods(
                g, pts, key, split_axis=split, direction=direction, size_is="targets"
            )
            _, _, size_b, _, values_b, _ = _methods(
                g, pts, key, split_axis=split, direction=direction, size_is="blocks"
            )
            rows["random"].append(math.degrees(float(jnp.mean(rnd))))
            rows["follow"].append(math.degrees(float(jnp.mean(follow))))
            rows["segmentation"].append(math.degrees(float(jnp.mean(seg))))
            if split == "y" and direction == "alternate":
                best = _best(g, pts, orders, key, kicks=kicks)
                rows["best"].append(math.degrees(float(jnp.mean(best))))
            sizes_t.append(float(np.median(np.asarray(size))))
            sizes_b.append(float(np.median(np.asarray(size_b))))
            if n in PAPER["best_size"]:
                curves[n] = {
                    "targets": np.degrees(np.asarray(values).mean(axis=0)).tolist(),
                    "blocks": np.degrees(np.asarray(values_b).mean(axis=0)).tolist(),
                }
        name = f"split {split}, {direction}"
        x = np.asarray(counts, dtype=float)
        fits = {m: fit(x, np.asarray(v)) for m, v in rows.items() if v}
        red = {}
        for at in (40, 140):
            line = {m: a * at + b for m, (a, b, _) in fits.items()}
            red[at] = {
                "vs_random": 100 * (1 - line["segmentation"] / line["random"]),
                "vs_follow": 100 * (1 - line["segmentation"] / line["follow"]),
            }
            if "best" in line:
                red[at]["best_vs_segmentation"] = 100 * (1 - line["best"] / line["segmentation"])
        out["readings"][name] = {
            "mean_route_deg": rows,
            "fits": fits,
            "reductions_from_fits": red,
            "best_size_targets_median": sizes_t,
            "best_size_blocks_median": sizes_b,
            "best_size_fit_targets": fit(x, np.asarray(sizes_t)),
            "best_size_fit_blocks": fit(x, np.asarray(sizes_b)),
            "size_curves": curves,
        }
    return out


def frame_time_study(rig: rigs.Rig, n: int, k: int, seed: int, kicks: int) -> dict[str, Any]:
    """Fig. 13: frame time with one or two gimbals, segmentation or best, at two servo speeds."""
    assert rig.laser is not None
    out: dict[str, Any] = {}
    for speed_deg in (330.0, 33.0):
        gimbals = list(rig.gimbals)
        gimbals = [
            Gimbal(height_m=g.height_m, x_m=g.x_m, y_m=g.y_m, step_rad=g.step_rad,
                   speed_rad_per_s=math.radians(speed_deg), reach_x_min_m=g.reach_x_min_m,
                   reach_x_max_m=g.reach_x_max_m, reach_y_min_m=g.reach_y_min_m,
                   reach_y_max_m=g.reach_y_max_m)
            for g in gimbals
        ]  # fmt: skip
        names = [s.name or "" for s in rig.gimbals]
        # Variant: both gimbals reach the whole 600 mm width (54 deg off vertical at h = 0.32 m).
        overlap = [eqx.tree_at(lambda g: (g.reach_y_min_m, g.reach_y_max_m), g, (-0.3, 0.3))
                   for g in gimbals]  # fmt: skip
        rng = np.random.default_rng(seed)
        res: dict[str, list[float]] = {}
        for inst in range(k):
            lo = np.array([-0.1, -0.3])
            pts = rng.uniform(lo, -lo, size=(n, 2))
            for method in ("segmentation", "best"):
                st = Settings(seed=inst, kicks=kicks)
                one = allocate(gimbals[:1], names[:1],
                               pts * np.array([1.0, 0.5]) + np.array([0.0, 0.15]), method, st,
                               dwell_s=rig.laser.dwell_s)  # fmt: skip
                two = allocate(gimbals, names, pts, method, st, dwell_s=rig.laser.dwell_s)
                wide = allocate(overlap, names, pts, method, st, dwell_s=rig.laser.dwell_s)
                res.setdefault(f"1 gimbal, {method}", []).append(one.makespan_s)
                res.setdefault(f"2 gimbals, {method}", []).append(two.makespan_s)
                res.setdefault(f"2 overlapping, naive split, {method}", []).append(
                    wide.naive_makespan_s or wide.makespan_s
                )
                res.setdefault(f"2 overlapping, makespan split, {method}", []).append(
                    wide.makespan_s
                )
        out[f"{speed_deg:g} deg/s"] = {m: float(np.mean(v)) for m, v in res.items()}
    return out


def tray_study(rig: rigs.Rig, k: int, seed: int) -> dict[str, Any]:
    """Whole tray: 1.2 m, 36 weeds, 214 mm steps; compare with the paper's 41.31 s."""
    assert rig.laser is not None and rig.platform is not None
    gimbals = list(rig.gimbals)
    names = [s.name or "" for s in rig.gimbals]
    length = rig.field.tray_length_m or 1.2
    weeds = rig.field.weeds_per_tray or 36
    y_lo = min(scalar(g.reach_y_min_m) for g in gimbals)
    y_hi = max(scalar(g.reach_y_max_m) for g in gimbals)
    rng = np.random.default_rng(seed)
    results = []
    for _ in range(k):
        w = np.stack([rng.uniform(0, length, weeds), rng.uniform(y_lo, y_hi, weeds)], -1)
        results.append(
            simulate_row(gimbals, names, w, row_length_m=length, step_m=rig.platform.step_m,
                         step_time_s=rig.platform.step_time_s or 0.0, dwell_s=rig.laser.dwell_s)
        )  # fmt: skip
    total = float(np.mean([r.total_s for r in results]))
    serial = float(np.mean([r.total_serial_s for r in results]))
    treated = float(np.mean([r.treated for r in results]))
    return {
        "stops": results[0].stops,
        "moves": results[0].moves,
        "mean_total_s": total,
        "mean_total_serial_gimbals_s": serial,
        "mean_dwell_s": float(np.mean([r.dwell_s for r in results])),
        "mean_travel_s": float(np.mean([r.travel_s for r in results])),
        "platform_s": results[0].platform_s,
        "mean_treated": treated,
        "treated_fraction": treated / weeds,
        "overhead_per_weed_to_match_paper_s": (PAPER["tray_time_s"] - total) / weeds,
        "overhead_per_weed_to_match_paper_serial_s": (PAPER["tray_time_s"] - serial) / weeds,
    }


def plan_timing(g: Gimbal, n: int, seed: int, kicks: int, reps: int = 20) -> dict[str, float]:
    """Median compute time (ms) of each method for one frame of n targets, after compilation."""
    from wdopt.plan.planner import order_targets

    pts = draw(g, n, 1, seed)[0]
    out = {}
    for method in ("random", "follow-x", "segmentation", "best"):
        st = Settings(kicks=kicks)
        order_targets(g, pts, method, st)
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter()
            order_targets(g, pts, method, st)
            ts.append(time.perf_counter() - t0)
        out[method] = 1e3 * float(np.median(ts))
    return out


def plots(res: dict[str, Any], out: Path) -> list[Path]:
    counts = res["route"]["counts"]
    main = res["route"]["readings"]["split y, alternate"]
    paths = []
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    for m, v in main["mean_route_deg"].items():
        if v:
            ax1.plot(counts, v, "o-", label=m)
    ax1.set(xlabel="targets", ylabel="route angle (deg)", title="Fig. 10: split y, alternate")
    ax1.legend()
    for name, r in res["route"]["readings"].items():
        ax2.plot(counts, r["mean_route_deg"]["segmentation"], "o-", label=name)
    ax2.plot(counts, main["mean_route_deg"]["follow"], "k--", label="follow (y)")
    ax2.set(xlabel="targets", ylabel="segmentation route angle (deg)", title="the four readings")
    ax2.legend(fontsize=8)
    paths.append(out / "fig10_route_angle.png")
    fig.savefig(paths[-1], dpi=110)

    fig = Figure(figsize=(11, 4.5), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    for n, c in main["size_curves"].items():
        ax1.plot(range(1, len(c["targets"]) + 1), c["targets"], label=f"{n} targets")
    ax1.set(xlabel="segment size (targets per block)", ylabel="mean route angle (deg)",
            title="Fig. 11a", xlim=(0, 25))  # fmt: skip
    ax1.legend()
    x = np.asarray(counts)
    a, b, _ = PAPER["best_size_fit"]
    ax2.plot(x, a * x + b, "k--", label="paper fit 0.0545 n + 2.15")
    ax2.plot(x, main["best_size_targets_median"], "o", label="ours: targets per block")
    ax2.plot(x, main["best_size_blocks_median"], "s", label="ours: number of blocks")
    ax2.plot(list(PAPER["best_size"]), list(PAPER["best_size"].values()), "k^", label="paper")
    ax2.set(xlabel="targets", ylabel="best segmentation size", title="Fig. 11b")
    ax2.legend(fontsize=8)
    paths.append(out / "fig11_segment_size.png")
    fig.savefig(paths[-1], dpi=110)

    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    speed = math.radians(330.0)
    for m, v in main["mean_route_deg"].items():
        if v:
            ax.plot(counts, np.radians(v) / speed, "o-", label=m)
    ax.set(xlabel="targets", ylabel="servo travel time at 330 deg/s (s)",
           title="Fig. 12 (travel part; compute time is in results.json)")  # fmt: skip
    ax.legend()
    paths.append(out / "fig12_time.png")
    fig.savefig(paths[-1], dpi=110)

    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    ft = res["frame_time"]
    labels = list(next(iter(ft.values())))
    xs = np.arange(len(labels))
    for i, (speed_name, vals) in enumerate(ft.items()):
        ax.bar(xs + 0.4 * i, [vals[k] for k in labels], width=0.4, label=speed_name)
    ax.set_xticks(xs + 0.2, labels, rotation=20, ha="right", fontsize=8)
    ax.set(ylabel="frame time (s), dwell 0.64 s/target", title="best and two gimbals")
    ax.legend()
    paths.append(out / "fig13_best_and_two_gimbals.png")
    fig.savefig(paths[-1], dpi=110)
    return paths


def main(argv: list[str] | None = None) -> dict[str, Any]:
    jax.config.update("jax_enable_x64", True)
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--instances", type=int, default=30)
    ap.add_argument("--quick", action="store_true", help="smoke size for CI")
    ap.add_argument("--out", type=Path, default=HERE / "out")
    ap.add_argument("--seed", type=int, default=2017)
    args = ap.parse_args(argv)
    rig = rigs.load(RIG)
    g = centred_gimbal(rig.gimbals[0])
    k = 3 if args.quick else args.instances
    counts = [18, 28, 38, 48] if args.quick else [10, 18, 20, 28, 38, 40, 48, 60, 80, 100, 120, 140]
    kicks = DEFAULT_KICKS
    res: dict[str, Any] = {"instances": k, "paper": {**PAPER, "best_size": PAPER["best_size"]}}
    res["route"] = route_study(g, counts, k, args.seed, kicks)
    res["frame_time"] = frame_time_study(rig, 36 if args.quick else 40, k, args.seed, kicks)
    res["tray"] = tray_study(rig, k if args.quick else 100, args.seed)
    res["plan_time_ms_140"] = plan_timing(g, 40 if args.quick else 140, args.seed, kicks,
                                          reps=3 if args.quick else 30)  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(res, indent=1, default=str) + "\n")
    plots(res, args.out)
    return res


if __name__ == "__main__":
    r = main()
    for name, v in r["route"]["readings"].items():
        print(
            name,
            json.dumps(v["reductions_from_fits"]),
            "best sizes (targets/blocks):",
            v["best_size_targets_median"],
            v["best_size_blocks_median"],
        )
    print("tray", json.dumps(r["tray"]))
    print("frame", json.dumps(r["frame_time"]))
    print("plan ms", r["plan_time_ms_140"])
