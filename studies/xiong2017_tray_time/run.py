"""Xiong 2017 tray time: what dominates the paper's 41.31 s per tray?

Usage:
    python studies/xiong2017_tray_time/run.py [--quick] [--out DIR]

Runs two study files with the sweep engine (:func:`wdopt.sweep.runner.run_study`):
``tray_trial.study.toml`` (the closed-loop tray trial's time over dwell and both gimbals' servo
speed) and ``tray_breakdown.study.toml`` (host function ``xiong_tray_breakdown``: the same trays
split into platform steps, dwells, gimbal moves and settling, over dwell, servo speed, the
planner's segment size and the tray). From the stored results: the breakdown at the paper's
settings, a main-effects variance decomposition of the full-factorial grid, the per-weed
overhead that would bring the model to 41.31 s, and a figure. Writes results.json and
tray_time.png into --out (default: this folder's out/). ``--quick`` runs smoke-size copies.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from wdopt.sweep.runner import run_study
from wdopt.sweep.show import load_results

HERE = Path(__file__).resolve().parent
RIGS = HERE.parents[1] / "rigs"
PAPER_TRAY_S = 41.31  # Table 1: mean of six one-tray runs (36 weeds, 6 platform moves)
PAPER_STEP_S, PAPER_DWELL_S, PAPER_MOVES = 1.56, 0.64, 6
SPEED = "gimbals.0.speed_deg_per_s"
INPUTS = ("laser.dwell_s", SPEED, "option.segment_size", "option.seed")
QUICK = {
    "tray_trial": [("values = [0.32, 0.64, 0.96]", "values = [0.64]"),
                   ("values = [110.0, 330.0, 660.0]", "values = [330.0]"),
                   ("trials = 2", "trials = 1")],
    "tray_breakdown": [("values = [0.16, 0.32, 0.48, 0.64, 0.8, 0.96, 1.12, 1.28]",
                        "values = [0.32, 0.64]"),
                       ("values = [55.0, 110.0, 220.0, 330.0, 660.0]", "values = [330.0]"),
                       ("values = [0.0, 1.0, 2.0, 4.0, 8.0, 16.0]", "values = [0.0, 4.0]"),
                       ("values = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]", "values = [0.0]")],
}  # fmt: skip


def study_file(name: str, out: Path, quick: bool) -> Path:
    """A copy of ``name.study.toml`` in ``out/studies`` with absolute rig paths (smoke-size if
    ``quick``)."""
    text = (HERE / f"{name}.study.toml").read_text()
    text = text.replace('rig = "../../rigs/', f'rig = "{RIGS}/')
    if quick:
        for old, new in QUICK[name]:
            assert old in text, (name, old)
            text = text.replace(old, new)
    d = out / "studies"
    d.mkdir(parents=True, exist_ok=True)
    p = d / f"{name}.study.toml"
    p.write_text(text)
    return p


def main_effects(frame: Any, output: str) -> dict[str, float]:
    """First-order variance shares of ``output`` over the full-factorial grid: the variance of
    its mean at each level of one input over the total variance (exact for the grid's
    uniform distribution over its levels); ``interactions`` is what they leave."""
    y = np.asarray(frame[output], float)
    total = float(np.var(y))
    out = {}
    for col in INPUTS:
        if frame[col].nunique() > 1:
            means = frame.groupby(col)[output].mean()
            out[col] = float(np.var(means.to_numpy()) / total) if total > 0 else 0.0
    out["interactions"] = 1.0 - sum(out.values())
    return out


def breakdown_at(frame: Any, dwell: float, speed: float, size: float) -> dict[str, float]:
    """Mean of each part over the trays at one setting."""
    f = frame[(np.isclose(frame["laser.dwell_s"], dwell)) & (np.isclose(frame[SPEED], speed))
              & (frame["option.segment_size"] == size)]  # fmt: skip
    return {k: float(f[k].mean()) for k in ("tray_time_s", "steps_s", "dwell_s", "moves_s",
                                            "settle_s")}  # fmt: skip


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke-size studies")
    ap.add_argument("--out", type=Path, default=HERE / "out")
    args = ap.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"quick": bool(args.quick), "seconds": {}}
    frames = {}
    for name in ("tray_trial", "tray_breakdown"):
        t0 = time.perf_counter()
        d = out / name
        if d.exists():
            shutil.rmtree(d)
        run_study(study_file(name, out, args.quick), d, progress=False)
        frames[name], _ = load_results(d)
        shutil.rmtree(d / "raw.zarr", ignore_errors=True)  # the chunk store: for --resume only
        results["seconds"][name] = round(time.perf_counter() - t0, 1)
    trial, grid = frames["tray_trial"], frames["tray_breakdown"]
    results["trial"] = [{"dwell_s": float(r["laser.dwell_s"]), "speed_deg_per_s": float(r[SPEED]),
                         "tray_time_s": float(r.tray_time_s), "hit_rate": float(r.hit_rate)}
                        for _, r in trial.iterrows()]  # fmt: skip
    nominal = breakdown_at(grid, 0.64, 330.0, 0.0)
    results["paper"] = {"tray_time_s": PAPER_TRAY_S, "steps_s": PAPER_MOVES * PAPER_STEP_S,
                        "dwells_serial_s": 36 * PAPER_DWELL_S,
                        "dwells_two_gimbals_s": 18 * PAPER_DWELL_S}  # fmt: skip
    results["nominal_breakdown"] = nominal
    t = trial[np.isclose(trial["laser.dwell_s"], 0.64) & np.isclose(trial[SPEED], 330.0)]
    if len(t):
        results["nominal_trial_tray_time_s"] = float(t.tray_time_s.iloc[0])
    f0 = grid[np.isclose(grid["laser.dwell_s"], 0.64) & np.isclose(grid[SPEED], 330.0)
              & (grid["option.segment_size"] == 0.0)]  # fmt: skip
    weeds = 36.0
    results["overhead_per_weed_to_paper_s"] = float((PAPER_TRAY_S - f0.tray_time_s.mean()) / weeds)
    results["main_effects"] = {k: main_effects(grid, k) for k in ("tray_time_s", "moves_s")}
    results["dwell_slope_s_per_s"] = float(np.polyfit(
        grid["laser.dwell_s"], grid["tray_time_s"], 1)[0]) if grid["laser.dwell_s"].nunique() > 1 \
        else float("nan")  # fmt: skip
    figure(grid, trial, out / "tray_time.png")
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    return results


def figure(grid: Any, trial: Any, path: Path) -> None:
    fig = Figure(figsize=(11, 4), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    g = grid[np.isclose(grid[SPEED], 330.0) & (grid["option.segment_size"] == 0.0)]
    m = g.groupby("laser.dwell_s")[["steps_s", "dwell_s", "moves_s", "settle_s"]].mean()
    bottom = np.zeros(len(m))
    width = 0.8 * float(np.min(np.diff(m.index))) if len(m) > 1 else 0.1
    for col, label in (("steps_s", "platform steps"), ("dwell_s", "dwells"),
                       ("moves_s", "gimbal moves"), ("settle_s", "settling")):  # fmt: skip
        ax.bar(m.index, m[col], width, bottom=bottom, label=label)
        bottom += m[col].to_numpy()
    tt = trial[np.isclose(trial[SPEED], 330.0)]
    ax.plot(tt["laser.dwell_s"], tt["tray_time_s"], "ko", label="closed-loop trial")
    ax.axhline(PAPER_TRAY_S, color="r", ls="--", label="paper 41.31 s")
    ax.set(xlabel="dwell, s", ylabel="tray time, s", title="tray time at 330 deg/s (6 trays)")
    ax.legend(fontsize=8)
    for size, s in grid[np.isclose(grid["laser.dwell_s"], 0.64)].groupby("option.segment_size"):
        mm = s.groupby(SPEED)["moves_s"].mean()
        bx.plot(mm.index, mm.to_numpy(), "o-", label=f"segment size {int(size) or 'best'}")
    bx.set(xlabel="servo speed, deg/s", ylabel="gimbal moves on the critical path, s",
           xscale="log", title="moves against servo speed and segment size")  # fmt: skip
    bx.legend(fontsize=8)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
