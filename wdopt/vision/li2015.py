"""Li et al. 2015 (sec. 2.2): crop positions and lateral offset for an intra-row weeder.

Whole frame -> the nearest crop of each row (distance to the blades) and the rows' lateral offset:

1. Plant mask: colour index + threshold (:func:`wdopt.vision.ops.plant_mask`). Default: Li's
   modified ExG eq. (1) > 0 (G > R and G > B); the paper's Otsu over eq. (1) is
   :meth:`Li2015Options.paper` (on real RGB most soil is exactly 0 in eq. (1) and Otsu then splits
   the plants: IoU 0.66 against 0.88 for > 0, see :mod:`wdopt.vision.ops`).
2. Target regions (sec. 2.2.2): per row, the ground band row line +- ``region_half_width_m``,
   shifted by the last frame's lateral offset, located on every image line through the general
   camera model (:mod:`wdopt.vision._li2015_regions`; Li's eq. (2) is its distortion-free special
   case) and cached per offset quantised to ``offset_step_m``.
3. Row histograms (sec. 2.2.3): plant pixels per image line in each region (one integral image),
   eq. (3) perspective factor, eq. (4) mean subtraction, eq. (5) 9-tap mean, runs of non-zero lines
   with an area threshold in m^2 of ground -> crop boxes (run lines x region columns).
4. The lowest complete crop box of each row: median filter inside the box, centroid of the region's
   plant pixels by moments, ground position through :class:`GroundMapper` (one call per frame).
5. Lateral offset (sec. 2.2.4, eqs. 8-10): template of the nominal rows matched to the lowest
   crops; it shifts the next frame's regions.

Conventions. Rows are numbered 0, 1, ... from the image left (machine +y) to the right, as Li's
1, 2, 3; row k's nominal centre line is y = ((rows - 1) / 2 - k) * row_spacing. ``lateral_offset_m``
is the machine y (left positive) of the matched template's centre, i.e. of the middle row's centre
line (for an even row count the centre between the middle rows), relative to the blade-set centre:
positive when the rows lie left of the blades. Li's offset (to the image right) is its negative.

Departures from the paper: the general camera model instead of eq. (2); the area threshold in m^2
of ground (Li's is in pixels); a crop whose box reaches the bottom image line is only partly in
view and its centroid biased, so by default the next crop up is the row's nearest
(``skip_cut_crops``); the 9-tap filter and the median kernel scale with the frame height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple, cast

import cv2
import numpy as np

from wdopt.models import camera as cm
from wdopt.vision import ops
from wdopt.vision._li2015_regions import RegionGeometry, RowRegions
from wdopt.vision._li2015_steps import (
    Runs,
    box_centroid,
    crop_boxes,
    find_runs,
    match_template,
    perspective_correct,
    region_counts,
    smooth,
    subtract_mean,
)
from wdopt.vision.fitted_index import check_index_option, load_for_options
from wdopt.vision.frame import FrameResult, GroundMapper, Plant, scaled_camera

__all__ = [
    "Histograms",
    "Li2015Options",
    "Li2015Pipeline",
    "RegionGeometry",
    "RowRegions",
    "Runs",
    "box_centroid",
    "crop_boxes",
    "find_runs",
    "match_template",
    "perspective_correct",
    "region_counts",
    "smooth",
    "subtract_mean",
]


@dataclass(frozen=True)
class Li2015Options:
    """Options of :class:`Li2015Pipeline`; lengths in metres, areas in m^2 of ground.

    Attributes:
        index: colour index ("mexg" = Li eq. 1, "exg", "exgr"), or "fitted": the
            :class:`~wdopt.vision.fitted_index.FittedIndex` JSON at ``fitted_index_path`` (its own
            threshold; ``threshold`` is then not used).
        fitted_index_path: the JSON file of ``index="fitted"``.
        threshold: "auto" (M > 0 on natural colour, Otsu on false colour; see ops), "fixed" (at
            ``threshold_value``), "otsu" (the paper) or "otsu-nonzero".
        threshold_value: index value for "fixed"; 0 with "mexg" is G > R and G > B.
        region_half_width_m: half the lateral ground width of a target region; None = 0.3 x the
            row spacing (0.15 m for Li's 0.5 m rows: a 0.1 m radius crop off its line by 0.05 m
            stays inside, and 0.2 m between regions is left to the inter-row weeds).
        offset_step_m: regions are built for the offset quantised to this step (5 mm, about two
            pixels at the image bottom of Li's rig) and cached.
        smooth_taps: eq. (5) window, 9 lines in the paper for 480 lines; scaled with the frame
            height (kept odd).
        min_crop_area_m2: a run of the processed histogram is a crop when its area is at least
            this (0.002 m^2: a 25 mm radius disc). The area is what is left after eq. (4), below
            the plant's own: on Li's rig with three crops per row, a 0.06 m radius five-lobed
            crop keeps 0.0059 of its 0.0076 m^2, a 20 mm weed 0.0008 of 0.0008.
        median_ksize: local median filter kernel (px at 480 lines, scaled, odd; 1 = none). Li
            does not give it; 3 removes the "single and isolated pixels" he filters for (and is
            8x faster than 5 in OpenCV).
        skip_cut_crops: skip a lowest crop whose box reaches the bottom image line (partly out of
            view: its centroid would be biased away from the blades) and take the next one up.
        max_offset_m: an offset estimate beyond +- this is rejected and the last one kept; None =
            half the row spacing (beyond it the template would match the neighbouring rows).
        all_crops: locate every crop box (``plants``); False: only each row's lowest, which is
            all the blades need (~0.15 ms less per frame).
        return_mask: put a copy of the plant mask in the result.
    """

    index: ops.Index | Literal["fitted"] = "mexg"
    fitted_index_path: str | None = None
    threshold: ops.Threshold = "auto"
    threshold_value: float = 0.0
    region_half_width_m: float | None = None
    offset_step_m: float = 0.005
    smooth_taps: int = 9
    min_crop_area_m2: float = 0.002
    median_ksize: int = 3
    skip_cut_crops: bool = True
    max_offset_m: float | None = None
    all_crops: bool = True
    return_mask: bool = True

    def __post_init__(self) -> None:
        check_index_option(self.index, self.fitted_index_path, ops.INDICES, "li2015")
        if self.threshold not in ops.THRESHOLDS:
            raise ValueError(
                f"li2015: threshold must be one of {list(ops.THRESHOLDS)}, got {self.threshold!r}"
            )
        positive = {
            "offset_step_m": self.offset_step_m,
            "region_half_width_m": self.region_half_width_m,
            "max_offset_m": self.max_offset_m,
        }
        for name, value in positive.items():
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"li2015: {name} must be a finite number > 0 m, got {value}")
        if not (math.isfinite(self.min_crop_area_m2) and self.min_crop_area_m2 >= 0.0):
            raise ValueError(
                f"li2015: min_crop_area_m2 must be >= 0 m^2, got {self.min_crop_area_m2}"
            )
        for name, taps in (("smooth_taps", self.smooth_taps), ("median_ksize", self.median_ksize)):
            if taps < 1 or taps % 2 == 0:
                raise ValueError(f"li2015: {name} must be an odd number of pixels >= 1, got {taps}")

    @classmethod
    def paper(cls, **changes: Any) -> Li2015Options:
        """Return the paper's settings: Otsu over eq. (1), the lowest crop taken even if cut."""
        base: dict[str, Any] = {"index": "mexg", "threshold": "otsu", "skip_cut_crops": False}
        base.update(changes)
        return cls(**base)


class Histograms(NamedTuple):
    """Step 3's row histograms, each (rows, H) in image-line order (v = 0 at the top)."""

    counts: np.ndarray  # plant pixels per line in each region
    corrected: np.ndarray  # eq. (3): times W_0 / W_i
    above_mean: np.ndarray  # eq. (4): minus the region's mean, clipped at 0
    smoothed: np.ndarray  # eq. (5): 9-tap mean


class _Crop(NamedTuple):
    row: int
    u_px: float
    v_px: float
    area_px: float
    area_m2: float
    box: tuple[int, int, int, int]
    lowest: bool
    cut: bool
    slot: int  # position in the frame's crop list (and in the ground mapper's answer)


def _odd_scaled(taps: int, scale: float) -> int:
    n = max(round(taps * scale), 1)
    return n if n % 2 else n + 1


class _SizeState:
    """Everything built once per frame size: geometry, ground mapper, buffers."""

    def __init__(
        self, cam: cm.PinholeCamera, rig_height_px: int, row_y_m: np.ndarray, opts: Li2015Options,
        half_width_m: float,
    ) -> None:  # fmt: skip
        h, w = cam.image_height_px, cam.image_width_px
        self.shape = (h, w)
        self.geometry = RegionGeometry(cam, row_y_m, half_width_m, opts.offset_step_m)
        self.mapper = GroundMapper(cam, capacity=32)
        self.mask = np.zeros((h, w), np.uint8)
        self.work = np.zeros(3 * h * w, np.uint8)
        # Integral of the 0/255 mask: int32 holds it up to 8.4 Mpx (4K frames need float64).
        self.sdepth = cv2.CV_32S if 255 * h * w < 2**31 else cv2.CV_64F
        self.integral = np.zeros((h + 1, w + 1), np.int32 if self.sdepth == cv2.CV_32S else float)
        scale = h / rig_height_px
        self.taps = _odd_scaled(opts.smooth_taps, scale) if opts.smooth_taps > 1 else 1
        self.ksize = _odd_scaled(opts.median_ksize, scale) if opts.median_ksize > 1 else 1


class Li2015Pipeline:
    """Li 2015 crop positioning and lateral offset, built once per rig and frame size.

    Args:
        camera: the rig camera (its image size is the expected frame size; other sizes are
            handled with :func:`scaled_camera`, rebuilt lazily).
        row_spacing_m: nominal row spacing D.
        rows: number of rows in view (one target region and one blade each).
        options: see :class:`Li2015Options`.

    State: the lateral offset of the last matched frame, which places the next frame's regions;
    :meth:`reset` forgets it (new pass, headland turn).
    """

    def __init__(
        self,
        camera: cm.PinholeCamera,
        *,
        row_spacing_m: float,
        rows: int = 3,
        options: Li2015Options | None = None,
    ) -> None:
        if not (math.isfinite(row_spacing_m) and row_spacing_m > 0.0):
            raise ValueError(f"li2015: row_spacing_m must be > 0 m, got {row_spacing_m}")
        if rows < 1:
            raise ValueError(f"li2015: rows must be >= 1, got {rows}")
        self.options = opts = options or Li2015Options()
        self._fitted = load_for_options(opts.index, opts.fitted_index_path)
        self.camera = camera
        self.row_spacing_m = float(row_spacing_m)
        self.rows = int(rows)
        self.row_y_m = ((rows - 1) / 2 - np.arange(rows)) * self.row_spacing_m
        hw = opts.region_half_width_m
        self.half_width_m = 0.3 * self.row_spacing_m if hw is None else float(hw)
        if rows > 1 and self.half_width_m > self.row_spacing_m / 2:
            raise ValueError(
                f"li2015: region_half_width_m ({self.half_width_m} m) must be <= half the row "
                f"spacing ({self.row_spacing_m / 2} m): target regions would overlap"
            )
        mo = opts.max_offset_m
        self.max_offset_m = self.row_spacing_m / 2 if mo is None else float(mo)
        self._rig_state = self._state = self._build(camera)
        self._offset_m = 0.0

    @classmethod
    def from_rig(cls, rig: Any, options: Li2015Options | None = None) -> Li2015Pipeline:
        """Build the pipeline from a :class:`wdopt.rigs.Rig` (camera, row spacing, rows)."""
        if rig.camera is None or rig.field.row_spacing_m is None:
            raise ValueError(f"li2015: rig {rig.name!r} needs [camera] and [field] row_spacing_mm")
        rows = rig.field.rows if rig.field.rows is not None else 3
        return cls(rig.camera, row_spacing_m=rig.field.row_spacing_m, rows=rows, options=options)

    @property
    def lateral_offset_m(self) -> float:
        """The current lateral offset (machine y of the rows' centre; see the module docstring)."""
        return self._offset_m

    def reset(self) -> None:
        """Forget the tracked lateral offset: the next frame's regions are the nominal rows."""
        self._offset_m = 0.0

    def _build(self, cam: cm.PinholeCamera) -> _SizeState:
        return _SizeState(cam, self.camera.image_height_px, self.row_y_m, self.options,
                          self.half_width_m)  # fmt: skip

    def _state_for(self, h: int, w: int) -> _SizeState:
        # The rig's own size is kept built; one other size at a time is built on demand.
        if self._state.shape != (h, w):
            if self._rig_state.shape == (h, w):
                self._state = self._rig_state
            else:
                self._state = self._build(scaled_camera(self.camera, w, h))
        return self._state

    def regions(self, offset_m: float | None = None) -> RowRegions:
        """Return the target regions (step 2) for the current frame size, cached per offset.

        Args:
            offset_m: lateral offset to place them with; None = the tracked one.
        """
        return self._state.geometry.regions(self._offset_m if offset_m is None else offset_m)

    def plant_mask(self, frame_bgr: np.ndarray) -> np.ndarray:
        """Return step 1's plant mask (255 = plant) of a valid frame: an internal buffer, valid
        until the next call (frames of a new size rebuild the pipeline for that size)."""
        st = self._state_for(frame_bgr.shape[0], frame_bgr.shape[1])
        return self._plant_mask(np.ascontiguousarray(frame_bgr), st)

    def histograms(self, mask: np.ndarray, regions: RowRegions | None = None) -> Histograms:
        """Return step 3's histograms of a plant mask (of the current frame size)."""
        return self._histograms(mask, self.regions() if regions is None else regions, self._state)

    def process(self, frame_bgr: object) -> FrameResult:
        """Locate the nearest crop of each row and the lateral offset in one BGR frame.

        Never raises on a bad frame (status "bad_frame" with the reason). Status "no_plants":
        no crop box in any region; "ok" otherwise, with ``plants`` = every crop box's centroid
        (``extra``: row, lowest, cut, area_m2). Outputs:
        ``rows`` (per row: row, found, u_px, v_px, x_m, y_m, distance_to_blades_m, area_px,
        area_m2, box_px [u0, v0, u1, v1], crops, skipped_cut; None where not found),
        ``lateral_offset_m`` (after this frame), ``offset_status`` ("matched", "kept: no crop",
        "kept: out of range"), ``offset_rows_used``, ``region_offset_m`` (the quantised offset
        this frame's regions were placed with).
        """
        try:
            img = ops.check_frame(frame_bgr)
            st = self._state_for(img.shape[0], img.shape[1])
        except (ops.FrameError, ValueError) as e:
            return FrameResult("bad_frame", message=str(e))
        mask = self._plant_mask(img, st)
        regions = st.geometry.regions(self._offset_m)
        hist = self._histograms(mask, regions, st)
        runs = find_runs(hist.smoothed, regions.line_area_m2, self.options.min_crop_area_m2)
        return self._locate(img, mask, regions, runs, hist.above_mean, st)

    def _plant_mask(self, img: np.ndarray, st: _SizeState) -> np.ndarray:
        o = self.options
        if self._fitted is not None:
            return self._fitted.apply(img, out=st.mask)
        return ops.plant_mask(img, index=cast(ops.Index, o.index), threshold=o.threshold,
                              value=o.threshold_value, out=st.mask, work=st.work)  # fmt: skip

    def _histograms(self, mask: np.ndarray, regions: RowRegions, st: _SizeState) -> Histograms:
        cv2.integral(mask, st.integral, st.sdepth)
        counts = region_counts(st.integral, regions)
        corrected = perspective_correct(counts, regions.factor)  # eq. (3)
        above = subtract_mean(corrected, regions.valid)  # eq. (4)
        return Histograms(counts, corrected, above, smooth(above, st.taps))  # eq. (5)

    def _locate(
        self, img: np.ndarray, mask: np.ndarray, regions: RowRegions, runs: list[Runs],
        above: np.ndarray, st: _SizeState,
    ) -> FrameResult:  # fmt: skip
        """Steps 4 and 5: crop centroids, ground positions, lateral offset, the result."""
        h = img.shape[0]
        skip, all_crops = self.options.skip_cut_crops, self.options.all_crops
        bottom, top = above[:, h - 1].tolist(), above[:, 0].tolist()
        crops: list[_Crop] = []
        lowest: list[_Crop | None] = []
        skipped: list[bool] = []
        for k, r in enumerate(runs):
            boxes, areas = crop_boxes(regions, k, r), r.area_m2.tolist()
            low: _Crop | None = None
            skip_k = False
            for j in range(len(boxes) - 1, -1, -1):  # from the image bottom (the blades) up
                box = boxes[j]
                cut = box[3] == h and bottom[k] > 0.0  # partly below the image: nearest the blades
                is_low = low is None and not (cut and skip)
                skip_k = skip_k or (low is None and cut and skip)
                if low is not None and not all_crops:
                    break
                cut = cut or (box[1] == 0 and top[k] > 0.0)  # or partly above it
                found = box_centroid(mask, regions, k, box, st.ksize if is_low else 1)
                if found is None:
                    continue
                u, v, area_px = found
                crop = _Crop(k, u, v, area_px, areas[j], box, is_low, cut, len(crops))
                crops.append(crop)
                low = crop if is_low else low
            lowest.append(low)
            skipped.append(skip_k)
        pix = np.array([(c.u_px, c.v_px) for c in crops], dtype=float).reshape(-1, 2)
        ground = st.mapper(pix).tolist() if crops else []  # one camera-model call per frame
        plants = tuple(
            Plant(u_px=c.u_px, v_px=c.v_px, x_m=g[0], y_m=g[1], area_px=c.area_px, cls="crop",
                  extra={"row": float(c.row), "lowest": float(c.lowest), "cut": float(c.cut),
                         "area_m2": c.area_m2})
            for c, g in zip(crops, ground, strict=True)
        )  # fmt: skip
        deviation = np.full(self.rows, np.nan)
        rows_out = []
        for k, c in enumerate(lowest):
            row: dict[str, Any] = {"row": k, "found": c is not None, "crops": len(runs[k].start),
                                   "skipped_cut": skipped[k]}  # fmt: skip
            if c is None:
                row.update(dict.fromkeys(("u_px", "v_px", "x_m", "y_m", "distance_to_blades_m",
                                          "area_px", "area_m2", "box_px")))  # fmt: skip
            else:
                x, y = ground[c.slot]
                deviation[k] = y - self.row_y_m[k]
                row.update(u_px=c.u_px, v_px=c.v_px, x_m=x, y_m=y, distance_to_blades_m=x,
                           area_px=c.area_px, area_m2=c.area_m2, box_px=list(c.box))  # fmt: skip
            rows_out.append(row)
        offset, used = match_template(deviation)
        if used == 0:
            status = "kept: no crop"
        elif abs(offset) > self.max_offset_m:
            status = "kept: out of range"
        else:
            status = "matched"
            self._offset_m = offset
        outputs = {
            "rows": rows_out,
            "lateral_offset_m": self._offset_m,
            "offset_status": status,
            "offset_rows_used": used,
            "region_offset_m": regions.offset_m,
        }
        mask_out = mask.copy() if self.options.return_mask else None
        return FrameResult("ok" if plants else "no_plants", plants, outputs, mask=mask_out)
