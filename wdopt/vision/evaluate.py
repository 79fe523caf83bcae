"""Evaluation of a crop/weed separation against labelled masks: scores of predicted masks and
weed centroids (:func:`score_separation`), and the Xiong 2017 pipeline run over the carrotweed data
set (:func:`evaluate_carrotweed`).

Labels are an image of 0 soil, 1 weed, 2 crop, the carrotweed ``class_masks`` format; counts add
up over images, ratios are taken at the end.

Three views:

* pixels: per class, precision = |pred & true| / |pred| and recall = |pred & true| / |true| over
  the whole image (plant/soil errors included);
* separation only: the same, over the pixels that are plant in both the prediction and the labels
  (how well crop is told from weed, whatever the colour step did);
* weed targets (what a laser hits): each predicted weed centroid is a hit if a true weed pixel
  lies within ``hit_radius_px``, a crop hit if it lies on a true crop pixel (and is no weed hit),
  else a soil miss; a true weed object (8-connected, at least ``min_weed_area_px``) is found if a
  predicted weed centroid lies within ``hit_radius_px`` of it.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import cv2
import numpy as np

from wdopt.models.camera import PinholeCamera
from wdopt.vision import ops
from wdopt.vision.frame import scaled_camera
from wdopt.vision.xiong2017 import Xiong2017Options, Xiong2017Pipeline

WEED, CROP = 1, 2


def _ratio(a: int, b: int) -> float:
    return a / b if b else float("nan")


@dataclass(frozen=True)
class SeparationScores:
    """Counts of one or more images; ``a + b`` pools two score sets."""

    weed_tp: int = 0  # pixels predicted weed and labelled weed
    weed_pred: int = 0
    weed_true: int = 0
    crop_tp: int = 0
    crop_pred: int = 0
    crop_true: int = 0
    sep_weed_tp: int = 0  # among pixels plant in both: predicted weed and labelled weed
    sep_weed_pred: int = 0
    sep_weed_true: int = 0
    sep_crop_tp: int = 0
    sep_crop_pred: int = 0
    sep_crop_true: int = 0
    targets: int = 0  # predicted weed centroids
    target_on_weed: int = 0
    target_on_crop: int = 0
    weed_objects: int = 0  # labelled weed objects >= the minimum area
    weed_objects_found: int = 0

    def __add__(self, other: SeparationScores) -> SeparationScores:
        return SeparationScores(
            **{f.name: getattr(self, f.name) + getattr(other, f.name) for f in fields(self)}
        )

    def summary(self) -> dict[str, float]:
        """Return the ratios (NaN where a denominator is 0)."""
        r = _ratio
        return {
            "weed_precision": r(self.weed_tp, self.weed_pred),
            "weed_recall": r(self.weed_tp, self.weed_true),
            "crop_precision": r(self.crop_tp, self.crop_pred),
            "crop_recall": r(self.crop_tp, self.crop_true),
            "sep_weed_precision": r(self.sep_weed_tp, self.sep_weed_pred),
            "sep_weed_recall": r(self.sep_weed_tp, self.sep_weed_true),
            "sep_crop_precision": r(self.sep_crop_tp, self.sep_crop_pred),
            "sep_crop_recall": r(self.sep_crop_tp, self.sep_crop_true),
            "target_precision": r(self.target_on_weed, self.targets),
            "target_on_crop": r(self.target_on_crop, self.targets),
            "weed_object_recall": r(self.weed_objects_found, self.weed_objects),
        }


def score_separation(
    labels: np.ndarray,
    crop_mask: np.ndarray,
    weed_mask: np.ndarray,
    weed_points_uv: Sequence[Sequence[float]] | np.ndarray = (),
    *,
    hit_radius_px: int = 2,
    min_weed_area_px: int = 40,
) -> SeparationScores:
    """Score predicted crop/weed masks and weed centroids against a label image.

    Args:
        labels: (H, W) integer label image, 0 soil, 1 weed, 2 crop.
        crop_mask, weed_mask: (H, W) predicted masks, non-zero = set (disjoint).
        weed_points_uv: (k, 2) predicted weed centroids (u, v), pixels.
        hit_radius_px: a centroid within this distance of a weed pixel hits it.
        min_weed_area_px: labelled weed objects smaller than this are not counted for recall.

    Raises:
        ValueError: shapes differ.
    """
    lab = np.asarray(labels)
    if not (lab.shape == np.shape(crop_mask) == np.shape(weed_mask)):
        raise ValueError(
            f"score_separation: labels {lab.shape}, crop {np.shape(crop_mask)} and "
            f"weed {np.shape(weed_mask)} masks must have one shape"
        )
    tw, tc = lab == WEED, lab == CROP
    pw, pc = np.asarray(weed_mask) > 0, np.asarray(crop_mask) > 0
    both = (tw | tc) & (pw | pc)
    n = lambda m: int(np.count_nonzero(m))  # noqa: E731
    counts = dict(
        weed_tp=n(pw & tw),
        weed_pred=n(pw),
        weed_true=n(tw),
        crop_tp=n(pc & tc),
        crop_pred=n(pc),
        crop_true=n(tc),
        sep_weed_tp=n(both & pw & tw),
        sep_weed_pred=n(both & pw),
        sep_weed_true=n(both & tw),
        sep_crop_tp=n(both & pc & tc),
        sep_crop_pred=n(both & pc),
        sep_crop_true=n(both & tc),
    )

    pts = np.rint(np.asarray(weed_points_uv, float).reshape(-1, 2)).astype(np.int64)
    h, w = lab.shape
    pts = pts[(pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)]
    n_obj, obj = cv2.connectedComponents(tw.astype(np.uint8), connectivity=8)
    big = np.bincount(obj.ravel(), minlength=n_obj) >= min_weed_area_px
    big[0] = False
    r = int(hit_radius_px)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disc = xx * xx + yy * yy <= r * r
    found = np.zeros(n_obj, bool)
    on_weed = on_crop = 0
    for u, v in pts:
        v0, v1, u0, u1 = max(v - r, 0), min(v + r + 1, h), max(u - r, 0), min(u + r + 1, w)
        window = obj[v0:v1, u0:u1][disc[v0 - v + r : v1 - v + r, u0 - u + r : u1 - u + r]]
        hit = window[window > 0]
        if hit.size:
            on_weed += 1
            found[hit] = True
        elif tc[v, u]:
            on_crop += 1
    return SeparationScores(
        **counts,
        targets=len(pts),
        target_on_weed=on_weed,
        target_on_crop=on_crop,
        weed_objects=int(big.sum()),
        weed_objects_found=int((found & big).sum()),
    )


def carrotweed_names(data_dir: str | Path) -> list[str]:
    """Return the image names (``IMG_xxxx``) of a carrotweed folder, sorted."""
    return sorted(p.stem for p in (Path(data_dir) / "class_masks").glob("*.png"))


def evaluate_carrotweed(
    data_dir: str | Path,
    camera: PinholeCamera,
    options: Xiong2017Options | None = None,
    *,
    names: Iterable[str] | None = None,
    hit_radius_px: int = 2,
) -> tuple[SeparationScores, dict[str, SeparationScores]]:
    """Run the pipeline on carrotweed images and score it against their class masks.

    The phone photos have no calibrated camera: they are processed as if ``camera`` (the Xiong
    rig's) had taken them, its intrinsics scaled to 816x612 (0.78 mm/px at the Xiong rig's
    1 mm/px), so metre options map to pixels as on the rig.

    Args:
        data_dir: the ``carrotweed`` folder (``images/``, ``class_masks/``).
        camera: the camera whose scaled copy maps the images to the ground.
        options: pipeline options (default ``Xiong2017Options()``).
        names: image names to use (default all, see :func:`carrotweed_names`).
        hit_radius_px: see :func:`score_separation`.

    Returns:
        (pooled scores, scores per image name).
    """
    root = Path(data_dir)
    per: dict[str, SeparationScores] = {}
    pipes: dict[tuple[int, int], Xiong2017Pipeline] = {}
    for name in list(names) if names is not None else carrotweed_names(root):
        bgr = cv2.imread(str(root / "images" / f"{name}.png"), cv2.IMREAD_COLOR)
        lab = cv2.imread(str(root / "class_masks" / f"{name}.png"), cv2.IMREAD_GRAYSCALE)
        if bgr is None or lab is None:
            raise FileNotFoundError(f"{root}: cannot read image or class mask of {name}")
        h, w = lab.shape
        if (h, w) not in pipes:
            with warnings.catch_warnings():
                # The scale warning is the point here: these frames are not the rig's.
                warnings.simplefilter("ignore")
                pipes[(h, w)] = Xiong2017Pipeline(scaled_camera(camera, w, h), options)
        pipe = pipes[(h, w)]
        result, masks = pipe.analyse(bgr)
        if masks is None:
            raise ops.FrameError(f"{root}/images/{name}.png: {result.message}")
        pts = [(p.u_px, p.v_px) for p in result.plants if p.cls == "weed"]
        min_px = int(np.ceil(pipe.options.min_area_m2 / pipe.metres_per_px**2))
        per[name] = score_separation(
            lab, masks.crop, masks.weed, pts, hit_radius_px=hit_radius_px, min_weed_area_px=min_px
        )
    total = SeparationScores()
    for s in per.values():
        total = total + s
    return total, per
