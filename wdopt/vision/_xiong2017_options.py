"""Options of the Xiong et al. 2017 crop/weed pipeline (:class:`Xiong2017Options`), in metres.

The pipeline converts lengths and areas to pixels with the camera's ground sampling distance at the
image centre (see :mod:`wdopt.vision.xiong2017`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from wdopt.vision import ops
from wdopt.vision._xiong2017_colour import HsvColourModel
from wdopt.vision._xiong2017_shape import ShapeRule
from wdopt.vision.aim import AIMS
from wdopt.vision.fitted_index import check_index_option

Segmentation = Literal["auto", "hsv", "index"]


@dataclass(frozen=True, kw_only=True)
class Xiong2017Options:
    """Options of :class:`Xiong2017Pipeline`; lengths in metres, areas in m^2 (ground, at the image
    centre's sampling distance: 1 mm/px on the Xiong rig).

    Attributes:
        segmentation: "hsv" (needs ``hsv``), "index" (``ops.plant_mask`` with ``index``,
            ``threshold``, ``threshold_value``), or "auto" (default): "hsv" if ``hsv`` is set.
        hsv: the trained colour model (:func:`train_hsv_from_points` / ``_from_mask``).
        index, threshold, threshold_value: the colour index path; default Li's M > 0.
            ``index="fitted"``: the :class:`~wdopt.vision.fitted_index.FittedIndex` saved as JSON
            at ``fitted_index_path`` (its own threshold; ``threshold`` is then not used).
        fitted_index_path: the JSON file of ``index="fitted"``.
        median_px: median filter side, pixels (it removes pixel noise, so it is not a ground
            length); 3 = MATLAB medfilt2's default; 1 = off.
        fill_holes: fill holes of the filtered mask (MATLAB imfill "holes"), as the paper.
        erosion_radius_m: erosion disc radius; None (default) = automatic, see the module doc.
        fallback_erosion_radius_m: the automatic radius when no isolated weed-sized object is
            in view (8 mm: more than the 7.2 mm inscribed radius of a 15 mm three-lobed weed).
        weed_max_area_m2: largest isolated object counted as a weed by the automatic radius
            (1e-3 m^2: a 17.8 mm radius disc; the paper's tray crops are several times larger).
        dilation_ratio: dilation radius / erosion radius (the paper: "a bigger value"); 1.5
            restores 5-7 lobed crops of 40-60 mm eroded by up to 9 mm (they need 1.04-1.3). A
            larger ratio takes more of a touching weed into the crop (synthetic fields: 36, 32,
            30 of 48 touching weeds found at 1.2, 1.5, 1.75) but puts fewer weed centroids on
            crops on the carrotweed photos (19 % at 1.5, 14 % at 2).
        min_area_m2: smaller objects are dropped after the subtraction (bwareaopen); 4e-5 m^2
            = 40 px, a 3.6 mm radius disc, below the smallest weed (8 mm) and above restoration
            slivers.
        isolated_by: "morphology" (default): classes from the erosion/dilation; "shape": a plant
            touching nothing is classed by ``shape_rule`` on (solidity, compactness).
        shape_rule: the rule for ``isolated_by="shape"``.
        mapper_capacity: pixels per compiled GroundMapper call (more go in chunks).
        separator: the crop/weed separation step: None or "xiong2017" (default): the erosion and
            dilation above; "learned": the classes of the learned segmenter's class mask
            (:mod:`wdopt.vision.separators`), which replaces steps 3-4.
        segmenter_path: the saved :class:`~wdopt.vision.learned.model.LearnedSegmenter` of
            ``separator="learned"`` (a cwfid model for false-colour frames, say); None = the
            default model of the user's cache.
        plant_vote: with ``separator="learned"``, give every plant (connected weed and crop
            pixels) its majority class before the objects are taken
            (:func:`~wdopt.vision.separators.plant_vote`): no shot at weed fragments on a crop.
        aim: where a weed's target point is: "centroid" (default, the paper's) or "clear": the
            weed pixel deepest inside the weed among those at least ``aim_clearance_m`` from
            every crop pixel (:mod:`wdopt.vision.aim`); a weed with no such pixel is not a
            target (``outputs["weeds_unreachable"]``).
        aim_clearance_m: the "clear" aim's least distance from a crop pixel (5 mm: 2.5x the
            paper's 1.97 mm mean pointing error).
    """

    segmentation: Segmentation = "auto"
    hsv: HsvColourModel | None = None
    index: ops.Index | Literal["fitted"] = "mexg"
    fitted_index_path: str | None = None
    threshold: ops.Threshold = "auto"
    threshold_value: float = 0.0
    median_px: int = 3
    fill_holes: bool = True
    erosion_radius_m: float | None = None
    fallback_erosion_radius_m: float = 0.008
    weed_max_area_m2: float = 1.0e-3
    dilation_ratio: float = 1.5
    min_area_m2: float = 4.0e-5
    isolated_by: Literal["morphology", "shape"] = "morphology"
    shape_rule: ShapeRule = field(default_factory=ShapeRule)
    mapper_capacity: int = 128
    separator: str | None = None
    segmenter_path: str | None = None
    plant_vote: bool = False
    aim: Literal["centroid", "clear"] = "centroid"
    aim_clearance_m: float = 0.005

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"Xiong2017Options: {name} {why}, got {getattr(self, name)!r}")

        if self.segmentation not in ("auto", "hsv", "index"):
            raise bad("segmentation", "must be 'auto', 'hsv' or 'index'")
        if self.segmentation == "hsv" and self.hsv is None:
            raise bad("hsv", "must be a trained HsvColourModel when segmentation='hsv'")
        check_index_option(self.index, self.fitted_index_path, ops.INDICES, "Xiong2017Options")
        if self.threshold not in ops.THRESHOLDS:
            raise bad("threshold", f"must be one of {list(ops.THRESHOLDS)}")
        if self.median_px < 1 or self.median_px % 2 == 0:
            raise bad("median_px", "must be an odd number of pixels >= 1")
        if self.erosion_radius_m is not None and not self.erosion_radius_m > 0:
            raise bad("erosion_radius_m", "must be > 0 m or None (automatic)")
        for name in ("fallback_erosion_radius_m", "weed_max_area_m2"):
            if not getattr(self, name) > 0:
                raise bad(name, "must be > 0")
        if not self.dilation_ratio >= 1.0:
            raise bad("dilation_ratio", "must be >= 1 (the paper dilates by a bigger value)")
        if not self.min_area_m2 >= 0:
            raise bad("min_area_m2", "must be >= 0 m^2")
        if self.isolated_by not in ("morphology", "shape"):
            raise bad("isolated_by", "must be 'morphology' or 'shape'")
        if self.mapper_capacity < 1:
            raise bad("mapper_capacity", "must be >= 1")
        if self.separator not in (None, "xiong2017", "learned"):
            raise bad("separator", "must be None, 'xiong2017' or 'learned'")
        if self.aim not in AIMS:
            raise bad("aim", f"must be one of {list(AIMS)}")
        if not (math.isfinite(self.aim_clearance_m) and self.aim_clearance_m >= 0):
            raise bad("aim_clearance_m", "must be a finite length >= 0 m")

    @property
    def uses_learned(self) -> bool:
        """Whether the crop/weed classes come from the learned segmenter."""
        return self.separator == "learned"

    @property
    def uses_hsv(self) -> bool:
        """Whether the plant mask comes from the HSV colour model."""
        return self.segmentation == "hsv" or (self.segmentation == "auto" and self.hsv is not None)
