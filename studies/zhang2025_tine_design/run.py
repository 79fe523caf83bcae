"""Zhang et al. 2025 tine design over forward speed: feasibility, speed ratio, Table 2 trend.

Usage:
    python studies/zhang2025_tine_design/run.py [--quick] [--out DIR] [--replot]

Runs two study files here through the sweep engine (``wdopt.sweep.runner.run_study``; each also
runs alone with ``wdopt sweep FILE --out DIR``): tine_design.study.toml solves the rig's
``tine_design`` problem (rigs/zhang2025_corn.problems.toml) with the augmented Lagrangian at every
forward speed, tine count and symmetric phase; desync.study.toml then drives the 0.45 m/s design
(its radius set to the optimum the first study found) at each of the paper's speeds with the spin
the motor can give (the synchronous spin clipped to 30-40 rpm) over a row of plants and counts
the stems a tine touches. The stored samples are read back (pandas) into results.json and
speed_study.png in --out (default: this folder's out/); the studies are kept in --out/sweeps and
a rerun resumes them. See README.md here.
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

from wdopt.design.solution import STATUS
from wdopt.sweep.resize import run_sized
from wdopt.sweep.show import load_results

HERE = Path(__file__).resolve().parent
PAPER_SPEEDS = (0.30, 0.40, 0.45, 0.55)
# Table 2 (paper): weeding rate and seedling injury rate, %.
PAPER_TABLE2 = {0.30: (91.2, 2.21), 0.40: (91.9, 2.15), 0.45: (92.6, 2.05), 0.55: (90.6, 2.35)}
RPM = 60.0 / (2.0 * math.pi)
# Smoke size (--quick, tests): the 0.45 m/s design only, 3 tines, the better phase; 40 plants.
QUICK = {
    "tine_design": {"params.forward_speed_m_per_s": [0.45], "blade.tine_count": [3],
                    "params.phase_pitch_fraction": [0.5]},
    "desync": {"option.plants": [40]},
}  # fmt: skip


def feasibility(folder: Path) -> list[dict[str, Any]]:
    """One row per (speed, tine count, phase) from the stored design study."""
    from wdopt import rigs
    from wdopt.models import blade as bm

    frame = load_results(folder)[0]
    rig = rigs.load(HERE.parents[1] / "rigs" / "zhang2025_corn.toml")
    spacing = float(rig.field.plant_spacing_m or 0.25)
    out = []
    for rec in frame.to_dict("records"):
        v = float(rec["params.forward_speed_m_per_s"])
        n = int(rec["blade.tine_count"])
        frac = float(rec["params.phase_pitch_fraction"])
        radius, spin = 1e-3 * rec["radius_mm"], rec["spin_rpm"] / RPM
        row: dict[str, Any] = {
            "speed_m_per_s": v,
            "tine_count": n,
            "phase_pitch_fraction": frac,
            "status": STATUS[int(rec["solve_status"])],
            "synchronous_spin_rpm": 2 * math.pi * v / (n * spacing) * RPM,
            "radius_mm": float(rec["radius_mm"]),
            "spin_rpm": float(rec["spin_rpm"]),
            "speed_ratio": v / (spin * radius),
            "swept_fraction": float(rec["swept_fraction"]),
        }
        if row["status"] == "converged":  # the exact clearance (dense sampling + Newton)
            rotor = bm.TineRotor(
                radius_m=radius, spin_rad_per_s=spin, forward_speed_m_per_s=v,
                phase_rad=frac * 2 * math.pi / n, tine_width_m=0.010, tine_count=n,
            )  # fmt: skip
            exact = bm.stem_clearance_m(rotor, np.array([spacing, 0.0]), 0.018)
            row["exact_clearance_mm"] = 1e3 * float(exact)
        out.append(row)
    return sorted(
        out, key=lambda r: (r["tine_count"], r["speed_m_per_s"], r["phase_pitch_fraction"])
    )


def best_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Return, per (speed, tine count), the better symmetric phase (converged first)."""
    out = []
    for key in sorted({(r["tine_count"], r["speed_m_per_s"]) for r in rows}):
        mine = [r for r in rows if (r["tine_count"], r["speed_m_per_s"]) == key]
        out.append(max(mine, key=lambda r: (r["status"] == "converged", r["swept_fraction"])))
    return out


def desync_damage(folder: Path) -> list[dict[str, Any]]:
    """The 0.45 m/s design at each paper speed, from the stored desync study."""
    frame = load_results(folder)[0].sort_values("option.forward_speed_m_per_s")
    out = []
    for rec in frame.to_dict("records"):
        v = round(float(rec["option.forward_speed_m_per_s"]), 6)
        out.append({
            "speed_m_per_s": v,
            "spin_rpm": rec["spin_rad_per_s"] * RPM,
            "synchronous_spin_rpm": rec["synchronous_spin_rad_per_s"] * RPM,
            "advance_per_tine_mm": 1e3 * rec["advance_per_tine_m"],
            "stems_touched_fraction": float(rec["stems_touched_fraction"]),
            "stems_within_10mm_fraction": float(rec["stems_within_10mm_fraction"]),
            "min_clearance_mm": 1e3 * rec["min_clearance_m"],
            "paper_weeding_rate_percent": PAPER_TABLE2[v][0],
            "paper_injury_rate_percent": PAPER_TABLE2[v][1],
        })  # fmt: skip
    return out


def run_studies(out: Path, *, quick: bool = False, progress: bool = True) -> dict[str, Any]:
    """Run (or resume) both studies; return the rows, the best per case and the desync rows."""
    sizes = QUICK if quick else {}
    design = run_sized(HERE / "tine_design.study.toml", out / "sweeps" / "tine_design",
                       sizes.get("tine_design"), progress=progress)  # fmt: skip
    rows = feasibility(design)
    best = best_rows(rows)
    b45 = next(r for r in best if r["tine_count"] == 3 and r["speed_m_per_s"] == 0.45)
    desync = run_sized(
        HERE / "desync.study.toml", out / "sweeps" / "desync",
        {**sizes.get("desync", {}), "blade.radius_mm": [b45["radius_mm"]],
         "option.phase_pitch_fraction": [b45["phase_pitch_fraction"]]},
        progress=progress,
    )  # fmt: skip
    return {"feasibility": rows, "best": best, "desync": desync_damage(desync)}


def figure(rows: list[dict[str, Any]], damage: list[dict[str, Any]], path: Path) -> None:
    fig = Figure(figsize=(14, 4), layout="constrained")
    a1, a2, a3 = fig.subplots(1, 3)
    for n in sorted({r["tine_count"] for r in rows}):
        mine = [r for r in rows if r["tine_count"] == n]
        ok = [r for r in mine if r["status"] == "converged"]
        line = a1.plot(
            [r["speed_m_per_s"] for r in mine],
            [r["synchronous_spin_rpm"] for r in mine],
            "o--",
            label=f"{n} tines",
        )
        a2.plot([r["speed_m_per_s"] for r in ok], [r["speed_ratio"] for r in ok], "o-",
                color=line[0].get_color(), label=f"{n} tines")  # fmt: skip
    a1.axhspan(30, 40, color="tab:green", alpha=0.15, label="motor range 30-40 rpm (paper)")
    a1.set(xlabel="forward speed (m/s)", ylabel="spin for one tine per plant (rpm)",
           title="synchronous spin, 0.25 m plant spacing")  # fmt: skip
    a1.legend(fontsize=7)
    a2.set(xlabel="forward speed (m/s)", ylabel="optimal speed ratio v / (omega R)",
           title="feasible designs only", xlim=a1.get_xlim())  # fmt: skip
    a2.legend(fontsize=7)
    v = np.array([d["speed_m_per_s"] for d in damage])
    a3.bar(v - 0.008, [100 * d["stems_touched_fraction"] for d in damage], 0.016,
           label="model: stems a tine touches (%)")  # fmt: skip
    a3.bar(v + 0.008, [d["paper_injury_rate_percent"] for d in damage], 0.016,
           label="paper Table 2: seedling injury (%)")  # fmt: skip
    a3.set(xlabel="forward speed (m/s)", ylabel="%",
           title="3 tines, 0.45 m/s design, spin clipped to 30-40 rpm")  # fmt: skip
    a3.legend(fontsize=7)
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 tines at 0.45 m/s only, 40 plants")
    ap.add_argument("--out", type=Path, default=HERE / "out")
    ap.add_argument("--replot", action="store_true", help="redraw the figure from results.json")
    args = ap.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    if args.replot:
        saved = json.loads((out / "results.json").read_text())
        figure(saved["best"], saved["desync"], out / "speed_study.png")
        return saved
    t0 = time.perf_counter()
    result = run_studies(out, quick=args.quick)
    result["wall_s"] = time.perf_counter() - t0
    figure(result["best"], result["desync"], out / "speed_study.png")
    (out / "results.json").write_text(json.dumps(result, indent=2) + "\n")
    for r in result["best"]:
        print(
            f"v={r['speed_m_per_s']:.2f} N={r['tine_count']} {r['status']:<11} "
            f"sync {r['synchronous_spin_rpm']:5.1f} rpm  R {r['radius_mm']:6.1f} mm  "
            f"phase {r['phase_pitch_fraction']} lambda {r['speed_ratio']:.3f}  "
            f"swept {r['swept_fraction']:.4f}"
        )
    for d in result["desync"]:
        print(
            f"v={d['speed_m_per_s']:.2f} spin {d['spin_rpm']:.1f} rpm (sync "
            f"{d['synchronous_spin_rpm']:.1f}) touched {100 * d['stems_touched_fraction']:.1f} % "
            f"within 10 mm {100 * d['stems_within_10mm_fraction']:.1f} %  paper injury "
            f"{d['paper_injury_rate_percent']} %"
        )
    return result


if __name__ == "__main__":
    main()
