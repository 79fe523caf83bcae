"""Fitted colour index against the fixed indices, on held-out real images (issue 13).

    python studies/colour_index/run.py [--data ../shared/data] [--folds 5] [--steps 300] [--quick]

Image-level k-fold on carrotweed (true RGB) and cwfid (false colour R/NIR/R, masks inverted):
in each fold the index (:func:`wdopt.vision.fitted_index.fit_colour_index`, seed 0) is fitted on
the training images and scored on the held-out ones, beside the fixed indices of
:mod:`wdopt.vision.ops` (ExG, Li's modified ExG, ExG - ExR; Otsu, and the fixed zero threshold
for mExG and ExG - ExR). Also the carrotweed index (fitted on all 20) applied to cwfid unchanged.
Scores per held-out image: plant IoU, soil IoU, pixel accuracy; the fold's figure is the mean over
its held-out images. Timing: apply vs ExG + Otsu on a 640x480 frame, median of many runs.

Writes ``out/results.json``, ``out/tables.md`` and ``out/fitted_carrotweed.json`` (the index of
all 20 carrotweed images, for ``Xiong2017Options(index="fitted", fitted_index_path=...)``).
The data are read in place, never copied.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from wdopt.vision import ops
from wdopt.vision.fitted_index import FittedIndex, fit_colour_index

ROOT = Path(__file__).resolve().parents[2]
FIXED = [("exg", "otsu"), ("mexg", "otsu"), ("mexg", "fixed"), ("exgr", "otsu"), ("exgr", "fixed")]
FITTED = {"fitted rgb": ("r", "g", "b"), "fitted rgb+sv": ("r", "g", "b", "s", "v")}


def load(data: Path, name: str) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Return (name, BGR image, bool plant mask) of every image of a dataset."""
    out = []
    if name == "carrotweed":
        for p in sorted((data / name / "images").glob("*.png")):
            m = cv2.imread(str(data / name / "vegetation_masks" / p.name), cv2.IMREAD_GRAYSCALE)
            out.append((p.stem, cv2.imread(str(p)), m > 0))
    else:  # cwfid: 0 = plant
        for p in sorted((data / name / "images").glob("*_image.png")):
            mp = data / name / "masks" / p.name.replace("_image", "_mask")
            out.append((p.stem, cv2.imread(str(p)), cv2.imread(str(mp), cv2.IMREAD_GRAYSCALE) == 0))
    return out


def scores(pred: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """Plant IoU, soil IoU and pixel accuracy of a predicted mask."""
    p = pred > 0

    def iou(a: np.ndarray, b: np.ndarray) -> float:
        return float((a & b).sum() / max(int((a | b).sum()), 1))

    return {
        "plant_iou": iou(p, ref),
        "soil_iou": iou(~p, ~ref),
        "accuracy": float((p == ref).mean()),
    }


def methods(fits: dict[str, FittedIndex]) -> dict[str, Any]:
    """Name -> mask function of every method compared."""
    out: dict[str, Any] = {
        f"{i}+{t}": (lambda im, i=i, t=t: ops.plant_mask(im, index=i, threshold=t))
        for i, t in FIXED
    }
    out.update({k: f.apply for k, f in fits.items()})
    return out


def kfold(items: list, folds: int, steps: int, per_image: int) -> list[dict[str, Any]]:
    """Per fold: held-out names, fitted indices, fit seconds and mean scores per method."""
    order = np.random.default_rng(0).permutation(len(items))
    rows = []
    for k, held in enumerate(np.array_split(order, folds)):
        train = [items[i] for i in order if i not in set(held.tolist())]
        fits, secs = {}, {}
        for name, feats in FITTED.items():
            t0 = time.perf_counter()
            fits[name] = fit_colour_index(
                [t[1] for t in train], [t[2] for t in train], seed=0, steps=steps,
                features=feats, per_image=per_image,
            )  # fmt: skip
            secs[name] = time.perf_counter() - t0
        per: dict[str, dict[str, float]] = {}
        for mname, fn in methods(fits).items():
            s = [scores(fn(items[i][1]), items[i][2]) for i in held]
            per[mname] = {key: float(np.mean([x[key] for x in s])) for key in s[0]}
        rows.append({"fold": k, "held_out": [items[i][0] for i in held], "scores": per,
                     "fit_s": secs, "fits": {n: f.to_dict() for n, f in fits.items()}})  # fmt: skip
    return rows


def timing(frame: np.ndarray, fits: dict[str, FittedIndex], runs: int) -> dict[str, float]:
    """Median milliseconds per call of each mask function on one frame."""
    fns = methods(fits)
    fns["mexg+fixed (division-free fast path)"] = fns.pop("mexg+fixed")
    out = {}
    for name, fn in fns.items():
        if name.startswith("mexg+fixed"):
            fn = lambda im: ops.plant_mask(im, index="mexg", threshold="fixed")  # noqa: E731
        fn(frame)
        t = []
        for _ in range(runs):
            t0 = time.perf_counter()
            fn(frame)
            t.append(time.perf_counter() - t0)
        out[name] = 1e3 * float(np.median(t))
    return out


def table(rows: list[dict[str, Any]], key: str) -> str:
    """Markdown table: method x fold (+ mean) of one score."""
    names = list(rows[0]["scores"])
    head = "| method | " + " | ".join(f"fold {r['fold']}" for r in rows) + " | mean |"
    lines = [head, "|" + "---|" * (len(rows) + 2)]
    for n in names:
        v = [r["scores"][n][key] for r in rows]
        lines.append(f"| {n} | " + " | ".join(f"{x:.3f}" for x in v) + f" | **{np.mean(v):.3f}** |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--per-image", type=int, default=20000)
    ap.add_argument("--runs", type=int, default=300)
    ap.add_argument("--quick", action="store_true", help="2 folds, 30 steps, 20 timing runs")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "out")
    a = ap.parse_args()
    if a.quick:
        a.folds, a.steps, a.runs = 2, 30, 20
    a.out.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {"folds": a.folds, "steps": a.steps, "per_image": a.per_image}
    md = ["# Fitted colour index vs fixed indices (held-out images)\n"]
    cw = load(a.data, "carrotweed")
    full = {
        n: fit_colour_index([t[1] for t in cw], [t[2] for t in cw], seed=0, steps=a.steps,
                            features=f, per_image=a.per_image)
        for n, f in FITTED.items()
    }  # fmt: skip
    full["fitted rgb"].save(a.out / "fitted_carrotweed.json")
    for ds in ("carrotweed", "cwfid"):
        items = cw if ds == "carrotweed" else load(a.data, ds)
        rows = kfold(items, a.folds, a.steps, a.per_image)
        res[ds] = rows
        md.append(f"## {ds}: {len(items)} images, {a.folds} folds\n")
        for key in ("plant_iou", "soil_iou", "accuracy"):
            md += [f"### {key}\n", table(rows, key), ""]
        fit_s = {n: float(np.mean([r["fit_s"][n] for r in rows])) for n in FITTED}
        fit_txt = json.dumps({k: round(v, 2) for k, v in fit_s.items()})
        md.append(f"Fit time per fold (s, mean, 1 process on a shared CPU): {fit_txt}\n")
        if ds == "cwfid":
            cross = {n: float(np.mean([scores(f.apply(t[1]), t[2])["plant_iou"] for t in items]))
                     for n, f in full.items()}  # fmt: skip
            res["cwfid_with_carrotweed_fit"] = cross
            md.append(f"carrotweed-fitted index applied to cwfid, plant IoU: {cross}\n")
    frame = cv2.resize(cw[0][1], (640, 480), interpolation=cv2.INTER_AREA)
    res["timing_ms_640x480"] = timing(frame, full, a.runs)
    md += [f"## Mask time on a 640x480 frame (median ms, {a.runs} runs)\n",
           "| method | ms |", "|---|---|"]  # fmt: skip
    md += [f"| {k} | {v:.3f} |" for k, v in res["timing_ms_640x480"].items()]
    res["fitted_all_carrotweed"] = {n: f.to_dict() for n, f in full.items()}
    (a.out / "results.json").write_text(json.dumps(res, indent=1) + "\n")
    (a.out / "tables.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
