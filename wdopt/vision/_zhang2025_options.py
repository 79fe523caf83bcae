"""Options of the Zhang et al. 2025 corn-stem pipeline (:class:`Zhang2025Options`), in metres.

The pipeline converts them to pixels with the camera's ground sampling distance at the image centre
(see :mod:`wdopt.vision.zhang2025`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from wdopt.vision import ops
from wdopt.vision._zhang2025_stitch import MotionModel
from wdopt.vision.fitted_index import check_index_option


@dataclass(frozen=True)
class Zhang2025Options:
    """Options of :class:`Zhang2025Pipeline`; lengths in metres, converted with the camera's ground
    sampling distance at the image centre.

    Attributes:
        overlap: the trigger's overlap fraction; with no odometry, a failed match is dead-reckoned
            by the nominal step ``(1 - overlap) * footprint length``.
        strip_length_m: mosaic length kept, from the newest frame's forward edge backwards. The
            default keeps a plant from when it enters the view (0.84 m ahead of the tines on the
            rig) until it has passed the tine axis.
        lateral_margin_m: strip width beyond the frame on either side (sideways drift).
        sift_scale: SIFT runs on the frame resized by this factor (1 = full resolution).
        sift_features: most SIFT key points kept per frame (the strongest; 0 = all).
        sift_contrast_threshold: SIFT's contrast threshold (OpenCV default 0.04; lower finds
            more key points on low-contrast soil).
        ratio: Lowe ratio, eq. (2) (paper: 0.75).
        ransac_reproj_px: RANSAC inlier distance, full-resolution pixels.
        min_matches, min_inliers: fewer ratio-test matches / RANSAC inliers is a failed match.
        max_linear_deviation: largest |entry| of (linear part of the ground motion - identity):
            rotation (rad) and scale change between consecutive frames.
        max_perspective_per_m: largest perspective term of the ground motion, 1/m.
        max_odometry_disagreement_m: a vision step further than this from the odometry step is
            rejected (odometry fallback); None: never compare.
        motion_model: how an accepted match moves the frame. "translation" (default): the
            median ground shift of the RANSAC inliers of the paper's homography, which is the
            whole motion of a machine on flat ground; "homography" (paper): the full RANSAC
            homography. Chained over many frames, the homography's noisy linear part is applied
            at ever longer lever arms and the error grows with the square of the frame count
            (measured: 17 mm after 7 frames, 2 m; the translation chain stays within 1 mm).
        index: colour index (paper: excess green, "exg"), or "fitted": the
            :class:`~wdopt.vision.fitted_index.FittedIndex` JSON at ``fitted_index_path`` (its own
            threshold; ``threshold``, ``threshold_value`` and ``index_floor`` are then not used).
        fitted_index_path: the JSON file of ``index="fitted"``.
        threshold, threshold_value: binarisation (ops.threshold_value); default Otsu (ExG + Otsu
            reached IoU 0.86 on the real carrotweed images).
        index_floor: lowest threshold on the index (0..255 scale): soil has ExG ~ 0, so Otsu on
            a plant-free window would otherwise split the soil noise.
        morph_radius_m: disc radius of the opening/closing.
        min_area_m2: area threshold (Fig. 6h).
        weed_erosion_radius_m: regions that vanish under an erosion by a disc of this radius are
            weeds (their leaves are narrower than 2 r).
        max_plant_length_m: largest plant extent along the row; the detection window reaches this
            far behind the newest frame so that plants cut by its back edge are seen whole.
        merge_radius_m: a stem detected within this distance of a stored one is the same plant
            (half the smallest plant spacing of the rig, 0.2 m, less the stem error).
        reuse_stem_within_m: a whole region whose centroid lies this close to a stored stem's
            centroid is that plant seen again unchanged: its stem is kept and the thinning
            skipped (most plants sit in the overlap of two frames); 0 recomputes every time.
        separator: the crop/weed step: None or "zhang2025" (default): the weed erosion above;
            "learned": the stems are found on the learned segmenter's crop pixels
            (:mod:`wdopt.vision.separators`), with no weed erosion.
        segmenter_path: the saved learned segmenter of ``separator="learned"``; None = the
            default model of the user's cache.
    """

    overlap: float = 0.4
    strip_length_m: float = 1.0
    lateral_margin_m: float = 0.05
    sift_scale: float = 0.5
    sift_features: int = 300
    sift_contrast_threshold: float = 0.03
    ratio: float = 0.75
    ransac_reproj_px: float = 3.0
    min_matches: int = 12
    min_inliers: int = 10
    max_linear_deviation: float = 0.05
    max_perspective_per_m: float = 0.1
    max_odometry_disagreement_m: float | None = 0.05
    motion_model: MotionModel = "translation"
    index: ops.Index | Literal["fitted"] = "exg"
    fitted_index_path: str | None = None
    threshold: ops.Threshold = "otsu"
    threshold_value: float = 0.0
    index_floor: float = 20.0
    morph_radius_m: float = 0.002
    min_area_m2: float = 2e-4
    weed_erosion_radius_m: float = 0.010
    max_plant_length_m: float = 0.25
    merge_radius_m: float = 0.08
    reuse_stem_within_m: float = 0.001
    separator: str | None = None
    segmenter_path: str | None = None

    def __post_init__(self) -> None:
        check_index_option(self.index, self.fitted_index_path, ops.INDICES, "zhang2025")
        if self.threshold not in ops.THRESHOLDS:
            raise ValueError(f"zhang2025: threshold must be one of {list(ops.THRESHOLDS)}, "
                             f"got {self.threshold!r}")  # fmt: skip
        if self.separator not in (None, "zhang2025", "learned"):
            raise ValueError(f"separator must be None, 'zhang2025' or 'learned', "
                             f"got {self.separator!r}")  # fmt: skip
        if not 0.0 <= self.overlap < 1.0:
            raise ValueError(f"overlap must be in [0, 1), got {self.overlap}")
        if not 0.0 < self.sift_scale <= 1.0:
            raise ValueError(f"sift_scale must be in (0, 1], got {self.sift_scale}")
        if self.motion_model not in ("homography", "translation"):
            raise ValueError(f"motion_model must be 'homography' or 'translation', "
                             f"got {self.motion_model!r}")  # fmt: skip
        for name in ("strip_length_m", "max_plant_length_m", "merge_radius_m", "ratio"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
