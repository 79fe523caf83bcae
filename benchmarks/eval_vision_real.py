"""Evaluate the vision pipelines on the real field images in ../shared/data (see its README).

Measures, per dataset (carrotweed: true RGB phone photos; cwfid: BoniRob false-colour composites):

1. plant/soil IoU of each rig pipeline's default plant mask and of every colour index/threshold
   choice, against the vegetation masks;
2. crop-vs-weed precision/recall of the Xiong 2017 separation (carrotweed class masks, cwfid
   annotation images: green = crop, red = weed);
3. per-plant centroid error of the Xiong 2017 detections against the annotated plants
   (carrotweed: connected components of the class masks; cwfid: the annotated polygons).

The images are not from the rigs' cameras: each is processed as if the rig's camera had taken it
(intrinsics scaled to the image size), so metre-valued options map to pixels as on the rig. The
data are for non-commercial research use and are read in place, never copied.

    python benchmarks/eval_vision_real.py [--data ../shared/data] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = ROOT.parent / "shared" / "data"
CHOICES = [("mexg", "fixed"), ("mexg", "otsu"), ("mexg", "otsu-nonzero"), ("exg", "otsu"),
           ("exgr", "otsu"), ("exgr", "fixed"), ("mexg", "auto")]  # fmt: skip


def load_dataset(data: Path, name: str) -> list[dict[str, Any]]:
    """Return the images of a dataset with their plant mask, class labels and plant regions."""
    out = []
    if name == "carrotweed":
        for img_path in sorted((data / name / "images").glob("*.png")):
            bgr = cv2.imread(str(img_path))
            veg = cv2.imread(str(data / name / "vegetation_masks" / img_path.name), 0) > 0
            cls = cv2.imread(str(data / name / "class_masks" / img_path.name), 0)
            out.append({"name": img_path.stem, "bgr": bgr, "plant": veg, "labels": cls})
    else:
        for img_path in sorted((data / name / "images").glob("*_image.png")):
            stem = img_path.stem.removesuffix("_image")
            bgr = cv2.imread(str(img_path))
            veg = cv2.imread(str(data / name / "masks" / f"{stem}_mask.png"), 0) == 0
            ann = cv2.imread(str(data / name / "annotations" / f"{stem}_annotation.png"))
            labels = np.zeros(veg.shape, np.uint8)
            labels[(ann[..., 2] > 127) & (ann[..., 1] < 128)] = 1  # red: weed
            labels[(ann[..., 1] > 127) & (ann[..., 2] < 128)] = 2  # green: crop
            out.append({"name": stem, "bgr": bgr, "plant": veg, "labels": labels,
                        "polygons": _cwfid_polygons(data / name / "annotations" /
                                                    f"{stem}_annotation.yaml")})  # fmt: skip
    return out


def _cwfid_polygons(path: Path) -> list[tuple[str, np.ndarray]]:
    """Return the annotated plants of a cwfid YAML file as (type, (k, 2) polygon) pairs.

    A plant of a single point (``points: {x: 685.0, y: 200.0}``) becomes a 1-point polygon.
    """
    import yaml

    doc = yaml.safe_load(path.read_text())
    polys = []
    for plant in doc.get("annotation") or []:
        xs = np.atleast_1d(np.asarray(plant["points"]["x"], dtype=float))
        ys = np.atleast_1d(np.asarray(plant["points"]["y"], dtype=float))
        polys.append((str(plant["type"]), np.stack([xs, ys], axis=-1)))
    return polys


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def gt_plants(item: dict[str, Any]) -> list[tuple[str, np.ndarray]]:
    """Return the annotated plants as (class, region mask) pairs."""
    if "polygons" in item:
        out = []
        for kind, pts in item["polygons"]:
            m = np.zeros(item["plant"].shape, np.uint8)
            cv2.fillPoly(m, [np.round(pts).astype(np.int32)], 255)
            out.append((kind, m > 0))
        return out
    out = []
    for value, kind in ((1, "weed"), (2, "crop")):
        n, lab, stats, _ = cv2.connectedComponentsWithStats(
            (item["labels"] == value).astype(np.uint8), connectivity=8
        )
        for i in range(1, n):
            if stats[i, cv2.CC_STAT_AREA] >= 40:
                out.append((kind, lab == i))
    return out


def evaluate(data: Path) -> dict[str, Any]:
    from wdopt import rigs
    from wdopt.vision import (
        Xiong2017Pipeline,
        build_pipeline,
        ops,
        scaled_camera,
        score_separation,
    )

    rig_of = {n: rigs.load(ROOT / "rigs" / f"{f}.toml") for n, f in
              (("li2015", "li2015_intrarow"), ("xiong2017", "xiong2017_laser"),
               ("zhang2025", "zhang2025_corn"))}  # fmt: skip
    results: dict[str, Any] = {}
    for dataset in ("carrotweed", "cwfid"):
        items = load_dataset(data, dataset)
        res: dict[str, Any] = {"images": len(items), "iou": {}, "iou_choices": {}}
        for index, threshold in CHOICES:
            vals = [iou(ops.plant_mask(it["bgr"], index=index, threshold=threshold) > 0,
                        it["plant"]) for it in items]  # fmt: skip
            res["iou_choices"][f"{index} {threshold}"] = _stats(vals)
        pipes: dict[str, Any] = {}
        for name, rig in rig_of.items():
            vals = []
            for it in items:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # the size warning: these are not rig frames
                    if name not in pipes:
                        pipes[name] = build_pipeline(rig)
                    mask = pipes[name].plant_mask(it["bgr"])
                vals.append(iou(mask > 0, it["plant"]))
            res["iou"][name] = _stats(vals)
        # Xiong separation and centroids
        total = None
        errors, recall_hits, n_gt, precise, n_pred = [], 0, 0, 0, 0
        cam = rig_of["xiong2017"].camera
        assert cam is not None
        for it in items:
            h, w = it["plant"].shape
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                pipe = Xiong2017Pipeline(scaled_camera(cam, w, h))
            result, masks = pipe.analyse(it["bgr"])
            assert masks is not None
            weeds = [(p.u_px, p.v_px) for p in result.plants if p.cls == "weed"]
            s = score_separation(it["labels"], masks.crop, masks.weed, weeds)
            total = s if total is None else total + s
            pred = np.array([[p.u_px, p.v_px] for p in result.plants]).reshape(-1, 2)
            plants = gt_plants(it)
            regions = [cv2.dilate(m.astype(np.uint8), ops.disk(3)) > 0 for _, m in plants]
            n_gt += len(plants)
            n_pred += len(pred)
            for m, grown in zip(plants, regions, strict=True):
                region = m[1]
                v, u = np.nonzero(region)
                c = np.array([u.mean(), v.mean()])
                inside = [q for q in pred if grown[min(round(q[1]), h - 1),
                                                   min(round(q[0]), w - 1)]]  # fmt: skip
                if inside:
                    recall_hits += 1
                    errors.append(min(float(np.hypot(*(np.asarray(q) - c))) for q in inside))
            for q in pred:
                u, v = min(round(q[0]), w - 1), min(round(q[1]), h - 1)
                precise += any(g[v, u] for g in regions)
        assert total is not None
        res["xiong_separation"] = total.summary()
        res["xiong_centroids"] = {
            "annotated_plants": n_gt,
            "detections": n_pred,
            "recall": recall_hits / max(n_gt, 1),
            "precision": precise / max(n_pred, 1),
            "error_px": _stats(errors),
        }
        res["false_colour_images"] = int(sum(ops.is_false_colour(it["bgr"]) for it in items))
        results[dataset] = res
    return results


def _stats(vals: list[float]) -> dict[str, float]:
    a = np.asarray(vals, dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {
        "mean": float(np.nanmean(a)),
        "median": float(np.nanmedian(a)),
        "min": float(np.nanmin(a)),
        "p90": float(np.nanpercentile(a, 90)),
        "n": int(a.size),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if not (args.data / "carrotweed").is_dir():
        raise SystemExit(f"{args.data}: no carrotweed/ folder (see ../shared/data/README.md)")
    res = evaluate(args.data)
    for ds, r in res.items():
        print(f"== {ds}: {r['images']} images, {r['false_colour_images']} false-colour")
        for k, v in r["iou"].items():
            print(f"  plant IoU, {k} pipeline default: mean {v['mean']:.3f} min {v['min']:.3f}")
        for k, v in r["iou_choices"].items():
            print(f"  plant IoU, {k:18s}: mean {v['mean']:.3f} min {v['min']:.3f}")
        sep = r["xiong_separation"]
        print("  xiong separation:", json.dumps({k: round(v, 3) for k, v in sep.items()
                                                 if isinstance(v, float)}))  # fmt: skip
        c = r["xiong_centroids"]
        print(
            f"  xiong centroids: recall {c['recall']:.3f} precision {c['precision']:.3f} "
            f"error median {c['error_px'].get('median', float('nan')):.1f} px "
            f"p90 {c['error_px'].get('p90', float('nan')):.1f} px"
        )
    if args.json:
        args.json.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
