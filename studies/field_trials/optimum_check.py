"""Trials at the outcome design problems' optima against the rigs' own designs (issue 11).

    python studies/field_trials/optimum_check.py [--trials N] [--only li,zhang] [--out DIR]

- Li 2015 ``camera_cut``: solves the problem (AL), then runs trials with the problem's noise
  (10 mm / 0.5 deg bounce, 3 % speed jitter, 0.5 % odometry slip) at the rig's camera pose and at
  the optimum: crops cut, and the crop distance and offset errors at the blades beside the
  model's position sigmas (:func:`wdopt.models.outcome.crop_position_sigma_m`) at each pose.
- Zhang 2025 ``tine_outcome``: solves it (AL), then runs trials over the paper's four speeds at
  the rig's design and at the optimum: P_C and P_D per speed beside the model's E[P_C], E[P_D].

Writes ``out/optimum_check.json`` and ``out/optimum_check.md``.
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
RIGS = ROOT / "rigs"


def solve(rig_path: Path, problem: str) -> tuple[Any, Any, dict[str, Any]]:
    """The rig at the problem's AL optimum, the outcome, and a summary."""
    import jax.numpy as jnp

    from wdopt import rigs
    from wdopt.design import optimise
    from wdopt.design.problem import apply_variables
    from wdopt.design.problems import load_problem_file, problem_file_for

    rig = rigs.load(rig_path)
    spec = load_problem_file(problem_file_for(rig_path))[problem]
    t0 = time.perf_counter()
    out = optimise(rig, spec, solver="al")
    c, sol = out.compiled, out.solution
    best = apply_variables(c.problem.rig, c.resolved, jnp.asarray(sol.x_si))
    summary = {"x_si": [float(v) for v in sol.x_si], "paths": [v.path for v in spec.variables],
               "objective": float(sol.objective), "status": sol.status, "choice": out.choice,
               "wall_s": time.perf_counter() - t0}  # fmt: skip
    return best, out, summary


def _mean(runs: list[Any], key: str) -> float:
    vals = [r.outcome[key] for r in runs if math.isfinite(r.outcome.get(key, math.nan))]
    return sum(vals) / len(vals) if vals else math.nan


def li(trials: int) -> dict[str, Any]:
    from wdopt import rigs
    from wdopt.design.problems import camera_cut as cc
    from wdopt.trial import TrialOptions, run_trials

    path = RIGS / "li2015_intrarow.toml"
    rig = rigs.load(path)
    best, out, summary = solve(path, "camera_cut")
    opts = TrialOptions(length_m=5.0, speed_m_per_s=1.5 / 3.6, height_vibration_m=0.01,
                        tilt_vibration_rad=math.radians(0.5), speed_jitter_rel=0.03,
                        odometry_scale_rel=0.005)  # fmt: skip
    res: dict[str, Any] = {"solve": summary, "poses": {}}
    for name, r in (("rig", rig), ("optimum", best)):
        cam = r.camera
        sx, sy, bias = (float(v) for v in cc.position_sigmas(r, out.compiled.params()))
        runs = run_trials(r, opts, trials=trials, seed=100)
        counts: dict[str, int] = {}
        for run in runs:
            for k, v in run.counts.items():
                counts[k] = counts.get(k, 0) + int(v)
        res["poses"][name] = {
            "tilt_deg": math.degrees(float(cam.tilt_rad)), "height_m": float(cam.mount_height_m),
            "model_sigma_x_m": sx, "model_sigma_y_m": sy, "model_bias_x_m": bias,
            "crops": counts.get("crops", 0), "crops_cut": counts.get("crops_cut", 0),
            "correct_recognition_rate": _mean(runs, "correct_recognition_rate"),
            "distance_error_sd_m": _mean(runs, "distance_error_sd_m"),
            "distance_error_mean_m": _mean(runs, "distance_error_mean_m"),
            "lateral_offset_error_sd_m": _mean(runs, "lateral_offset_error_sd_m"),
        }  # fmt: skip
    return res


def zhang(trials: int) -> dict[str, Any]:
    import jax

    from wdopt import rigs
    from wdopt.models import outcome as om
    from wdopt.trial import TrialOptions, run_trials

    path = RIGS / "zhang2025_corn.toml"
    rig = rigs.load(path)
    best, _, summary = solve(path, "tine_outcome")
    speeds = (0.30, 0.40, 0.45, 0.55)
    opts = TrialOptions(length_m=4.0, weeds_per_m2=40.0)
    res: dict[str, Any] = {"solve": summary, "designs": {}}
    for name, r in (("rig", rig), ("optimum", best)):
        runs = run_trials(r, opts, trials=trials, seed=100, speeds_m_per_s=speeds)
        rows = {}
        for v in speeds:
            group = [x for x in runs if x.speed_m_per_s == v]
            k = {c: sum(x.counts[c] for x in group) for c in group[0].counts}
            err = _mean(group, "stem_error_sd_m")
            stats = om.row_stats_from_trial(r, opts, error_x_m=err, speed_m_per_s=v)
            pc, pd = om.expected_tine_outcome(r.blade, stats, v, jax.random.PRNGKey(0))
            rows[f"{v:.2f}"] = {"P_C": k["weeds_removed"] / max(k["weeds"], 1),
                                "P_D": k["crops_damaged"] / max(k["crops"], 1),
                                "crops": k["crops"], "E_PC": float(pc), "E_PD": float(pd),
                                "stem_error_sd_m": err}  # fmt: skip
        res["designs"][name] = {"radius_m": float(r.blade.radius_m), "tine_count":
                                int(r.blade.tine_count), "speeds": rows}  # fmt: skip
    return res


def table(res: dict[str, Any]) -> str:
    lines: list[str] = []
    if "li" in res:
        s = res["li"]["solve"]
        lines += [f"## Li camera_cut: optimum (SI) {s['x_si']} ({', '.join(s['paths'])}), "
                  f"objective {s['objective']:.3f} (-log10 miss), {s['status']}", "",
                  "| pose | tilt (deg) | height (m) | model sigma_x / sigma_y (mm) | trial "
                  "distance error sd (mm) | offset error sd (mm) | crops cut / crops |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
        for name, p in res["li"]["poses"].items():
            lines.append(
                f"| {name} | {p['tilt_deg']:.2f} | {p['height_m']:.3f} | "
                f"{1e3 * p['model_sigma_x_m']:.1f} / {1e3 * p['model_sigma_y_m']:.1f} | "
                f"{1e3 * p['distance_error_sd_m']:.1f} | {1e3 * p['lateral_offset_error_sd_m']:.1f}"
                f" | {p['crops_cut']} / {p['crops']} |"
            )
        lines.append("")
    if "zhang" in res:
        s = res["zhang"]["solve"]
        lines += [f"## Zhang tine_outcome: optimum (SI) {s['x_si']} ({', '.join(s['paths'])}), "
                  f"choice {s['choice']}, objective {s['objective']:.4f}, {s['status']}", "",
                  "| design | speed (m/s) | trial P_C | model E[P_C] | trial P_D | model E[P_D] |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for name, d in res["zhang"]["designs"].items():
            for v, row in d["speeds"].items():
                lines.append(f"| {name} (R {1e3 * d['radius_m']:.0f} mm, {d['tine_count']} "
                             f"tines) | {v} | {100 * row['P_C']:.1f} % | {100 * row['E_PC']:.1f} % "
                             f"| {100 * row['P_D']:.2f} % ({row['crops']} crops) | "
                             f"{100 * row['E_PD']:.2f} % |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--only", default="li,zhang")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "out")
    a = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    from wdopt import _jax_cache

    _jax_cache.enable()
    only = {s.strip() for s in a.only.split(",")}
    res: dict[str, Any] = {"trials": a.trials}
    if "li" in only:
        res["li"] = li(a.trials)
    if "zhang" in only:
        res["zhang"] = zhang(a.trials)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "optimum_check.json").write_text(json.dumps(res, indent=1) + "\n")
    (a.out / "optimum_check.md").write_text(table(res))
    print(table(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
