"""Cross-validation of the learned crop/weed segmenter against the Xiong 2017 shape rule.

k folds over the IMAGES of a labelled set (carrotweed, natural colour; or cwfid, false colour),
never pixels; per fold the segmenter trains on the other images and every variant is scored on
the held-out ones:

* ``learned``: the network's per-pixel classes;
* ``learned_vote``: the network's classes, then each 8-connected component of its plant pixels
  (weed or crop) takes the majority of its pixels' classes
  (:func:`wdopt.vision.separators.plant_vote`, the Xiong option ``plant_vote``);
* ``plant_cnn``: a separate design, per-plant classes on the classical vegetation mask (ExG +
  Otsu): a small CNN classifies each mask component from its patch (``plant_classifier.py``);
* ``xiong2017``: :class:`~wdopt.vision.Xiong2017Pipeline` (the Xiong rig's camera scaled to the
  images), its erosion/dilation separation;
* ``zhang2025``: Zhang 2025's mask and weed erosion on one frame
  (:func:`wdopt.vision.separators.zhang2025_classes`, the Zhang rig's camera scaled to the
  images).

Metrics, per fold and pooled over the held-out images:

* per-class pixel IoU (soil, weed, crop; cwfid's unannotated plant pixels count for none);
* plant-level accuracy: each true plant (8-connected component of the true vegetation, >= 40 px)
  has the majority class of its labels; it is right when the majority of its pixels that the
  separator calls plant carry that class (no plant pixel predicted: wrong);
* weed targets on a crop, two ways of aiming (:mod:`wdopt.vision.aim`): at each predicted weed
  component's centroid (``target_on_crop``: the issue's metric, Xiong's aim), and at its
  innermost point at least ``--clearance-mm`` from every predicted crop pixel
  (``clear_on_crop``; weeds with no such point are not shot: ``clear_dropped``). Weed components
  below the Xiong pipeline's minimum area are not targets.

    python studies/learned_segmenter/run.py --epochs 60 --jobs 2          # the committed out/
    python studies/learned_segmenter/run.py --data ../shared/data/cwfid --epochs 30 --jobs 2 \\
        --out studies/learned_segmenter/out_cwfid
    python studies/learned_segmenter/run.py --epochs 2 --folds 2 --out /tmp/cv   # smoke size

Writes OUT/cv.json, OUT/cv_table.md and OUT/curve_fold<k>.png (no weights). ``--jobs`` runs folds
in that many processes, each on one torch thread.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CLASSES = ("soil", "weed", "crop")
VARIANTS = ("learned", "learned_vote", "plant_cnn", "xiong2017", "zhang2025")


def plant_accuracy(labels: np.ndarray, pred: np.ndarray, min_px: int = 40) -> tuple[int, int]:
    """Return (plants right, plants) for one image (see the module docstring)."""
    veg = (labels == 1) | (labels == 2)
    n, comp = cv2.connectedComponents(veg.astype(np.uint8), connectivity=8)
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


class Tally:
    """Pooled counts of one variant over images."""

    def __init__(self) -> None:
        from wdopt.vision.evaluate import SeparationScores

        self.inter = np.zeros(3, np.int64)
        self.union = np.zeros(3, np.int64)
        self.right = self.plants = 0
        self.sep = SeparationScores()
        self.clear = SeparationScores()
        self.dropped = 0

    def add(self, labels: np.ndarray, pred: np.ndarray, min_px: int, clearance_px: float) -> None:
        from wdopt.vision.aim import centroid_aim_points, clear_aim_points
        from wdopt.vision.evaluate import score_separation

        known = labels != 255
        for k in range(3):
            self.inter[k] += int(((pred == k) & (labels == k)).sum())
            self.union[k] += int((((pred == k) | (labels == k)) & known).sum())
        r, t = plant_accuracy(labels, pred)
        self.right, self.plants = self.right + r, self.plants + t
        weed, crop = pred == 1, pred == 2
        cents = centroid_aim_points(weed, min_px)
        self.sep += score_separation(labels, crop, weed, cents, min_weed_area_px=min_px)
        pts, dropped = clear_aim_points(weed, crop, min_area_px=min_px, clearance_px=clearance_px)
        self.clear += score_separation(labels, crop, weed, pts, min_weed_area_px=min_px)
        self.dropped += dropped

    def summary(self) -> dict[str, float]:
        s, c = self.sep.summary(), self.clear.summary()
        out: dict[str, float] = {
            f"iou_{n}": float(self.inter[k] / max(self.union[k], 1)) for k, n in enumerate(CLASSES)
        }
        out["plant_accuracy"] = self.right / max(self.plants, 1)
        out["plants"] = self.plants
        out["weed_targets"] = self.sep.targets
        out["target_on_crop"] = s["target_on_crop"]
        out["target_on_weed"] = s["target_precision"]
        out["weed_object_recall"] = s["weed_object_recall"]
        out["clear_targets"] = self.clear.targets
        out["clear_on_crop"] = c["target_on_crop"]
        out["clear_on_weed"] = c["target_precision"]
        out["clear_object_recall"] = c["weed_object_recall"]
        out["clear_dropped"] = self.dropped
        return out


def _classical(rig_name: str, w: int, h: int) -> Any:
    """The rig's own pipeline on its camera scaled to w x h (the images are not its frames)."""
    import equinox as eqx

    from wdopt import rigs
    from wdopt.vision import build_pipeline, scaled_camera

    rig = rigs.load(ROOT / "rigs" / f"{rig_name}.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the size warning: these are not the rig's frames
        cam = scaled_camera(rig.camera, w, h)
        return build_pipeline(eqx.tree_at(lambda r: r.camera, rig, cam))


def run_fold(k: int, train: list[int], test: list[int], args: argparse.Namespace) -> dict:
    """Train on ``train``, score every variant on ``test``; return the fold's row (and tallies)."""
    import torch

    from wdopt.vision import separators
    from wdopt.vision.learned import SegmenterConfig, plot_learning_curve, train_segmenter
    from wdopt.vision.learned.cache import photo_intrinsics
    from wdopt.vision.learned.data import DATASETS, load_labelled

    torch.set_num_threads(1)  # 2 threads on a shared 2-core machine stall on each other
    torch.set_flush_denormal(True)
    kind, names, images, masks = load_labelled(args.data)
    h, w = masks[0].shape
    pipe = _classical("xiong2017_laser", w, h)
    zhang = _classical("zhang2025_corn", w, h)
    min_px = int(np.ceil(pipe.options.min_area_m2 / pipe.metres_per_px**2))
    clearance_px = args.clearance_mm * 1e-3 / pipe.metres_per_px
    tr_i, tr_m = [images[i] for i in train], [masks[i] for i in train]
    te_i, te_m = [images[i] for i in test], [masks[i] for i in test]
    cfg = SegmenterConfig(width=args.width, colour=DATASETS[kind])
    k_px = photo_intrinsics(w, h) if args.camera_aug else None
    model, hist = train_segmenter(tr_i, tr_m, epochs=args.epochs, seed=args.seed + k,
                                  steps_per_epoch=args.steps_per_epoch, val=(te_i, te_m),
                                  config=cfg, lr=args.lr, progress=args.jobs == 1,
                                  camera_k_px=k_px, balanced=args.balanced)  # fmt: skip
    plot_learning_curve(hist, args.out / f"curve_fold{k}.png")
    import plant_classifier  # this folder (on sys.path as the script's own)

    t_plant = time.perf_counter()
    plant_net = plant_classifier.train(tr_i, tr_m, min_px, seed=args.seed + k,
                                       steps=args.plant_steps)  # fmt: skip
    t_plant = time.perf_counter() - t_plant
    tallies = {v: Tally() for v in VARIANTS}
    t_inf = []
    for img, lab in zip(te_i, te_m, strict=True):
        t0 = time.perf_counter()
        pred = model.predict_classes(img)
        t_inf.append(time.perf_counter() - t0)
        tallies["learned"].add(lab, pred, min_px, clearance_px)
        tallies["learned_vote"].add(lab, separators.plant_vote(pred), min_px, clearance_px)
        plant_cls = plant_classifier.classify(plant_net, img, min_px)
        tallies["plant_cnn"].add(lab, plant_cls, min_px, clearance_px)
        _, pm = pipe.analyse(img)
        assert pm is not None
        cls = np.zeros_like(lab)
        cls[pm.weed > 0], cls[pm.crop > 0] = 1, 2
        tallies["xiong2017"].add(lab, cls, min_px, clearance_px)
        tallies["zhang2025"].add(lab, separators.zhang2025_classes(img, zhang), min_px,
                                 clearance_px)  # fmt: skip
    row = {"fold": k, "test": [names[i] for i in test], "train_time_s": hist["train_time_s"],
           "plant_cnn_train_time_s": t_plant,
           "infer_ms": 1e3 * float(np.median(t_inf)), "image_size": [w, h], "dataset": kind,
           "min_weed_px": min_px, "clearance_px": clearance_px,
           "curve": {key: hist[key] for key in hist if key.startswith(("val_", "loss", "epoch"))},
           **{n: t.summary() for n, t in tallies.items()}}  # fmt: skip
    return {"row": row, "tallies": tallies}


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "carrotweed")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--steps-per-epoch", type=int, default=20)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--width", type=int, default=8, help="UNet first-level channels")
    ap.add_argument("--clearance-mm", type=float, default=5.0,
                    help="clear aim: least distance from a crop pixel, ground mm (default 5: "
                    "2.5x Xiong's 1.97 mm mean pointing error)")  # fmt: skip
    ap.add_argument("--jobs", type=int, default=1, help="folds run in parallel processes")
    ap.add_argument("--plant-steps", type=int, default=600, help="plant_cnn training steps")
    ap.add_argument("--balanced", action="store_true",
                    help="class-balanced crop sampling (crops centred on a pixel of a class "
                    "drawn uniformly)")  # fmt: skip
    ap.add_argument("--camera-aug", action="store_true",
                    help="perspective augmentation by the camera model's rotation "
                    "homographies (the Xiong camera scaled to the images) instead of kornia's "
                    "corner shifts")  # fmt: skip
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "out")
    args = ap.parse_args()
    from wdopt.vision.learned import image_folds
    from wdopt.vision.learned.data import load_labelled

    _, names, _, _ = load_labelled(args.data)
    args.out.mkdir(parents=True, exist_ok=True)
    folds = list(enumerate(image_folds(len(names), args.folds, seed=args.seed)))
    t0 = time.perf_counter()
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs, mp_context=get_context("spawn")) as ex:
            futs = [ex.submit(run_fold, k, tr, te, args) for k, (tr, te) in folds]
            results = [f.result() for f in futs]
    else:
        results = [run_fold(k, tr, te, args) for k, (tr, te) in folds]
    pooled = {v: Tally() for v in VARIANTS}
    for res in results:
        for v in VARIANTS:
            p, t = pooled[v], res["tallies"][v]
            p.inter, p.union = p.inter + t.inter, p.union + t.union
            p.right, p.plants = p.right + t.right, p.plants + t.plants
            p.sep, p.clear, p.dropped = p.sep + t.sep, p.clear + t.clear, p.dropped + t.dropped
        r = res["row"]
        lr_ = r["learned"]
        print(f"fold {r['fold']}: train {r['train_time_s']:.0f} s, learned weed/crop IoU "
              f"{lr_['iou_weed']:.3f}/{lr_['iou_crop']:.3f}", flush=True)  # fmt: skip
    doc = {"args": {k: str(v) for k, v in vars(args).items()}, "wall_s": time.perf_counter() - t0,
           "folds": [r["row"] for r in results],
           "pooled": {n: t.summary() for n, t in pooled.items()}}  # fmt: skip
    (args.out / "cv.json").write_text(json.dumps(doc, indent=1))
    (args.out / "cv_table.md").write_text(table(doc))
    print(table(doc))


def table(doc: dict[str, Any]) -> str:
    cols = ("iou_soil", "iou_weed", "iou_crop", "plant_accuracy", "target_on_crop",
            "weed_targets", "clear_on_crop", "clear_targets", "clear_object_recall")  # fmt: skip
    lines = ["| fold | test images | separator | " + " | ".join(cols) + " |",
             "|---" * (3 + len(cols)) + "|"]  # fmt: skip
    rows = [(str(f["fold"]), " ".join(f["test"]), f) for f in doc["folds"]]
    rows.append(("all", "pooled", doc["pooled"]))
    for fold, test, f in rows:
        for sep in VARIANTS:
            s = f[sep]
            vals = [f"{s[c]:.3f}" if isinstance(s[c], float) else str(s[c]) for c in cols]
            lines.append(f"| {fold} | {test} | {sep} | " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
