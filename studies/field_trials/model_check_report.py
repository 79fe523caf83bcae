"""The model side of ``model_check.py report``: pooled trial rates per design, the expected-outcome
model at the same designs, and the comparison (values and the radius derivative)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from model_check import DESIGNS, design_rig, trial_options

ERROR_TRIALS = 12  # trials per design to measure the stem position error the model takes


def _key(rate: str) -> str:
    """The model's name of a rate: P_C -> E_PC."""
    return "E_" + rate.replace("_", "")


def wilson(k: int, n: int) -> tuple[float, float]:
    from wdopt.trial.result import wilson_95

    return wilson_95(k, n)


def pooled(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Pooled rates with Wilson intervals, and the per-trial mean with its Student interval."""
    from wdopt.trial.result import t95

    out: dict[str, Any] = {"trials": len(records)}
    for rate, (num, den) in {"P_C": ("weeds_removed", "weeds"),
                             "P_D": ("crops_damaged", "crops")}.items():  # fmt: skip
        k = sum(r["counts"][num] for r in records)
        n = sum(r["counts"][den] for r in records)
        per = np.array([r["counts"][num] / r["counts"][den] for r in records
                        if r["counts"][den] > 0])  # fmt: skip
        half = t95(len(per) - 1) * per.std(ddof=1) / math.sqrt(len(per))
        m = float(per.mean())
        out[rate] = {"pooled": k / n, "wilson95": list(wilson(k, n)), "k": k, "n": n,
                     "trial_mean": m, "trial_mean_ci95": [m - half, m + half]}  # fmt: skip
    return out


def measured_error(name: str) -> tuple[float, float]:
    """(bias, sd) of the stems' along-row error at the pass over ERROR_TRIALS fresh trials
    (seeds 10_000 + i, so independent of the compared trials), pooled (within and between
    trials: the odometry slip differs per trial)."""
    from wdopt.trial import run_trial

    radius, speed = DESIGNS[name]
    rig = design_rig(radius)
    means, sds = [], []
    for i in range(ERROR_TRIALS):
        o = run_trial(rig, trial_options(speed), 10_000 + i).outcome
        if math.isfinite(o["stem_error_sd_m"]):
            means.append(o["stem_error_mean_m"])
            sds.append(o["stem_error_sd_m"])
    m = np.array(means)
    return float(m.mean()), float(math.sqrt(np.mean(np.square(sds)) + m.var()))


def model_at(name: str, bias: float, sd: float) -> dict[str, float]:
    import jax
    import jax.numpy as jnp

    from wdopt.models import outcome as om

    radius, speed = DESIGNS[name]
    rig = design_rig(radius)
    opts = trial_options(speed)
    stats = om.row_stats_from_trial(rig, opts, error_x_m=sd, speed_m_per_s=speed)
    stats = stats.__class__(**{**{f: getattr(stats, f) for f in stats.__dataclass_fields__},
                               "bias_x_m": bias})  # fmt: skip

    def f(r: Any) -> Any:
        import equinox as eqx

        rotor = eqx.tree_at(lambda b: b.radius_m, rig.blade, r)
        pc, pd = om.expected_tine_outcome(rotor, stats, speed)
        return jnp.stack([pc, pd])

    val = np.asarray(f(jnp.asarray(radius)))
    jac = np.asarray(jax.jacfwd(f)(jnp.asarray(radius)))
    return {
        "E_PC": float(val[0]),
        "E_PD": float(val[1]),
        "dE_PC_dR_per_m": float(jac[0]),
        "dE_PD_dR_per_m": float(jac[1]),
        "error_bias_m": bias,
        "error_sd_m": sd,
    }


def report(trials_file: Path, out: Path) -> dict[str, Any]:
    import jax

    jax.config.update("jax_enable_x64", True)
    recs: dict[str, list[dict[str, Any]]] = {d: [] for d in DESIGNS}
    for line in trials_file.read_text().splitlines():
        r = json.loads(line)
        recs[r["design"]].append(r)
    seeds = sorted(set.intersection(*({r["seed"] for r in v} for v in recs.values())))
    res: dict[str, Any] = {"trials_per_design": len(seeds), "designs": {}}
    for name in DESIGNS:
        common = [r for r in recs[name] if r["seed"] in set(seeds)]
        trial = pooled(common)
        bias, sd = measured_error(name)
        model = model_at(name, bias, sd)
        inside = {k: trial[k]["wilson95"][0] <= model[_key(k)] <= trial[k]["wilson95"][1]
                  for k in ("P_C", "P_D")}  # fmt: skip
        res["designs"][name] = {"trial": trial, "model": model, "model_inside_ci": inside}
    # Radius derivative at 120 mm, 0.45 m/s: trials' secant over 100-140 mm (common seeds), the
    # model's secant over the same radii and its derivative at 120 mm.
    a, b, c = (res["designs"][k] for k in ("R100_v0.45", "R120_v0.45", "R140_v0.45"))
    grad: dict[str, Any] = {}
    for k in ("P_C", "P_D"):
        lo = {r["seed"]: r for r in recs["R100_v0.45"]}
        hi = {r["seed"]: r for r in recs["R140_v0.45"]}
        num, den = ("weeds_removed", "weeds") if k == "P_C" else ("crops_damaged", "crops")
        diffs = np.array([hi[s]["counts"][num] / max(hi[s]["counts"][den], 1)
                          - lo[s]["counts"][num] / max(lo[s]["counts"][den], 1)
                          for s in seeds]) / 0.04  # fmt: skip
        se = diffs.std(ddof=1) / math.sqrt(len(diffs))
        grad[k] = {"trial_secant_per_m": float(diffs.mean()),
                   "trial_secant_ci95": [float(diffs.mean() - 1.96 * se),
                                         float(diffs.mean() + 1.96 * se)],
                   "model_secant_per_m": (c["model"][_key(k)] - a["model"][_key(k)]) / 0.04,
                   "model_d_dR_at_120mm_per_m": b["model"][f"d{_key(k)}_dR_per_m"]}  # fmt: skip
    res["radius_derivative"] = grad
    out.mkdir(parents=True, exist_ok=True)
    (out / "model_check.json").write_text(json.dumps(res, indent=1) + "\n")
    lines = [f"Model vs {len(seeds)} simulated trials per design (2 m rows, 40 weeds/m2, default "
             "disturbances; rates pooled over the trials, Wilson 95 % intervals)", "",
             "| design | trial P_C | model E[P_C] | trial P_D | model E[P_D] | stem error "
             "bias / sd (mm) |", "|---|---|---|---|---|---|"]  # fmt: skip
    for name, d in res["designs"].items():
        t, m = d["trial"], d["model"]

        def cell(k: str, t: dict[str, Any] = t) -> str:
            lo, hi = t[k]["wilson95"]
            return f"{100 * t[k]['pooled']:.2f} % ({100 * lo:.2f}-{100 * hi:.2f})"

        def mark(k: str, d: dict[str, Any] = d) -> str:
            return "" if d["model_inside_ci"][k] else " (outside)"

        lines.append(f"| {name} | {cell('P_C')} | {100 * m['E_PC']:.2f} %{mark('P_C')} | "
                     f"{cell('P_D')} | {100 * m['E_PD']:.2f} %{mark('P_D')} | "
                     f"{1e3 * m['error_bias_m']:+.1f} / {1e3 * m['error_sd_m']:.1f} |")  # fmt: skip
    lines += ["", "Radius derivative at 0.45 m/s (per metre of tine radius):", "",
              "| rate | trials, secant 100-140 mm (95 % CI) | model secant | model d/dR, 120 mm |",
              "|---|---|---|---|"]  # fmt: skip
    for k, g in grad.items():
        lines.append(f"| {k} | {g['trial_secant_per_m']:.3f} ({g['trial_secant_ci95'][0]:.3f} to "
                     f"{g['trial_secant_ci95'][1]:.3f}) | {g['model_secant_per_m']:.3f} | "
                     f"{g['model_d_dR_at_120mm_per_m']:.3f} |")  # fmt: skip
    (out / "model_check.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return res
