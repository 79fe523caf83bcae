"""Cross-validation of the learned crop/weed segmenter against the Xiong 2017 shape rule.

k folds over the carrotweed IMAGES (never pixels); per fold the segmenter trains on the other
images and both separators are scored on the held-out ones:

* per-class IoU (soil, weed, crop) over the held-out pixels;
* plant-level accuracy: each true plant (8-connected component of the true vegetation, >= 40 px)
  has the majority class of its labels; it is right when the majority of its pixels that the
  separator calls plant carry that class (no plant pixel predicted: wrong);
* weed targets on a crop: the share of predicted weed centroids that land on a true crop pixel
  (:func:`wdopt.vision.evaluate.score_separation`; the learned model's centroids are those of its
  weed components of at least the Xiong pipeline's minimum area).

    python studies/learned_segmenter/run.py [--data ../shared/data/carrotweed] [--folds 5]
        [--epochs 12] [--out studies/learned_segmenter/out]

Writes out/cv.json, out/cv_table.md and out/curve_fold<k>.png (no weights).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from wdopt import rigs
from wdopt.vision import Xiong2017Pipeline, scaled_camera
from wdopt.vision.evaluate import SeparationScores, score_separation

ROOT = Path(__file__).resolve().parents[2]
CLASSES = ("soil", "weed", "crop")


def plant_accuracy(labels: np.ndarray, pred: np.ndarray, min_px: int = 40) -> tuple[int, int]:
    """Return (plants right, plants) for one image (see the module docstring)."""
    n, comp = cv2.connectedComponents((labels > 0).astype(np.uint8), connectivity=8)
    right = total = 0
    for i in range(1, n):
        region = comp == i
        if region.sum() < min_px:
            continue
        total += 1
        true = 1 if (labels[region] == 1).sum() >= (labels[region] == 2).sum() else 2
        p = pred[region]
        weed, crop = int((p == 1).sum()), int((p == 2).sum())
        if weed + crop and (1 if weed >= crop else 2) == true:
            right += 1
    return right, total


def weed_centroids(pred: np.ndarray, min_px: int) -> list[tuple[float, float]]:
    n, _, stats, cents = cv2.connectedComponentsWithStats((pred == 1).astype(np.uint8), 8)
    return [tuple(cents[i]) for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_px]


class Tally:
    """Pooled counts of one separator over images."""

    def __init__(self) -> None:
        self.inter = np.zeros(3, np.int64)
        self.union = np.zeros(3, np.int64)
        self.right = self.plants = 0
        self.sep = SeparationScores()

    def add(self, labels: np.ndarray, pred: np.ndarray, weeds: list, min_px: int) -> None:
        for k in range(3):
            self.inter[k] += int(((pred == k) & (labels == k)).sum())
            self.union[k] += int(((pred == k) | (labels == k)).sum())
        r, t = plant_accuracy(labels, pred)
        self.right, self.plants = self.right + r, self.plants + t
        self.sep = self.sep + score_separation(
            labels, pred == 2, pred == 1, weeds, min_weed_area_px=min_px
        )

    def summary(self) -> dict[str, float]:
        s = self.sep.summary()
        out = {
            f"iou_{c}": float(self.inter[k] / max(self.union[k], 1)) for k, c in enumerate(CLASSES)
        }
        out["plant_accuracy"] = self.right / max(self.plants, 1)
        out["plants"] = self.plants
        out["weed_targets"] = self.sep.targets
        out["target_on_crop"] = s["target_on_crop"]
        out["target_on_weed"] = s["target_precision"]
        out["weed_object_recall"] = s["weed_object_recall"]
        return out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "carrotweed")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--steps-per-epoch", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--width", type=int, default=8, help="UNet first-level channels")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "out")
    args = ap.parse_args()
    import torch

    from wdopt.vision.learned import (
        SegmenterConfig,
        image_folds,
        load_carrotweed,
        plot_learning_curve,
        train_segmenter,
    )

    torch.set_num_threads(1)  # 2 threads on a shared 2-core machine stall on each other
    torch.set_flush_denormal(True)
    names, images, masks = load_carrotweed(args.data)
    cam = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml").camera
    assert cam is not None
    h, w = masks[0].shape
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the size warning: these are not the rig's frames
        pipe = Xiong2017Pipeline(scaled_camera(cam, w, h))
    min_px = int(np.ceil(pipe.options.min_area_m2 / pipe.metres_per_px**2))
    args.out.mkdir(parents=True, exist_ok=True)
    folds: list[dict[str, Any]] = []
    pooled = {"learned": Tally(), "xiong2017": Tally()}
    for k, (train, test) in enumerate(image_folds(len(names), args.folds, seed=args.seed)):
        tr_i, tr_m = [images[i] for i in train], [masks[i] for i in train]
        te_i, te_m = [images[i] for i in test], [masks[i] for i in test]
        model, hist = train_segmenter(tr_i, tr_m, epochs=args.epochs, seed=args.seed + k,
                                      steps_per_epoch=args.steps_per_epoch, val=(te_i, te_m),
                                      config=SegmenterConfig(width=args.width),
                                      progress=True)  # fmt: skip
        plot_learning_curve(hist, args.out / f"curve_fold{k}.png")
        tallies = {"learned": Tally(), "xiong2017": Tally()}
        t_inf = []
        for img, lab in zip(te_i, te_m, strict=True):
            t0 = time.perf_counter()
            pred = model.predict_classes(img)
            t_inf.append(time.perf_counter() - t0)
            for t in (tallies["learned"], pooled["learned"]):
                t.add(lab, pred, weed_centroids(pred, min_px), min_px)
            result, pm = pipe.analyse(img)
            assert pm is not None
            cls = np.zeros_like(lab)
            cls[pm.weed > 0], cls[pm.crop > 0] = 1, 2
            weeds = [(p.u_px, p.v_px) for p in result.plants if p.cls == "weed"]
            for t in (tallies["xiong2017"], pooled["xiong2017"]):
                t.add(lab, cls, weeds, min_px)
        row = {"fold": k, "test": [names[i] for i in test], "train_time_s": hist["train_time_s"],
               "infer_ms_816x612": 1e3 * float(np.median(t_inf)),
               **{n: t.summary() for n, t in tallies.items()}}  # fmt: skip
        folds.append(row)
        print(f"fold {k}: {row['test']} train {row['train_time_s']:.0f} s  "
              f"learned {row['learned']}  xiong {row['xiong2017']}", flush=True)  # fmt: skip
    doc = {"args": {k: str(v) for k, v in vars(args).items()}, "min_weed_px": min_px,
           "folds": folds, "pooled": {n: t.summary() for n, t in pooled.items()}}  # fmt: skip
    (args.out / "cv.json").write_text(json.dumps(doc, indent=1))
    (args.out / "cv_table.md").write_text(table(doc))
    print(table(doc))


def table(doc: dict[str, Any]) -> str:
    cols = ("iou_soil", "iou_weed", "iou_crop", "plant_accuracy", "target_on_crop", "weed_targets")
    lines = ["| fold | test images | separator | " + " | ".join(cols) + " |",
             "|---" * (3 + len(cols)) + "|"]  # fmt: skip
    rows = [(str(f["fold"]), " ".join(f["test"]), f) for f in doc["folds"]]
    rows.append(("all", "pooled", doc["pooled"]))
    for fold, test, f in rows:
        for sep in ("learned", "xiong2017"):
            s = f[sep]
            vals = [f"{s[c]:.3f}" if isinstance(s[c], float) else str(s[c]) for c in cols]
            lines.append(f"| {fold} | {test} | {sep} | " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
