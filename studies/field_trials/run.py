"""Field trials in simulation: the three papers' field tests beside ours (issue 11).

    python studies/field_trials/run.py [--trials N] [--quick] [--out DIR] [--only li,xiong,zhang]

- Li 2015 Table 1 (location error of the crop distance to the blades and of the lateral offset,
  within +-15 mm) and Table 2 (correct recognition rate > 95 % at 1.5 km/h, weeds 126 per m2 on
  30 April and 266 per m2 on 6 May): trials of rigs/li2015_intrarow.toml at 1.5 km/h at both
  densities, plus crops cut and weeds removed in the discs' bands.
- Xiong 2017 Table 1 and the tray (36 weeds in 41.31 s, 97 % hit rate, 1.97 mm mean pointing
  error): trials of the tray.
- Zhang 2025 Table 2 (weed control and seedling damage at 0.30 / 0.40 / 0.45 / 0.55 m/s, five
  repeats over a 16 m test area): trials at the four speeds, and the weed control rate against the
  tine's working width (the width a tine uproots weeds in, which the paper does not give).

Trial i uses seed i at every speed and density (common random numbers). Writes
``out/results.json`` (every trial and the per-speed statistics), ``out/tables.md`` (ours beside
the papers') and a figure of one trial per paper. ``--quick``: one short trial each (the test).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from wdopt import rigs  # noqa: E402
from wdopt.trial import TrialOptions, run_trials, summarise  # noqa: E402
from wdopt.trial.figures import plot_trial  # noqa: E402

RIGS = ROOT / "rigs"
LI_SPEED = 1.5 / 3.6  # (paper) field tests at about 1.5 km/h
LI_DENSITIES = (126.0, 266.0)  # (paper) weeds per m2, 30 April and 6 May
ZHANG_SPEEDS = (0.30, 0.40, 0.45, 0.55)  # (paper) Table 2
ZHANG_LENGTH_M = 16.0  # (paper) test area
ZHANG_WEEDS_PER_M2 = 40.0  # our choice: the paper counts weeds but gives no density
WORKING_WIDTHS_M = (0.01, 0.02, 0.04, 0.06, 0.08)
PAPER = {
    "li": {"correct_recognition_rate": "95.1-98.4 % (Table 2)",
           "distance_error": "-14.5 to +2.0 mm, mean -9.1 mm (Table 1, 30 readings)",
           "offset_error": "-1.5 to +11.5 mm (Table 1)"},
    "xiong": {"hit_rate": "97 %", "pointing_error_mean_m": "1.97 mm",
              "tray_time_s": "41.31 s for 36 weeds"},
    "zhang": {0.30: (91.2, 1.5, 2.21, 0.18), 0.40: (91.9, 1.2, 2.15, 0.15),
              0.45: (92.6, 0.9, 2.05, 0.10), 0.55: (90.6, 1.8, 2.35, 0.25)},
}  # fmt: skip


def _stat(row: dict[str, Any], name: str) -> dict[str, Any]:
    return row["outcome"].get(name, {"mean": None, "sd": None, "ci95": None})


def _pct(s: dict[str, Any]) -> str:
    if s.get("mean") is None:
        return "--"
    return f"{100 * s['mean']:.1f} +- {100 * (s['sd'] or 0.0):.1f} %"


def _mm(s: dict[str, Any]) -> str:
    if s.get("mean") is None:
        return "--"
    return f"{1e3 * s['mean']:+.1f} +- {1e3 * (s['sd'] or 0.0):.1f} mm"


def li(trials: int, length_m: float, out: Path) -> dict[str, Any]:
    rig = rigs.load(RIGS / "li2015_intrarow.toml")
    res: dict[str, Any] = {}
    for density in LI_DENSITIES:
        opts = TrialOptions(length_m=length_m, weeds_per_m2=density, speed_m_per_s=LI_SPEED)
        runs = run_trials(rig, opts, trials=trials, keep_first=density == LI_DENSITIES[0])
        res[f"{density:g}"] = {"runs": [r.to_json() for r in runs], "summary": summarise(runs)}
        if runs[0].trace is not None:
            plot_trial(runs[0], out / "li2015_trial.png")
    return res


def xiong(trials: int, out: Path) -> dict[str, Any]:
    """The tray with the rig's 214 mm step (paper) and with 200 mm (the gimbals' coverage).

    No camera bounce: the robot takes its frames standing still on an indoor tray (stop-and-go).
    """
    rig = rigs.load(RIGS / "xiong2017_laser.toml")
    opts = TrialOptions(height_vibration_m=0.0, tilt_vibration_rad=0.0)
    res: dict[str, Any] = {}
    for name, step in (("step 214 mm", None), ("step 200 mm", 0.2)):
        kw = {} if step is None else {"session_options": {"step_m": step}}
        runs = run_trials(rig, opts, trials=trials, keep_first=step is None, **kw)
        if runs[0].trace is not None:
            plot_trial(runs[0], out / "xiong2017_trial.png")
        res[name] = {"runs": [r.to_json() for r in runs], "summary": summarise(runs)}
    return res


def zhang(trials: int, length_m: float, out: Path, widths: bool) -> dict[str, Any]:
    rig = rigs.load(RIGS / "zhang2025_corn.toml")
    opts = TrialOptions(length_m=length_m, weeds_per_m2=ZHANG_WEEDS_PER_M2)
    runs = run_trials(rig, opts, trials=trials, speeds_m_per_s=ZHANG_SPEEDS, keep_first=True)
    plot_trial(next(r for r in runs if r.trace is not None and r.speed_m_per_s == 0.45),
               out / "zhang2025_trial.png")  # fmt: skip
    res: dict[str, Any] = {"runs": [r.to_json() for r in runs], "summary": summarise(runs)}
    if widths:
        res["working_width"] = {}
        for w in WORKING_WIDTHS_M:
            o = opts.replace(tine_working_width_m=w, speed_m_per_s=0.45)
            res["working_width"][f"{w:g}"] = summarise(run_trials(rig, o, trials=trials))[0]
    return res


def tables(results: dict[str, Any]) -> str:
    """The markdown tables of ours beside the papers'."""
    lines: list[str] = []
    if "li" in results:
        lines += ["## Li et al. 2015 (1.5 km/h, 3 rows)", "",
                  "| weeds per m2 | correct recognition (paper 95.1-98.4 %) | recognised | "
                  "distance error (paper -14.5..+2.0 mm) | within +-15 mm | offset error "
                  "(paper -1.5..+11.5 mm) | crops cut | weeds removed in band |",
                  "|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for density, r in results["li"].items():
            row = r["summary"][0]
            lines.append(
                f"| {density} | {_pct(_stat(row, 'correct_recognition_rate'))} | "
                f"{_pct(_stat(row, 'recognition_rate'))} | "
                f"{_mm(_stat(row, 'distance_error_mean_m'))} | "
                f"{_pct(_stat(row, 'distance_error_within_15mm'))} | "
                f"{_mm(_stat(row, 'lateral_offset_error_mean_m'))} | "
                f"{_pct(_stat(row, 'crop_cut_rate'))} | {_pct(_stat(row, 'weeds_removed_rate'))} |"
            )
        lines.append("")
    if "xiong" in results:
        cases = results["xiong"]
        lines += ["## Xiong et al. 2017 (tray, 36 weeds, camera still at each stop)", "",
                  "| quantity | paper | " + " | ".join(f"ours, {c}" for c in cases) + " |",
                  "|---|---|" + "---|" * len(cases)]  # fmt: skip
        rows = [r["summary"][0] for r in cases.values()]

        def cell(row: dict[str, Any], name: str, k: float, unit: str) -> str:
            s = _stat(row, name)
            if s.get("mean") is None:
                return "--"
            return f"{k * s['mean']:.2f} +- {k * (s['sd'] or 0.0):.2f} {unit}"

        for label, paper, name, k, unit in (
            ("hit rate", "97 %", "hit_rate", 100.0, "%"),
            ("mean pointing error", "1.97 mm", "pointing_error_mean_m", 1e3, "mm"),
            ("tray time", "41.31 s", "tray_time_s", 1.0, "s"),
            ("crops hit", "(none reported)", "crop_hit_rate", 100.0, "%"),
        ):
            lines.append(f"| {label} | {paper} | "
                         + " | ".join(cell(r, name, k, unit) for r in rows) + " |")  # fmt: skip
        lines.append("")
    if "zhang" in results:
        lines += ["## Zhang et al. 2025 Table 2 (16 m, tine working width = tine width)", "",
                  "| speed (m/s) | weed control, paper | ours | seedling damage, paper | ours |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for row in results["zhang"]["summary"]:
            v = row["speed_m_per_s"]
            pc, pcs, pd, pds = PAPER["zhang"].get(round(v, 2), (math.nan,) * 4)
            lines.append(f"| {v:.2f} | {pc} +- {pcs} % | "
                         f"{_pct(_stat(row, 'weed_control_rate'))} | {pd} +- {pds} % | "
                         f"{_pct(_stat(row, 'seedling_damage_rate'))} |")  # fmt: skip
        if "working_width" in results["zhang"]:
            lines += ["", "Weed control at 0.45 m/s against the tine's working width:", "",
                      "| working width (mm) | weed control |", "|---|---|"]  # fmt: skip
            for w, row in results["zhang"]["working_width"].items():
                lines.append(f"| {1e3 * float(w):.0f} | {_pct(_stat(row, 'weed_control_rate'))} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=5, help="trials per case (paper: 5 for Zhang)")
    p.add_argument("--quick", action="store_true", help="one short trial per case (smoke)")
    p.add_argument("--only", default="li,xiong,zhang", help="comma list of li, xiong, zhang")
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "out")
    a = p.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    from wdopt import _jax_cache

    _jax_cache.enable()
    a.out.mkdir(parents=True, exist_ok=True)
    trials = 1 if a.quick else a.trials
    only = {s.strip() for s in a.only.split(",")}
    results: dict[str, Any] = {"trials": trials, "quick": a.quick}
    t0 = time.perf_counter()
    if "li" in only:
        results["li"] = li(trials, 1.5 if a.quick else 10.0, a.out)
    if "xiong" in only:
        results["xiong"] = xiong(trials, a.out)
    if "zhang" in only:
        results["zhang"] = zhang(trials, 1.5 if a.quick else ZHANG_LENGTH_M, a.out, not a.quick)
    results["wall_s"] = time.perf_counter() - t0
    (a.out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    (a.out / "tables.md").write_text(tables(results))
    print(tables(results))
    print(f"wall {results['wall_s']:.0f} s; wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
