"""Xiong 2017 sec. 2.3.2 / Fig. 5: plant mask clean-up and crop/weed separation by erosion and
dilation, on preallocated buffers (one set per frame size).

Morphology by distance transform: erosion by a disc of radius r keeps a pixel iff its distance to
the nearest soil pixel exceeds r, and dilation by a disc of radius R takes every pixel within R of
the eroded image; both are one chamfer distance transform (OpenCV's 5x5 mask, within ~2 % of the
Euclidean distance) whose cost does not grow with the radius, where ``cv2.erode`` with a disc of
radius 16 px costs ~9x a distance transform and grows with r^2. Outside the frame counts as plant,
as in ``cv2.erode`` and MATLAB ``imerode``, so a plant cut by the frame edge is not eaten from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from wdopt.vision import ops

_MAX_BOXES = 16  # more core blobs than this: one box around all
_MAX_MEASURED = 12  # more candidate objects than this: one connected-components pass
_DT_MASK = 5  # chamfer 5x5: a=1, b=1.4, c=2.1969 (OpenCV); DIST_MASK_PRECISE costs ~12x more


@dataclass(frozen=True)
class Objects:
    """Kept connected components of one mask (area >= the minimum), with their outer contours."""

    areas_px: np.ndarray  # (k,) pixel counts
    centroids_px: np.ndarray  # (k, 2) (u, v)
    contours: tuple[np.ndarray, ...]  # k outer contours, (n, 1, 2) int32, CHAIN_APPROX_NONE
    anchors: np.ndarray  # (k, 2) int (x, y): one pixel of each object (its contour's first point)


def find_objects(mask: np.ndarray, min_area_px: float) -> Objects:
    """Return the 8-connected objects of a mask with at least min_area_px pixels.

    From the outer contours (``RETR_CCOMP``'s top level: every object has exactly one). With few
    candidates, each object's pixels are measured in its bounding box (:func:`_measure`); with
    many, one ``connectedComponentsWithStats`` pass is cheaper. Both give exact pixel counts and
    centroids.
    """
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    outer = []
    if contours:
        for c, hier in zip(contours, hierarchy[0], strict=True):
            # Pixel count <= polygon area + boundary pixels: skip the surely small for free.
            if hier[3] == -1 and cv2.contourArea(c) + len(c) >= min_area_px:
                outer.append((c, hier[2] != -1))
    areas: list[float] = []
    cents: list[tuple[float, float]] = []
    kept: list[np.ndarray] = []
    if len(outer) > _MAX_MEASURED:
        _, labels, stats, cc = cv2.connectedComponentsWithStatsWithAlgorithm(
            mask, 8, cv2.CV_32S, cv2.CCL_BBDT
        )
        for c, _ in outer:
            lab = labels[c[0, 0, 1], c[0, 0, 0]]
            if stats[lab, cv2.CC_STAT_AREA] >= min_area_px:
                areas.append(float(stats[lab, cv2.CC_STAT_AREA]))
                cents.append((float(cc[lab, 0]), float(cc[lab, 1])))
                kept.append(c)
    else:
        for c, has_holes in outer:
            pixels, u, v = _measure(mask, c, has_holes=has_holes)
            if pixels >= min_area_px:
                areas.append(pixels)
                cents.append((u, v))
                kept.append(c)
    if not kept:
        return Objects(np.zeros(0), np.zeros((0, 2)), (), np.zeros((0, 2), np.int64))
    return Objects(
        np.array(areas),
        np.array(cents),
        tuple(kept),
        np.array([c[0, 0] for c in kept], dtype=np.int64),
    )


def _measure(mask: np.ndarray, contour: np.ndarray, *, has_holes: bool) -> tuple[float, ...]:
    """Return (pixel count, u, v) of the object bounded by an outer contour in a mask.

    Its pixels: the filled contour AND the mask; with holes, which may hold other objects, a
    flood fill from the contour's first pixel within the box instead (exact, a little slower).
    """
    x, y, w, h = cv2.boundingRect(contour)
    box = mask[y : y + h, x : x + w]
    if has_holes:
        ff = np.zeros((h + 2, w + 2), np.uint8)
        sx, sy = contour[0, 0]
        flags = 8 | (255 << 8) | cv2.FLOODFILL_MASK_ONLY
        cv2.floodFill(box.copy(), ff, (int(sx - x), int(sy - y)), 255, 0, 0, flags)
        inside = ff[1:-1, 1:-1]
    else:
        inside = np.zeros((h, w), np.uint8)
        cv2.drawContours(inside, [contour], 0, 255, cv2.FILLED, offset=(-x, -y))
        cv2.bitwise_and(inside, box, dst=inside)
    m = cv2.moments(inside, binaryImage=True)
    return m["m00"], x + m["m10"] / m["m00"], y + m["m01"] / m["m00"]


class Separator:
    """Buffers and steps (b) -> (h) of Fig. 5 for one frame size."""

    def __init__(self, height_px: int, width_px: int) -> None:
        self.shape = (height_px, width_px)
        u8 = lambda: np.zeros(self.shape, np.uint8)  # noqa: E731
        self.plant = u8()  # Fig. 5(c)
        self.core = u8()  # Fig. 5(d)
        self.crop = u8()  # Fig. 5(f)
        self.weed = u8()  # Fig. 5(g)
        self._tmp = u8()
        self._dt_plant = np.zeros(self.shape, np.float32)
        self._dt_core = np.zeros(self.shape, np.float32)
        self.labels: np.ndarray | None = None  # components of (c), when the last run made them
        self.stats: np.ndarray | None = None

    def clean(self, raw: np.ndarray, *, median_px: int, fill_holes: bool) -> np.ndarray:
        """Fig. 5(b) -> (c): median filter (Xiong's "medium filter"), then imfill; into plant."""
        if median_px > 1:
            cv2.medianBlur(raw, median_px, dst=self._tmp)
        else:
            np.copyto(self._tmp, raw)
        if fill_holes:
            np.copyto(self.plant, ops.fill_holes(self._tmp))
        else:
            np.copyto(self.plant, self._tmp)
        return self.plant

    def plant_components(self) -> tuple[np.ndarray, np.ndarray]:
        """Label the 8-connected components of (c); return (labels, stats) and keep them."""
        _, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
            self.plant, 8, cv2.CV_32S, cv2.CCL_BBDT
        )
        self.labels, self.stats = labels, stats
        return labels, stats

    def auto_radius(self, *, min_area_px: float, weed_max_area_px: float) -> float | None:
        """Return the smallest erosion radius (px) at which every isolated weed-sized object
        vanishes, or None if there is none.

        Weed-sized: a component of (c) with min_area_px <= area <= weed_max_area_px not touching
        the frame edge (a plant cut by the edge may be any size). An object vanishes under
        erosion by radius r iff its largest distance to soil is <= r, so the radius is the
        largest such distance over those objects (the radius of their largest inscribed disc).
        """
        cv2.distanceTransform(self.plant, cv2.DIST_L2, _DT_MASK, dst=self._dt_plant)
        contours, hierarchy = cv2.findContours(self.plant, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
        h, w = self.shape
        best: float | None = None
        for c, hier in zip(contours, hierarchy[0] if contours else (), strict=True):
            if hier[3] != -1:  # a hole's boundary
                continue
            poly = cv2.contourArea(c)
            # Pixel count lies in [polygon area, polygon area + boundary pixels].
            if poly > weed_max_area_px or poly + len(c) < min_area_px:
                continue
            x, y, bw, bh = cv2.boundingRect(c)
            if x == 0 or y == 0 or x + bw == w or y + bh == h:
                continue
            inside = np.zeros((bh, bw), np.uint8)
            cv2.drawContours(inside, [c], 0, 255, cv2.FILLED, offset=(-x, -y))
            cv2.bitwise_and(inside, self.plant[y : y + bh, x : x + bw], dst=inside)
            area = cv2.countNonZero(inside)
            if not min_area_px <= area <= weed_max_area_px:
                continue
            _, top, _, _ = cv2.minMaxLoc(self._dt_plant[y : y + bh, x : x + bw], mask=inside)
            best = top if best is None else max(best, top)
        return best

    def split(self, radius_px: float, dilation_px: float, *, have_dt: bool) -> None:
        """Fig. 5(c) -> (d) -> (e) -> (f), (g): erode, dilate, AND with (c), subtract from (c).

        Args:
            radius_px: erosion disc radius.
            dilation_px: dilation disc radius (the paper: "a bigger value" than the erosion).
            have_dt: the distance transform of (c) is already in its buffer (auto radius).
        """
        if not have_dt:
            cv2.distanceTransform(self.plant, cv2.DIST_L2, _DT_MASK, dst=self._dt_plant)
        # (d) = (c) eroded. (The cv2 stubs lack compare's scalar overload.)
        cv2.compare(self._dt_plant, radius_px, cv2.CMP_GT, dst=self.core)  # type: ignore[call-overload]
        if not cv2.countNonZero(self.core):
            self.crop[:] = 0
            np.copyto(self.weed, self.plant)
            return
        self._dilate_core(dilation_px)  # (e), into _tmp
        cv2.bitwise_and(self._tmp, self.plant, dst=self.crop)  # (f) = (e) x (c)
        cv2.subtract(self.plant, self.crop, dst=self.weed)  # (g) = (c) - (f)

    def _dilate_core(self, radius_px: float) -> None:
        """(e): pixels within radius_px of the core, into _tmp.

        The distance transform of the complement of the core costs ~3x that of the plant mask
        (most pixels are far from any core), so it runs only in a box around each core blob,
        grown by the radius: a pixel within the radius of a blob lies in that blob's box, so the
        union over boxes is exact. Many blobs: one box around all of them.
        """
        h, w = self.shape
        m = math.ceil(radius_px) + 1
        blobs, _ = cv2.findContours(self.core, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        boxes = [cv2.boundingRect(c) for c in blobs]
        if len(boxes) > _MAX_BOXES:
            boxes = [cv2.boundingRect(self.core)]
        self._tmp[:] = 0
        for x, y, bw, bh in boxes:
            x0, y0, x1, y1 = max(x - m, 0), max(y - m, 0), min(x + bw + m, w), min(y + bh + m, h)
            core, near = self.core[y0:y1, x0:x1], self._tmp[y0:y1, x0:x1]
            inv = cv2.bitwise_not(core)
            dist = cv2.distanceTransform(inv, cv2.DIST_L2, _DT_MASK)
            within = cv2.compare(dist, radius_px, cv2.CMP_LE)  # type: ignore[call-overload]
            cv2.bitwise_or(near, within, dst=near)
