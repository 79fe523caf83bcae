"""Plant mask (Zhang 2025 Fig. 6) and stem finding (eqs. 5-13) on a window of the stitched strip.

OpenCV kernels on preallocated buffers; per plant, only its bounding box (padded) is processed, so
thinning and erosion cost scales with the plants, not the window.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np

from wdopt.vision import ops
from wdopt.vision.fitted_index import FittedIndex

SkipTest = Callable[[float, float, tuple[int, int, int, int], np.ndarray], bool]

# Eq. (9): the 8-neighbourhood, clockwise. Eq. (10) sums the skeleton over these offsets.
NEIGHBOUR_KERNEL = np.array([[1, 1, 1], [1, 0, 1], [1, 1, 1]], np.float32)


@dataclass(frozen=True)
class MaskSettings:
    """Pixel-unit settings of the plant mask, converted from the options' metres by the pipeline."""

    index: str  # an ops.Index, or "fitted" (then ``fitted`` is set)
    threshold: ops.Threshold
    threshold_value: float
    index_floor: float
    morph_radius_px: int
    min_area_px: int
    erosion_radius_px: int
    fitted: FittedIndex | None = None


@dataclass(frozen=True)
class StemFinding:
    """One plant region of a window: its stem (eq. 13), centroid (eq. 11) and shape facts.

    Coordinates are window pixels (u, v); ``bbox`` is x, y, w, h (eq. 5 uses its centre).
    """

    stem_u: float
    stem_v: float
    centroid_u: float
    centroid_v: float
    area_px: float
    n_junctions: int
    has_junction: bool
    bbox: tuple[int, int, int, int]
    contour: np.ndarray  # (n, 1, 2) int32, window pixels


class PlantMasker:
    """Excess green, binarisation, opening/closing (Zhang 2025 Fig. 6 e-g) into reused buffers."""

    def __init__(self, settings: MaskSettings) -> None:
        self.settings = settings
        r = settings.morph_radius_px
        self._morph = ops.disk(r) if r > 0 else None
        self._mask: np.ndarray | None = None
        self._tmp: np.ndarray | None = None

    def __call__(self, bgr: np.ndarray) -> tuple[np.ndarray, float]:
        """Return the (reused) uint8 mask of a BGR window and the index threshold used."""
        s = self.settings
        h, w = bgr.shape[:2]
        if self._mask is None or self._mask.shape != (h, w):
            self._mask = np.empty((h, w), np.uint8)
            self._tmp = np.empty((h, w), np.uint8)
        if s.fitted is not None:  # a fitted index in place of Fig. 6e-f, its own threshold
            mask, t = s.fitted.apply(bgr, out=self._mask), s.fitted.threshold
        else:
            idx = ops.colour_index(bgr, cast(ops.Index, s.index))  # Fig. 6e: ExG = 2g - r - b
            t = ops.threshold_value(idx, s.threshold, s.threshold_value)
            # The floor keeps Otsu from splitting bare soil (soil ExG ~0 +- noise) into "plants".
            t = max(t, s.index_floor)
            # Fig. 6f: binarisation (OpenCV takes a scalar operand; its stubs do not say so).
            mask = cv2.compare(idx, t, cv2.CMP_GT, dst=self._mask)  # type: ignore[call-overload]
        if self._morph is not None:  # Fig. 6g: opening drops speckle, closing joins leaf gaps
            tmp = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._morph, dst=self._tmp)
            mask = cv2.morphologyEx(tmp, cv2.MORPH_CLOSE, self._morph, dst=self._mask)
        return mask, t


def external_contours(mask: np.ndarray) -> list[np.ndarray]:
    """Return the outer contours of a mask (cv2.findContours, RETR_EXTERNAL, every boundary px)."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return list(contours)


def thin(region: np.ndarray) -> np.ndarray:
    """Return the Zhang-Suen skeleton (uint8 0/255) of a binary region (eqs. 7-8)."""
    return cv2.ximgproc.thinning(region, thinningType=cv2.ximgproc.THINNING_ZHANGSUEN)


def junctions(skeleton: np.ndarray) -> np.ndarray:
    """Return the (n, 2) (u, v) skeleton pixels with >= 3 skeleton neighbours of 8 (eqs. 9-10).

    On a Zhang-Suen skeleton every step of a diagonal staircase also has 3 neighbours, so eq. (10)
    fires along diagonal limbs too, not only at branch points; eq. (13) then still picks the one
    nearest the centroid, which for a seedling is at or near the stem.
    """
    s01 = (skeleton > 0).astype(np.float32)
    count = cv2.filter2D(s01, -1, NEIGHBOUR_KERNEL, borderType=cv2.BORDER_CONSTANT)
    vs, us = np.nonzero((count >= 3.0) & (s01 > 0))  # eq. (10)
    return np.stack([us, vs], axis=-1)


class StemFinder:
    """Per plant: area threshold, erosion test for weeds, thinning, junctions, centroid, stem."""

    def __init__(self, settings: MaskSettings) -> None:
        self.settings = settings
        r = settings.erosion_radius_px
        self._erode = ops.disk(r) if r > 0 else None

    def __call__(
        self, mask: np.ndarray, skip: SkipTest | None = None
    ) -> tuple[list[StemFinding], int, int]:
        """Return the crop plants of a window mask, the regions dropped as weeds, and skipped.

        ``skip(centroid_u, centroid_v, bbox, contour)`` (window pixels) may say that a region is
        not wanted (cut by an edge, or already known from an earlier window): it is then neither
        eroded nor thinned.
        """
        s = self.settings
        found: list[StemFinding] = []
        weeds = skipped = 0
        for contour in external_contours(mask):
            # Cheap pre-filter on the polygon area (Pick: pixels <= polygon area + boundary px).
            if cv2.contourArea(contour) + len(contour) < s.min_area_px:
                continue
            kind, finding = self._one(contour, skip)
            weeds += kind == "weed"
            skipped += kind == "skipped"
            if finding is not None:
                found.append(finding)
        return found, weeds, skipped

    def _one(self, contour: np.ndarray, skip: SkipTest | None) -> tuple[str, StemFinding | None]:
        s = self.settings
        x, y, w, h = cv2.boundingRect(contour)
        pad = 1  # thinning and the neighbour count see a background border
        region = np.zeros((h + 2 * pad, w + 2 * pad), np.uint8)
        # The plant is its filled outer contour (holes between overlapping leaves filled), so the
        # skeleton has no loops around holes and the moments cover the whole plant.
        cv2.drawContours(region, [contour], 0, 255, thickness=cv2.FILLED,
                         offset=(pad - x, pad - y))  # fmt: skip
        m = cv2.moments(region, binaryImage=True)  # eq. (12): M_pq = sum x^p y^q I(x, y)
        area = m["m00"]
        if area < s.min_area_px:  # Fig. 6h: area threshold segmentation
            return "small", None
        ox, oy = x - pad, y - pad
        cu = m["m10"] / area + ox  # eq. (11), window pixels
        cv = m["m01"] / area + oy
        if skip is not None and skip(cu, cv, (x, y, w, h), contour):
            return "skipped", None
        if self._erode is not None:
            # Paper: erosion removes the weeds (smaller than the seedlings). A region survives if
            # anything is left after eroding it; the survivor keeps its full, uneroded shape for
            # the skeleton (eroding the crop too would cut thin leaves off the skeleton).
            core = cv2.erode(region, self._erode, borderType=cv2.BORDER_CONSTANT, borderValue=0)
            if not cv2.countNonZero(core):
                return "weed", None
        skel = thin(region)
        junc = junctions(skel)
        if len(junc):
            d2 = (junc[:, 0] + ox - cu) ** 2 + (junc[:, 1] + oy - cv) ** 2
            su, sv = junc[int(np.argmin(d2))] + np.array([ox, oy], float)  # eq. (13)
        else:
            su, sv = cu, cv  # no junction (a single leaf or a blob): fall back to the centroid
        return "crop", StemFinding(float(su), float(sv), cu, cv, float(area), len(junc),
                                   bool(len(junc)), (x, y, w, h), contour)  # fmt: skip
