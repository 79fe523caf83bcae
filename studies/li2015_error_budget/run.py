"""Li 2015 error budget: does a camera tilt or height bias explain Table 1's systematic error?

Usage:
    python studies/li2015_error_budget/run.py [--quick] [--out DIR]

Runs three study files with the sweep engine (:func:`wdopt.sweep.runner.run_study`):
``table1.study.toml`` (the bias errors at Table 1's 30 disc positions, from which Table 1's
systematic distance error is fitted by a tilt and a height bias), ``budget.study.toml`` (the RMS
error and the mean distance bias over tilt, height, their vibration and the biases, with Sobol
and DGSM indices) and ``trial_bias.study.toml`` (the closed-loop field trial with the camera
mounted off its modelled pose). Then draws the figures and writes results.json from the stored
results, into --out (default: this folder's out/). ``--quick`` runs smoke-size copies.
"""

from __future__ import annotations

import argparse
import csv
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

# Li 2015 Table 1 (mm): manual and system distances of the three discs, the lateral offset, and
# the location error = manual - system. Data 6's offset error is listed as 7.0 although its
# offsets are 70.5 and -77.5 (a sign lost in one column): we use the listed errors.
MAN_D = [[289.0, 240.0, 492.0, 443.5, 359.0, 331.0, 248.0, 321.0, 317.0, 232.0],
         [292.0, 288.0, 495.0, 442.0, 354.0, 337.5, 247.0, 325.0, 318.0, 227.5],
         [294.5, 337.5, 498.0, 438.0, 350.0, 341.0, 245.5, 329.0, 320.0, 223.5]]  # fmt: skip
MAN_OFFSET = [46.0, -65.0, 57.5, 36.0, 55.0, 70.5, -52.5, -86.0, 60.0, 82.0]
ERR_D = [[-11.0, -12.0, 2.0, -3.0, -5.0, -12.0, -12.0, -11.0, -9.0, -12.0],
         [-10.0, -8.0, -1.0, -1.0, -6.5, -9.0, -11.0, -9.0, -8.0, -14.5],
         [-13.5, -6.5, -2.0, -3.0, -10.0, -12.5, -14.5, -11.0, -12.0, -14.5]]  # fmt: skip
ERR_OFFSET = [10.5, 10.5, 6.5, 0.5, 11.5, 7.0, 8.5, 7.0, -1.5, 8.5]
DISC_Y_M = (0.5, 0.0, -0.5)  # discs 1-3, left to right in the image (machine +y is left)
UNIT_TILT_DEG, UNIT_HEIGHT_MM = 1.0, 100.0  # the table study's unit biases

QUICK = {
    "budget": [("samples = 4096", "samples = 256"), ("chunk = 4096", "chunk = 256"),
               ("sobol_base = 1024", "sobol_base = 64"), ("dgsm = 1024", "dgsm = 64")],
    "trial_bias": [("values = [-0.5, 0.0, 0.5]", "values = [0.0, 0.5]"),
                   ("values = [-100.0, 0.0, 100.0]", "values = [0.0]"),
                   ("length_m = 4.0", "length_m = 1.5")],
}  # fmt: skip


def write_points(path: Path) -> None:
    """Table 1's disc positions, each at no bias and at each unit bias (table1.study.toml)."""
    rows = []
    for bias in ((0.0, 0.0), (UNIT_TILT_DEG, 0.0), (0.0, UNIT_HEIGHT_MM)):
        for j in range(3):
            for k in range(10):
                rows.append((MAN_D[j][k], MAN_OFFSET[k] + 1000.0 * DISC_Y_M[j], *bias))
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["params.crop_distance_mm", "params.crop_lateral_mm", "params.tilt_bias_deg",
                    "params.height_bias_mm"])  # fmt: skip
        w.writerows(rows)


def study_file(name: str, out: Path, quick: bool) -> Path:
    """A copy of ``name.study.toml`` in ``out/studies`` with absolute paths (smoke-size if
    ``quick``), so the run does not depend on the working directory."""
    text = (HERE / f"{name}.study.toml").read_text()
    text = text.replace('rig = "../../rigs/', f'rig = "{RIGS}/')
    if quick:
        for old, new in QUICK.get(name, []):
            assert old in text, (name, old)
            text = text.replace(old, new)
    d = out / "studies"
    d.mkdir(parents=True, exist_ok=True)
    if name == "table1":
        write_points(d / "table1_points.csv")
    p = d / f"{name}.study.toml"
    p.write_text(text)
    return p


def fit_table1(frame: Any) -> dict[str, Any]:
    """Least-squares tilt and height biases that best explain Table 1's distance errors."""
    e = np.array(frame["crop_distance_error_at_m"], float).reshape(3, 30)
    lat = np.array(frame["crop_lateral_error_at_m"], float).reshape(3, 30)
    rms = np.array(frame["crop_position_error_at_rms_m"], float)[:30]
    base, j_tilt, j_height = e[0], (e[1] - e[0]) / UNIT_TILT_DEG, (e[2] - e[0]) / UNIT_HEIGHT_MM
    # Li's error is manual - system = -(estimate - truth), the model's sign.
    y = -1e-3 * np.array(ERR_D, float).reshape(30) - base
    y_lat = -1e-3 * np.array(ERR_OFFSET, float)
    out: dict[str, Any] = {"table1_distance_error_mean_mm": float(1e3 * -y.mean()),
                           "table1_distance_error_sd_mm": float(1e3 * y.std(ddof=1)),
                           "table1_offset_error_mean_mm": float(-1e3 * y_lat.mean()),
                           "table1_offset_error_sd_mm": float(1e3 * y_lat.std(ddof=1)),
                           "model_random_rms_at_discs_mm": float(1e3 * rms.mean())}  # fmt: skip
    jl = {
        "tilt": (lat[1] - lat[0])[10:20] / UNIT_TILT_DEG,  # the middle disc: the offset
        "height": (lat[2] - lat[0])[10:20] / UNIT_HEIGHT_MM,
    }
    jd = {"tilt": j_tilt, "height": j_height}
    for name, keys in {"tilt": ["tilt"], "height": ["height"],
                       "tilt+height": ["tilt", "height"]}.items():  # fmt: skip
        a = np.stack([jd[k] for k in keys], axis=1)
        coef, *_ = np.linalg.lstsq(a, y, rcond=None)
        resid = y - a @ coef
        r: dict[str, Any] = {
            "residual_rms_mm": float(1e3 * np.sqrt(np.mean(resid**2))),
            "explained_fraction_of_mean_square": float(1.0 - np.mean(resid**2) / np.mean(y**2)),
            # The same biases' lateral error at the middle disc (Li's sign) against Table 1's.
            "offset_error_mean_predicted_mm": float(
                -1e3 * np.mean(sum(c * jl[k] for k, c in zip(keys, coef, strict=True)))
            ),
        }
        for k, c in zip(keys, coef, strict=True):
            r["tilt_bias_deg" if k == "tilt" else "height_bias_mm"] = float(c)
        out[name] = r
        if name == "tilt+height":
            out["_plot"] = {"d": np.array(MAN_D).reshape(30).tolist(), "y": y.tolist(),
                            "fit": (a @ coef).tolist()}  # fmt: skip
    out["no_bias_residual_rms_mm"] = float(1e3 * np.sqrt(np.mean(y**2)))
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke-size studies")
    ap.add_argument("--out", type=Path, default=HERE / "out")
    args = ap.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"quick": bool(args.quick), "seconds": {}}
    frames = {}
    for name in ("table1", "budget", "trial_bias"):
        t0 = time.perf_counter()
        d = out / name
        if d.exists():
            shutil.rmtree(d)
        run_study(study_file(name, out, args.quick), d, progress=False)
        frames[name], _ = load_results(d)
        shutil.rmtree(d / "raw.zarr", ignore_errors=True)  # the chunk store: for --resume only
        results["seconds"][name] = round(time.perf_counter() - t0, 1)
    fit = fit_table1(frames["table1"])
    plot = fit.pop("_plot")
    results["table1"] = fit
    results["budget"] = budget_summary(frames["budget"], out / "budget")
    results["trial"] = trial_summary(frames["trial_bias"], frames["table1"])
    figures(plot, frames, out)
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    return results


def budget_summary(frame: Any, d: Path) -> dict[str, Any]:
    """Spread of the budget outputs and the Sobol/DGSM indices the engine wrote."""
    sens = json.loads((d / "sensitivity.json").read_text())
    rig = next(iter(sens["rigs"].values()))
    out: dict[str, Any] = {"samples": len(frame)}
    for name in ("crop_position_error_budget_rms_m", "crop_distance_bias_mean_m"):
        v = np.asarray(frame[name], float)
        per = rig["outputs"][name]
        out[name] = {
            "p5_p50_p95_mm": [float(1e3 * q) for q in np.percentile(v, [5, 50, 95])],
            "S1": dict(zip(rig["variables"], per["S1"], strict=True)),
            "ST": dict(zip(rig["variables"], per["ST"], strict=True)),
            "dgsm_nu_scaled": dict(zip(rig["variables"], per["dgsm_nu_scaled"], strict=True)),
        }
    return out


def trial_summary(frame: Any, table: Any) -> dict[str, Any]:
    """Each trial's distance error change from the unbiased trial, beside the model's slope."""
    f = frame.copy()
    cols = {"trial.camera_tilt_bias_deg": "tilt_bias_deg",
            "trial.camera_height_bias_mm": "height_bias_mm"}  # fmt: skip
    f = f.rename(columns=cols)
    zero = f[(f.tilt_bias_deg == 0.0) & (f.height_bias_mm == 0.0)]
    e0 = float(zero["distance_error_mean_m"].iloc[0])
    rows = []
    for _, r in f.iterrows():
        rows.append(
            {
                "tilt_bias_deg": float(r.tilt_bias_deg),
                "height_bias_mm": float(r.height_bias_mm),
                "distance_error_mean_mm": float(1e3 * r.distance_error_mean_m),
                "shift_from_unbiased_mm": float(1e3 * (r.distance_error_mean_m - e0)),
                "lateral_offset_error_mean_mm": float(1e3 * r.lateral_offset_error_mean_m),
            }
        )
    e = np.array(table["crop_distance_error_at_m"], float).reshape(3, 30)
    return {
        "rows": rows,
        "unbiased_distance_error_mean_mm": 1e3 * e0,
        "model_mm_per_deg_tilt_at_table1_discs": float(1e3 * np.mean(e[1] - e[0])),
        "model_mm_per_100mm_height_at_table1_discs": float(1e3 * np.mean(e[2] - e[0])),
    }


def figures(plot: dict[str, Any], frames: dict[str, Any], out: Path) -> None:
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    d = np.array(plot["d"])
    ax.plot(d, 1e3 * np.array(plot["y"]), "o", label="Table 1 (system - manual)")
    order = np.argsort(d)
    ax.plot(d[order], 1e3 * np.array(plot["fit"])[order], "-", label="tilt + height bias fit")
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set(xlabel="crop distance ahead of the blades, mm", ylabel="distance error, mm",
           title="Table 1's distance error and the pose-bias fit")  # fmt: skip
    ax.legend()
    b = frames["budget"]
    sc = bx.scatter(b["params.tilt_bias_deg"], 1e3 * b["crop_distance_bias_mean_m"], s=4,
                    c=b["params.height_bias_mm"], cmap="coolwarm")  # fmt: skip
    fig.colorbar(sc, ax=bx, label="height bias, mm")
    bx.set(xlabel="tilt bias, deg", ylabel="mean distance error at the blades, mm",
           title="budget study: bias error over camera_accuracy's points")  # fmt: skip
    fig.savefig(out / "table1_fit.png", dpi=110)


if __name__ == "__main__":
    res = main()
    print(json.dumps({k: v for k, v in res.items() if k != "budget"}, indent=2))
