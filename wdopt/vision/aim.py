"""Where to aim at a weed: its centroid, or its innermost point clear of every crop pixel.

A weed's centroid is where Xiong 2017 points the laser. A weed that wraps round a crop leaf, or a
crescent of weed pixels on a crop's fringe, has its centroid off the weed, sometimes on the crop:
the worst shot a laser weeder can take. :func:`clear_aim_points` aims instead at the weed pixel
deepest inside the weed (largest distance to a non-weed pixel) among those at least
``clearance_px`` from every crop pixel, and drops the weed (no shot) when no pixel is that far
from the crops. Distances are OpenCV's exact Euclidean distance transform (``DIST_MASK_PRECISE``).
"""

from __future__ import annotations

import cv2
import numpy as np

AIMS: tuple[str, ...] = ("centroid", "clear")


def weed_components(weed_mask: np.ndarray, min_area_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (labels image, indices of the 8-connected weed components >= ``min_area_px``)."""
    _, labels, stats, _ = cv2.connectedComponentsWithStats(
        (np.asarray(weed_mask) > 0).view(np.uint8), connectivity=8
    )
    keep = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= min_area_px)
    return labels, keep[keep > 0]


def centroid_aim_points(weed_mask: np.ndarray, min_area_px: float) -> np.ndarray:
    """Return the centroids (k, 2) as (u, v) px of the weed components >= ``min_area_px``."""
    n, _, stats, cents = cv2.connectedComponentsWithStats(
        (np.asarray(weed_mask) > 0).view(np.uint8), connectivity=8
    )
    keep = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_area_px]
    return np.asarray(cents[keep], float).reshape(-1, 2)


def _clear_score(weed: np.ndarray, crop: np.ndarray, clearance_px: float) -> np.ndarray:
    """Distance inside the weed where at least ``clearance_px`` from every crop pixel, else -1."""
    if weed.shape != crop.shape or weed.ndim != 2:
        raise ValueError(f"clear aim: weed {weed.shape} and crop {crop.shape} masks must be one "
                         "(H, W) shape")  # fmt: skip
    if not (np.isfinite(clearance_px) and clearance_px >= 0):
        raise ValueError(f"clear aim: clearance_px must be >= 0, got {clearance_px}")
    inside = cv2.distanceTransform(weed, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    if not crop.any():
        return inside
    from_crop = cv2.distanceTransform((~crop).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.where(from_crop >= clearance_px, inside, -1.0).astype(np.float32)


def _best_per_label(
    labels: np.ndarray, score: np.ndarray, wanted: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Return, per label of ``wanted`` (sorted, unique, > 0), its best pixel as (u, v) and
    whether that pixel's score is >= 0; one pass: sort by (label, score), take each label's last."""
    flat = labels.ravel()
    idx = np.flatnonzero(np.isin(flat, wanted))
    order = idx[np.lexsort((score.ravel()[idx], flat[idx]))]
    lab = flat[order]
    best = order[np.flatnonzero(np.r_[lab[1:] != lab[:-1], True])]
    w = labels.shape[1]
    return np.stack([best % w, best // w], axis=1).astype(float), score.ravel()[best] >= 0


def clear_aim_points(
    weed_mask: np.ndarray, crop_mask: np.ndarray, *, min_area_px: float, clearance_px: float
) -> tuple[np.ndarray, int]:
    """Return aim points (k, 2) as (u, v) px, one per reachable weed, and how many were dropped.

    Args:
        weed_mask, crop_mask: (H, W) masks, non-zero = weed / crop.
        min_area_px: weed components (8-connected) smaller than this are not targets.
        clearance_px: an aim point is at least this far from every crop pixel.

    Raises:
        ValueError: the masks' shapes differ or ``clearance_px`` is negative or not finite.
    """
    weed = np.ascontiguousarray((np.asarray(weed_mask) > 0).view(np.uint8))
    crop = np.asarray(crop_mask) > 0
    score = _clear_score(weed, crop, clearance_px)
    labels, keep = weed_components(weed, min_area_px)
    if keep.size == 0:
        return np.zeros((0, 2)), 0
    pts, ok = _best_per_label(labels, score, keep)
    return pts[ok], int((~ok).sum())


def clear_aim_at(
    weed_mask: np.ndarray, crop_mask: np.ndarray, anchors_xy: np.ndarray, *, clearance_px: float
) -> np.ndarray:
    """Return the clear aim point (u, v) of the weed component holding each anchor pixel (k, 2)
    as (x, y); NaN rows for weeds with no pixel ``clearance_px`` from the crops, and for anchors
    off the weed mask.

    Raises:
        ValueError: as :func:`clear_aim_points`.
    """
    weed = np.ascontiguousarray((np.asarray(weed_mask) > 0).view(np.uint8))
    crop = np.asarray(crop_mask) > 0
    score = _clear_score(weed, crop, clearance_px)
    anchors = np.asarray(anchors_xy, np.int64).reshape(-1, 2)
    out = np.full((len(anchors), 2), np.nan)
    if not len(anchors):
        return out
    _, labels = cv2.connectedComponents(weed, connectivity=8)
    h, w = weed.shape
    inside = (anchors[:, 0] >= 0) & (anchors[:, 0] < w) & (anchors[:, 1] >= 0) & (anchors[:, 1] < h)
    lab = np.zeros(len(anchors), np.int64)
    lab[inside] = labels[anchors[inside, 1], anchors[inside, 0]]
    wanted = np.unique(lab[lab > 0])
    if not wanted.size:
        return out
    pts, ok = _best_per_label(labels, score, wanted)
    for j, label in enumerate(wanted):
        if ok[j]:
            out[lab == label] = pts[j]
    return out
