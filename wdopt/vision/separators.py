"""Crop/weed separators: frame -> class mask (H, W) uint8, 0 soil / 1 weed / 2 crop.

The class values are the carrotweed convention, so every separator is scored the same way
(``wdopt detect --class-masks``, :mod:`wdopt.vision.evaluate`). Entries of :data:`SEPARATORS`:

- ``"xiong2017"``: Xiong 2017 Fig. 5, the erosion/dilation split (and, with the options'
  ``isolated_by="shape"``, the shape rule for plants that touch nothing), from
  :meth:`Xiong2017Pipeline.analyse`'s final masks.
- ``"zhang2025"``: Zhang 2025 Fig. 6, the plant mask's regions above the area threshold; a region
  that vanishes under the weed erosion is a weed, the others crops.
- ``"learned"``: :class:`wdopt.vision.learned.model.LearnedSegmenter`'s ``predict_classes``
  (imported only when chosen; :class:`SeparatorUnavailableError` if that package is missing).

Each entry is ``fn(frame_bgr, pipeline) -> class mask`` where ``pipeline`` is a pipeline of the
kind :data:`NEEDS` names (its options and camera set the rule's sizes); ``"learned"`` takes any
pipeline, or None. A pipeline's ``separator`` option picks one of its own classical rule or
``"learned"``; None is the classical rule (the default, unchanged).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

SOIL, WEED, CROP = 0, 1, 2
LEARNED = "learned"


class SeparatorUnavailableError(RuntimeError):
    """The chosen separator needs a package or model that is not available."""


def learned_segmenter(path: str | None = None) -> Any:
    """Return the :class:`LearnedSegmenter` saved at ``path``, or, for None, the default one
    (trained into the user's cache if missing).

    Raises:
        SeparatorUnavailableError: ``wdopt.vision.learned`` (or torch under it) cannot be imported.
        FileNotFoundError, ValueError: ``path`` is missing or not a saved segmenter.
    """
    try:
        if path is None:
            from wdopt.vision.learned.cache import default_segmenter
        else:
            from wdopt.vision.learned.model import LearnedSegmenter
    except ImportError as exc:
        raise SeparatorUnavailableError(
            "separator 'learned' needs wdopt.vision.learned.cache.default_segmenter and "
            f"wdopt.vision.learned.model.LearnedSegmenter, which cannot be imported ({exc}); "
            f"use a classical separator ({', '.join(CLASSICAL)})"
        ) from exc
    return default_segmenter() if path is None else LearnedSegmenter.load(path)


def plant_vote(classes: np.ndarray) -> np.ndarray:
    """Return the class mask with every plant (8-connected component of weed or crop pixels)
    set to its majority class (ties: crop).

    For a laser this is the safe reading of a per-pixel mask: weed-labelled fragments on a
    crop's fringe, and weeds grown into a crop, become crop and are not shot (on carrotweed's
    held-out images it cuts the learned model's weed targets on a crop from 8.4 % to 0.6 %, at
    0.05 lower weed-object recall; studies/learned_segmenter).
    """
    cls = np.asarray(classes)
    n, comp = cv2.connectedComponents((cls > 0).view(np.uint8), connectivity=8)
    weed = np.bincount(comp.ravel(), weights=(cls == WEED).ravel(), minlength=n)
    crop = np.bincount(comp.ravel(), weights=(cls == CROP).ravel(), minlength=n)
    lut = np.where(weed > crop, WEED, CROP).astype(np.uint8)
    lut[0] = SOIL
    return lut[comp]


def _check_classes(mask: Any, shape: tuple[int, int], what: str) -> np.ndarray:
    out = np.asarray(mask)
    if out.shape != shape or out.dtype != np.uint8:
        raise ValueError(f"{what}: class mask must be uint8 of shape {shape}, got "
                         f"{out.dtype} {out.shape}")  # fmt: skip
    if out.size and int(out.max()) > CROP:
        raise ValueError(f"{what}: class mask values must be 0, 1 or 2, got max {int(out.max())}")
    return out


def xiong2017_classes(frame_bgr: np.ndarray, pipeline: Any) -> np.ndarray:
    """Class mask of Xiong 2017's separation (the pipeline's options: erosion/dilation, and the
    shape rule for isolated plants with ``isolated_by="shape"``). Raises ops.FrameError."""
    from wdopt.vision import ops

    bgr = ops.check_frame(frame_bgr)
    _, masks = pipeline.analyse_classical(bgr)
    out = np.zeros(bgr.shape[:2], np.uint8)
    if masks is not None:
        out[masks.weed > 0] = WEED
        out[masks.crop > 0] = CROP
    return out


def zhang2025_classes(frame_bgr: np.ndarray, pipeline: Any) -> np.ndarray:
    """Class mask of Zhang 2025's mask step (Fig. 6) and weed erosion, on one unstitched frame:
    each plant region (filled outer contour) above the area threshold is a crop if anything
    survives the erosion by ``weed_erosion_radius_m``, else a weed. Raises ops.FrameError."""
    from wdopt.vision import ops
    from wdopt.vision._zhang2025_stems import external_contours

    mask, s = pipeline.classical_plant_mask(frame_bgr)  # Fig. 6 mask; checks the frame
    kernel = ops.disk(s.erosion_radius_px) if s.erosion_radius_px > 0 else None
    out = np.zeros(mask.shape, np.uint8)
    for contour in external_contours(mask):
        x, y, w, h = cv2.boundingRect(contour)
        region = np.zeros((h + 2, w + 2), np.uint8)
        cv2.drawContours(region, [contour], 0, 255, cv2.FILLED, offset=(1 - x, 1 - y))
        if cv2.countNonZero(region) < s.min_area_px:
            continue
        crop = True
        if kernel is not None:
            core = cv2.erode(region, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
            crop = bool(cv2.countNonZero(core))
        box = out[y : y + h, x : x + w]
        box[region[1:-1, 1:-1] > 0] = CROP if crop else WEED
    return out


def learned_classes(frame_bgr: np.ndarray, pipeline: Any = None) -> np.ndarray:
    """Class mask of the learned segmenter (the pipeline's, else the default one).

    Raises:
        SeparatorUnavailableError: the learned package is missing.
        ops.FrameError: a bad frame, or one the model refuses (the other colour kind).
    """
    from wdopt.vision import ops

    bgr = ops.check_frame(frame_bgr)
    seg = getattr(pipeline, "learned", None) if pipeline is not None else None
    if seg is None:
        seg = learned_segmenter()
    try:
        classes = seg.predict_classes(bgr)
    except ValueError as exc:  # the model refuses the frame (e.g. false colour for an RGB model)
        raise ops.FrameError(f"learned separator: {exc}") from None
    return _check_classes(classes, bgr.shape[:2], LEARNED)


SEPARATORS: dict[str, Callable[[np.ndarray, Any], np.ndarray]] = {
    "xiong2017": xiong2017_classes,
    "zhang2025": zhang2025_classes,
    LEARNED: learned_classes,
}
#: The pipeline kind each separator needs (None: any, or none).
NEEDS: dict[str, str | None] = {"xiong2017": "xiong2017", "zhang2025": "zhang2025", LEARNED: None}
CLASSICAL: tuple[str, ...] = ("xiong2017", "zhang2025")
SEPARATOR_NAMES: tuple[str, ...] = tuple(SEPARATORS)


def check_separator(name: str, *, pipeline: str, where: str = "separator") -> None:
    """Check that a pipeline can use the named separator (its own classical rule or learned).

    Raises:
        ValueError: naming the field, the value and the allowed names.
    """
    if pipeline not in CLASSICAL:
        raise ValueError(f"{where}: pipeline {pipeline!r} has no crop/weed separator to choose "
                         f"(those with one: {list(CLASSICAL)}), got {name!r}")  # fmt: skip
    allowed = (pipeline, LEARNED)
    if name not in allowed:
        raise ValueError(f"{where} for pipeline {pipeline!r} must be one of {list(allowed)}, "
                         f"got {name!r}")  # fmt: skip


def class_mask(name: str, frame_bgr: np.ndarray, pipeline: Any = None) -> np.ndarray:
    """Return the class mask (H, W) uint8 0/1/2 of one frame by the named separator.

    Raises:
        ValueError: an unknown name.
        SeparatorUnavailableError: ``"learned"`` without its package.
    """
    if name not in SEPARATORS:
        raise ValueError(f"separator must be one of {list(SEPARATOR_NAMES)}, got {name!r}")
    return SEPARATORS[name](frame_bgr, pipeline)


__all__ = [
    "CLASSICAL",
    "CROP",
    "LEARNED",
    "NEEDS",
    "SEPARATORS",
    "SEPARATOR_NAMES",
    "SOIL",
    "WEED",
    "SeparatorUnavailableError",
    "check_separator",
    "class_mask",
    "learned_classes",
    "learned_segmenter",
    "plant_vote",
    "xiong2017_classes",
    "zhang2025_classes",
]
