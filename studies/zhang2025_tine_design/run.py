"""Zhang et al. 2025 tine design over forward speed: feasibility, speed ratio, Table 2 trend.

Usage:
    python studies/zhang2025_tine_design/run.py [--quick] [--out DIR]

For every forward speed and tine count the rig's ``tine_design`` problem (rigs/
zhang2025_corn.problems.toml) is solved with IPOPT and, at the paper's speeds, cross-checked with
the augmented Lagrangian. Then the 0.45 m/s design is driven at each of the paper's speeds with
the spin the motor can give (the synchronous spin clipped to 30-40 rpm) over a row of plants, and
the fraction of stems a tine touches is counted. Writes results.json and speed_study.png into
--out (default: this folder's out/). See README.md here.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np
from matplotlib.figure import Figure

from wdopt import rigs
from wdopt.design import al
from wdopt.design.ipopt import solve_ipopt
from wdopt.design.optimise import start_point
from wdopt.design.problem import compile_problem
from wdopt.design.problems import build_problem, load_problem_file, problem_file_for
from wdopt.models import blade as bm

HERE = Path(__file__).resolve().parent
RIG = HERE.parents[1] / "rigs" / "zhang2025_corn.toml"
PAPER_SPEEDS = (0.30, 0.40, 0.45, 0.55)
# Table 2 (paper): weeding rate and seedling injury rate, %.
PAPER_TABLE2 = {0.30: (91.2, 2.21), 0.40: (91.9, 2.15), 0.45: (92.6, 2.05), 0.55: (90.6, 2.35)}
RPM = 60.0 / (2.0 * math.pi)


def feasibility(speeds: list[float], counts: list[int]) -> list[dict[str, Any]]:
    """Solve the design problem at each (speed, tine count, symmetric phase); one row each.

    IPOPT solves every case; the augmented Lagrangian re-solves it from the same start as the
    cross-check (both report infeasibility on their own).
    """
    rig = rigs.load(RIG)
    spec = load_problem_file(problem_file_for(RIG))["tine_design"]
    rows = []
    for n in counts:
        c = compile_problem(build_problem(rig, spec, choice={"blade.tine_count": n}))
        for v in speeds:
            for frac in spec.discrete["phase_pitch_fraction"]:
                params = {"forward_speed_m_per_s": v, "phase_pitch_fraction": frac}
                x0 = start_point(c, spec, params)
                ip = solve_ipopt(c, x0_si=x0, params=params)
                sol = al.solve(c, x0_si=x0, params=params)
                x = ip.x_si
                row: dict[str, Any] = {
                    "speed_m_per_s": v,
                    "tine_count": n,
                    "phase_pitch_fraction": frac,
                    "status": ip.status,
                    "al_status": sol.status,
                    "synchronous_spin_rpm": 2 * math.pi * v / (n * 0.25) * RPM,
                    "radius_mm": 1e3 * float(x[0]),
                    "spin_rpm": float(x[1]) * RPM,
                    "speed_ratio": v / (float(x[1]) * float(x[0])),
                    "swept_fraction": ip.objective,
                    "ipopt_solve_s": ip.solve_time_s,
                    "al_solve_s": sol.solve_time_s,
                }
                if sol.ok and ip.ok:
                    scale = np.maximum(np.abs(x), 0.01 * (c.upper - c.lower))
                    row["al_vs_ipopt_rel"] = float(np.max(np.abs(sol.x_si - x) / scale))
                if ip.ok:  # the exact clearance (dense sampling + Newton) at the smooth optimum
                    rotor = bm.TineRotor(
                        radius_m=float(x[0]), spin_rad_per_s=float(x[1]), forward_speed_m_per_s=v,
                        phase_rad=frac * 2 * math.pi / n, tine_width_m=0.010, tine_count=n,
                    )  # fmt: skip
                    exact = bm.stem_clearance_m(rotor, np.array([0.25, 0.0]), 0.018)
                    row["exact_clearance_mm"] = 1e3 * float(exact)
                rows.append(row)
                print(f"  v={v:.2f} N={n} phase {frac}: {ip.status}, AL {sol.status}", flush=True)
    return rows


def best_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Return, per (speed, tine count), the better symmetric phase (converged first)."""
    out = []
    for key in sorted({(r["tine_count"], r["speed_m_per_s"]) for r in rows}):
        mine = [r for r in rows if (r["tine_count"], r["speed_m_per_s"]) == key]
        out.append(max(mine, key=lambda r: (r["status"] == "converged", r["swept_fraction"])))
    return out


def desync_damage(design: dict[str, float], plants: int) -> list[dict[str, Any]]:
    """Drive the 0.45 m/s design at each paper speed with the spin clipped to the motor range."""
    rig = rigs.load(RIG)
    b = rig.blade
    d = b.drive if b is not None else None
    assert d is not None and d.spin_min_rad_per_s is not None and d.spin_max_rad_per_s is not None
    assert rig.field.stem_radius_m is not None
    spacing = 0.25
    stems = np.stack([spacing * np.arange(1, plants + 1), np.zeros(plants)], axis=-1)
    out = []
    for v in PAPER_SPEEDS:
        sync = 2 * math.pi * v / (3 * spacing)
        spin = min(max(sync, float(d.spin_min_rad_per_s)), float(d.spin_max_rad_per_s))
        rotor = bm.TineRotor(
            radius_m=design["radius_m"],
            spin_rad_per_s=spin,
            forward_speed_m_per_s=v,
            phase_rad=design["phase_pitch_fraction"] * 2 * math.pi / 3,
            tine_width_m=b.tine_width_m or 0.0,
            tine_count=3,
        )
        clear = np.asarray(bm.stem_clearance_m(rotor, stems, rig.field.stem_radius_m or 0.0))
        out.append(
            {
                "speed_m_per_s": v,
                "spin_rpm": spin * RPM,
                "synchronous_spin_rpm": sync * RPM,
                "advance_per_tine_mm": 1e3 * 2 * math.pi * v / (3 * spin),
                "stems_touched_fraction": float(np.mean(clear < 0.0)),
                "stems_within_10mm_fraction": float(np.mean(clear < 0.010)),
                "min_clearance_mm": 1e3 * float(clear.min()),
                "paper_weeding_rate_percent": PAPER_TABLE2[v][0],
                "paper_injury_rate_percent": PAPER_TABLE2[v][1],
            }
        )
    return out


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


def main() -> None:
    jax.config.update("jax_enable_x64", True)  # solvers and their cross-check need float64
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the paper's speeds and 3 tines only")
    ap.add_argument("--out", default=str(HERE / "out"))
    ap.add_argument("--replot", action="store_true", help="redraw the figure from results.json")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.replot:
        saved = json.loads((out / "results.json").read_text())
        figure(saved["best"], saved["desync"], out / "speed_study.png")
        return
    t0 = time.perf_counter()
    speeds = list(PAPER_SPEEDS) if args.quick else [0.30, 0.35, 0.40, 0.45, 0.50, 0.55]
    counts = [3] if args.quick else [2, 3, 4]
    rows = feasibility(speeds, counts)
    best = best_rows(rows)
    b45 = next(r for r in best if r["tine_count"] == 3 and r["speed_m_per_s"] == 0.45)
    design = {
        "radius_m": b45["radius_mm"] / 1e3,
        "phase_pitch_fraction": b45["phase_pitch_fraction"],
    }
    damage = desync_damage(design, plants=40 if args.quick else 200)
    figure(best, damage, out / "speed_study.png")
    result = {
        "feasibility": rows,
        "best": best,
        "desync": damage,
        "wall_s": time.perf_counter() - t0,
    }
    (out / "results.json").write_text(json.dumps(result, indent=2) + "\n")
    for r in best:
        print(
            f"v={r['speed_m_per_s']:.2f} N={r['tine_count']} {r['status']:<11} "
            f"sync {r['synchronous_spin_rpm']:5.1f} rpm  R {r['radius_mm']:6.1f} mm  "
            f"phase {r['phase_pitch_fraction']} lambda {r['speed_ratio']:.3f}  "
            f"swept {r['swept_fraction']:.4f}  AL {r['al_status']} "
            f"{r.get('al_vs_ipopt_rel', float('nan')):.1e}"
        )
    for d in damage:
        print(
            f"v={d['speed_m_per_s']:.2f} spin {d['spin_rpm']:.1f} rpm (sync "
            f"{d['synchronous_spin_rpm']:.1f}) touched {100 * d['stems_touched_fraction']:.1f} % "
            f"within 10 mm {100 * d['stems_within_10mm_fraction']:.1f} %  paper injury "
            f"{d['paper_injury_rate_percent']} %"
        )


if __name__ == "__main__":
    main()
