"""Reproduce Xiong et al. 2017 Fig. 10-12: route angle and time of the ordering methods.

Usage:
    python studies/xiong2017_path_planning/run.py [--quick] [--out DIR]

Runs the four study files here through the sweep engine (``wdopt.sweep.runner.run_study``; each
also runs alone with ``wdopt sweep FILE --out DIR``): route.study.toml (Fig. 10-12),
segment_size.study.toml (Fig. 11a), frame_time.study.toml (Fig. 13) and tray.study.toml
(Table 1), storing each in --out/sweeps/NAME. Then reads the stored samples back (pandas), writes
results.json and fig10_route_angle.png, fig11_segment_size.png, fig12_time.png,
fig13_best_and_two_gimbals.png into --out (default: this folder's out/), and times the runtime
planner per frame (not a sweep: a wall-clock figure). A rerun resumes the stored studies. See
README.md here.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from wdopt.plan import ordering
from wdopt.sweep._host_plan import AXES, DIRECTIONS, METHODS
from wdopt.sweep.resize import run_sized
from wdopt.sweep.show import load_results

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
STUDIES = ("route", "segment_size", "frame_time", "tray")
SEED = 2017  # the option default of every host function (the studies' seed)
# Smoke size (--quick, tests): fewer target counts and instances, same files otherwise.
QUICK: dict[str, dict[str, list[float]]] = {
    "route": {"option.targets": [18, 28, 38, 48], "option.instance": [0, 1, 2]},
    "segment_size": {"option.instance": [0, 1, 2]},
    "frame_time": {"option.instance": [0, 1, 2]},
    "tray": {"option.instance": [0, 1, 2]},
}


def run_studies(
    out: Path,
    sizes: dict[str, dict[str, list[float]]] | None = None,
    *,
    progress: bool = True,
    only: tuple[str, ...] = STUDIES,
) -> dict[str, Path]:
    """Run (or resume) the study files, resized by ``sizes``; return their result folders."""
    return {name: run_sized(HERE / f"{name}.study.toml", out / "sweeps" / name,
                            (sizes or {}).get(name), progress=progress)
            for name in only}  # fmt: skip


def _ok(frame: Any, name: str) -> Any:
    bad = frame[frame["status"] != 0]
    if len(bad):
        raise RuntimeError(f"{name}: {len(bad)} samples failed (status {sorted(set(bad.status))})")
    return frame


def route_results(folder: Path, segment: Path) -> dict[str, Any]:
    """Fig. 10/11: per reading and method, mean route angle (deg) per target count."""
    frame = _ok(load_results(folder)[0], "route")
    curves_frame = load_results(segment)[0]
    counts = sorted(int(n) for n in frame["option.targets"].unique())
    out: dict[str, Any] = {"counts": counts, "readings": {}}
    for (split, direction), part in frame.groupby(["option.split_axis", "option.direction"]):
        by_n = part.groupby("option.targets")
        mean = by_n[["random_deg", "follow_deg", "segmentation_deg", "best_deg"]].mean()
        rows = {m: mean[f"{m}_deg"].tolist() for m in ("random", "follow", "segmentation")}
        is_main = (split, direction) == (0, 0)
        rows["best"] = mean["best_deg"].tolist() if is_main else []
        sizes_t = by_n["size_targets"].median().tolist()
        sizes_b = by_n["size_blocks"].median().tolist()
        curves = {}
        if is_main:
            for n, c in curves_frame.groupby("option.targets"):
                m = c.groupby("option.segment_size")[["targets_deg", "blocks_deg"]].mean()
                m = m[np.isfinite(m["targets_deg"])]  # sizes up to the target count
                curves[int(n)] = {"targets": m["targets_deg"].tolist(),
                                  "blocks": m["blocks_deg"].tolist()}  # fmt: skip
        x = np.asarray(counts, dtype=float)
        fits = {m: ordering.fit_line(x, np.asarray(v)) for m, v in rows.items() if v}
        red = {}
        for at in (40, 140):
            line = {m: a * at + b for m, (a, b, _) in fits.items()}
            red[at] = {
                "vs_random": 100 * (1 - line["segmentation"] / line["random"]),
                "vs_follow": 100 * (1 - line["segmentation"] / line["follow"]),
            }
            if "best" in line:
                red[at]["best_vs_segmentation"] = 100 * (1 - line["best"] / line["segmentation"])
        out["readings"][f"split {AXES[int(split)]}, {DIRECTIONS[int(direction)]}"] = {
            "mean_route_deg": rows,
            "fits": fits,
            "reductions_from_fits": red,
            "best_size_targets_median": sizes_t,
            "best_size_blocks_median": sizes_b,
            "best_size_fit_targets": ordering.fit_line(x, np.asarray(sizes_t)),
            "best_size_fit_blocks": ordering.fit_line(x, np.asarray(sizes_b)),
            "size_curves": curves,
            # local search from each reading's segmentation order (the figure uses this one's)
            "best_from_this_reading_deg": mean["best_deg"].tolist(),
        }
    return out


def frame_time_results(folder: Path) -> dict[str, Any]:
    """Fig. 13: mean frame time (s) per servo speed and set-up."""
    frame = _ok(load_results(folder)[0], "frame_time")
    labels = {"one_gimbal_s": "1 gimbal", "two_gimbals_s": "2 gimbals",
              "overlap_naive_s": "2 overlapping, naive split",
              "overlap_makespan_s": "2 overlapping, makespan split"}  # fmt: skip
    out: dict[str, Any] = {}
    speed = "gimbals.0.speed_deg_per_s"
    for v in sorted(frame[speed].unique(), reverse=True):
        part = frame[frame[speed] == v]
        row = {}
        for code in sorted(part["option.method"].unique()):
            mine = part[part["option.method"] == code]
            for col, label in labels.items():
                row[f"{label}, {METHODS[int(code)]}"] = float(mine[col].mean())
        out[f"{v:g} deg/s"] = row
    return out


def tray_results(folder: Path) -> dict[str, Any]:
    """Table 1: mean whole-tray figures over the random trays; compare with the paper's 41.31 s."""
    f = _ok(load_results(folder)[0], "tray")
    total, serial = float(f["total_s"].mean()), float(f["total_serial_s"].mean())
    weeds = float(f["treated"].iloc[0] / f["treated_fraction"].iloc[0])
    return {
        "stops": int(f["stops"].iloc[0]),
        "moves": int(f["moves"].iloc[0]),
        "mean_total_s": total,
        "mean_total_serial_gimbals_s": serial,
        "mean_dwell_s": float(f["dwell_s"].mean()),
        "mean_travel_s": float(f["travel_s"].mean()),
        "platform_s": float(f["platform_s"].iloc[0]),
        "mean_treated": float(f["treated"].mean()),
        "treated_fraction": float(f["treated_fraction"].mean()),
        "overhead_per_weed_to_match_paper_s": (PAPER["tray_time_s"] - total) / weeds,
        "overhead_per_weed_to_match_paper_serial_s": (PAPER["tray_time_s"] - serial) / weeds,
    }


def plan_timing(n: int, reps: int = 20) -> dict[str, float]:
    """Median compute time (ms) of each method for one frame of n targets, after compilation."""
    from wdopt import rigs
    from wdopt.plan.planner import DEFAULT_KICKS, Settings, order_targets
    from wdopt.sweep._host_plan import centred_gimbal, draw_targets

    g = centred_gimbal(rigs.load(RIG))
    pts = draw_targets(g, n, 0, SEED)
    out = {}
    for method in ("random", "follow-x", "segmentation", "best"):
        st = Settings(kicks=DEFAULT_KICKS)
        order_targets(g, pts, method, st)
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter()
            order_targets(g, pts, method, st)
            ts.append(time.perf_counter() - t0)
        out[method] = 1e3 * float(np.median(ts))
    return out


def results(folders: dict[str, Path]) -> dict[str, Any]:
    """The study's numbers (results.json) from the stored sweeps."""
    route = load_results(folders["route"])[0]
    return {
        "instances": int(route["option.instance"].nunique()),
        "paper": PAPER,
        "route": route_results(folders["route"], folders["segment_size"]),
        "frame_time": frame_time_results(folders["frame_time"]),
        "tray": tray_results(folders["tray"]),
    }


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
    import jax

    jax.config.update("jax_enable_x64", True)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke size (3 instances, 4 counts)")
    ap.add_argument("--out", type=Path, default=HERE / "out")
    ap.add_argument("--no-timing", action="store_true", help="skip the planner timing")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = results(run_studies(args.out, QUICK if args.quick else None))
    res["sweep_wall_s"] = time.perf_counter() - t0
    if not args.no_timing:
        res["plan_time_ms_140"] = plan_timing(40 if args.quick else 140, 3 if args.quick else 30)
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
    print("plan ms", r.get("plan_time_ms_140"))
