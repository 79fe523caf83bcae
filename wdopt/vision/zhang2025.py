"""Corn stem localisation of Zhang et al. 2025 (INMATEH 75): distance-triggered frames, SIFT
stitching into a bounded strip, excess-green plant mask, skeleton-junction stems, plant spacing.

Steps (paper section "Identification and localization methods for corn sprouts"):

1. Capture: :class:`DistanceTrigger` says when to take a frame from the odometry, so consecutive
   frames overlap by a chosen fraction of the footprint at any speed (the paper times shots from
   the vehicle speed).
2. Stitching, eqs. (1)-(4): SIFT key points, ``BFMatcher.knnMatch`` with k = 2, ratio test 0.75,
   RANSAC homography (``cv2.findHomography``); the new frame is warped into the strip. The strip
   is a sliding window of ``strip_length_m`` of mosaic rows (bounded memory). Mosaic pixels are the
   first frame's pixels extended, so the first frame's camera model maps them to metres (the
   *field frame*: the machine frame at the first frame). Each homography is checked against what
   a machine on flat ground can do (a ground translation; for the rig's downward camera, an image
   translation); a failed match or check is a status and the frame is placed by dead reckoning
   from the odometry (or the trigger's nominal step), flagged in the outputs.
3. Plant mask, Fig. 6: excess green, binarisation (Otsu, floored), opening/closing, area
   threshold, and erosion to drop the weeds (smaller than the corn seedlings).
4. Stems, eqs. (5)-(13): outer contours (``cv2.findContours``), Zhang-Suen thinning, skeleton
   junctions (>= 3 of 8 neighbours, eq. 10), centroid by moments (eqs. 11-12), stem = the junction
   nearest the centroid (eq. 13), or the centroid when the skeleton has no junction (flagged).
5. Metres, eqs. (14)-(17): the shared camera model (:class:`~wdopt.vision.frame.GroundMapper`)
   maps pixels to ground metres; eqs. (14)-(16) are its special case for a camera looking straight
   down (:func:`nadir_ground_from_pixels`, tested equal), and eq. (17) gives the plant spacing.

Outputs: ``FrameResult.plants`` are the crop stems held in the strip (seen in this or earlier
frames), sorted by distance ahead of the tines, with ``x_m, y_m`` in the machine frame **at the time
of the newest frame** (what the tine controller needs); ``extra`` holds the field-frame position.
``outputs`` has ``plant_spacing_m`` (eq. 17 between consecutive stems) and the stitching
diagnostics (see :meth:`Zhang2025Pipeline.process`).

Departures from the paper, each for a stated reason: an accepted match moves the frame by the
ground translation of the RANSAC inliers, not by the full homography (``motion_model``; chained
over a strip the homography's noisy linear part grows the error with the square of the frame
count, a translation is all a machine on flat ground does; the homography still gives the inliers
and the sanity check, and ``motion_model="homography"`` restores the paper's chain); the newest
frame overwrites the strip instead of multi-band blending (detection needs the newest view, not a
seamless picture); the erosion only *selects* crop regions, whose uneroded shape is then thinned
(eroding the crop would cut its thin leaves off the skeleton); plants are filled outer contours
(holes between overlapping leaves would put loops and false junctions into the skeleton); the
inscribed-circle construction of eqs. (5)-(6) is replaced by the Zhang-Suen thinning the paper
refines it with; SIFT runs on a half-resolution copy by default (four times faster; the measured
shift error stays sub-pixel, see the tests); a plant found again unchanged keeps its stem
(``reuse_stem_within_m``) instead of being thinned once per frame that sees it.

Mosaic coordinates grow by one frame step per frame (about -290 px per frame on the rig); call
:meth:`Zhang2025Pipeline.reset` at the end of each row so that they stay small for the float32
JAX mapper.

Parts: the options (``_zhang2025_options``), capture trigger (``_zhang2025_trigger``), stitching
(``_zhang2025_stitch``), mask and stems (``_zhang2025_stems``), eqs. (14)-(17) and the ground
homography (``_zhang2025_geometry``), the plants held in the strip (``_zhang2025_tracker``); this
module runs them per frame.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

import cv2
import equinox as eqx
import jax.numpy as jnp
import numpy as np

from wdopt._numeric import scalar
from wdopt.models import camera as cm
from wdopt.vision import ops
from wdopt.vision._zhang2025_geometry import camera_coordinates as camera_coordinates
from wdopt.vision._zhang2025_geometry import ground_homography
from wdopt.vision._zhang2025_geometry import image_coordinates as image_coordinates
from wdopt.vision._zhang2025_geometry import nadir_ground_from_pixels as nadir_ground_from_pixels
from wdopt.vision._zhang2025_geometry import plant_distance_m as plant_distance_m
from wdopt.vision._zhang2025_options import Zhang2025Options as Zhang2025Options
from wdopt.vision._zhang2025_stems import MaskSettings, PlantMasker, StemFinder
from wdopt.vision._zhang2025_stitch import (
    FeatureExtractor,
    Features,
    Registrar,
    Registration,
    StitchSettings,
    Strip,
    apply_homography,
)
from wdopt.vision._zhang2025_tracker import PlantTracker
from wdopt.vision._zhang2025_trigger import DistanceTrigger as DistanceTrigger
from wdopt.vision._zhang2025_trigger import TriggerDecision as TriggerDecision
from wdopt.vision.fitted_index import load_for_options
from wdopt.vision.frame import FrameResult, GroundMapper, scaled_camera
from wdopt.vision.separators import learned_classes, learned_segmenter

Fallback = Literal["odometry", "nominal"]


class _LearnedCropMasker:
    """The mask step for ``separator="learned"``: the crop pixels (255) of the class mask.

    ``weeds`` is the number of weed components (8-connected, >= ``min_area_px``) of the last
    window: the learned model's weeds, which never reach the stem finder."""

    def __init__(self, segmenter: Any, min_area_px: int) -> None:
        self.segmenter = segmenter
        self.min_area_px = min_area_px
        self.weeds = 0

    def __call__(self, bgr: np.ndarray) -> tuple[np.ndarray, float]:
        classes = learned_classes(np.ascontiguousarray(bgr), self)
        n, _, stats, _ = cv2.connectedComponentsWithStats(
            (classes == 1).view(np.uint8), connectivity=8
        )
        self.weeds = int((stats[1:n, cv2.CC_STAT_AREA] >= self.min_area_px).sum())
        return (classes == 2).astype(np.uint8) * np.uint8(255), math.nan

    @property
    def learned(self) -> Any:
        return self.segmenter


@dataclass
class _Setup:
    """Everything built per camera / frame size."""

    camera: cm.PinholeCamera  # distortion-free camera the mosaic is in
    mapper: GroundMapper
    ground_from_image: np.ndarray
    extractor: FeatureExtractor
    registrar: Registrar
    strip: Strip
    masker: PlantMasker | _LearnedCropMasker
    classical_masker: PlantMasker
    finder: StemFinder
    centre_px: np.ndarray
    centre_ground: np.ndarray
    footprint_length_m: float
    nominal_step_m: float
    margin_px: int
    gsd_m: float
    undistort: tuple[np.ndarray, np.ndarray] | None
    undistorted: np.ndarray | None
    tracker: PlantTracker


class Zhang2025Pipeline:
    """Stitch distance-triggered frames and locate corn stems (Zhang et al. 2025).

    Built once per rig camera; buffers, the ground mapper and the SIFT detector are made per frame
    size (lazily rebuilt, and the strip restarted, when a frame of another size arrives).

    Args:
        camera: the rig camera (``rigs.load(...).camera``).
        options: :class:`Zhang2025Options`.
    """

    def __init__(self, camera: cm.PinholeCamera, options: Zhang2025Options | None = None) -> None:
        self.rig_camera = camera
        self.options = options or Zhang2025Options()
        self.faults = 0
        self.learned = (
            learned_segmenter(self.options.segmenter_path)
            if self.options.separator == "learned"
            else None
        )
        self._fitted = load_for_options(self.options.index, self.options.fitted_index_path)
        self._setup = self._build(camera)
        self.reset()

    @classmethod
    def from_rig(cls, rig: Any, options: Zhang2025Options | None = None) -> Zhang2025Pipeline:
        """Build the pipeline from a :class:`wdopt.rigs.Rig` (its camera)."""
        if rig.camera is None:
            raise ValueError(f"zhang2025: rig {rig.name!r} needs a [camera] section")
        return cls(rig.camera, options)

    # -- construction -------------------------------------------------------------------------

    def _build(self, cam: cm.PinholeCamera) -> _Setup:
        o = self.options
        w, h = cam.image_width_px, cam.image_height_px
        undistort = None
        dist = [scalar(getattr(cam, k)) for k in ("k1", "k2", "p1", "p2", "k3")]
        if any(dist):
            # A homography relates two views of a plane only without lens distortion: undistort
            # every frame (same K) and put the mosaic in the distortion-free camera.
            k = np.asarray(cm.intrinsic_matrix(cam), float)
            undistort = cv2.initUndistortRectifyMap(k, np.asarray(dist), None, k, (w, h),
                                                    cv2.CV_16SC2)  # fmt: skip
            cam = eqx.tree_at(lambda c: (c.k1, c.k2, c.p1, c.p2, c.k3), cam,
                              (0.0, 0.0, 0.0, 0.0, 0.0))  # fmt: skip
        mapper = GroundMapper(cam, capacity=64)
        g = ground_homography(mapper, w, h)
        centre = np.array([[scalar(cam.cx_px), scalar(cam.cy_px)]])
        centre_ground = mapper(centre)[0]
        gsd = np.asarray(cm.ground_sampling_distance(cam, jnp.asarray(centre)))[0]
        gsd_m = float(np.mean(gsd))
        fp = cm.ground_footprint(cam)
        x0, x1 = cm.footprint_row_interval(fp, scalar(cam.y_m))
        length = float(x1 - x0)
        if not math.isfinite(length) or length <= 0.0:
            raise ValueError("the camera footprint does not cross its own lateral position")
        stitch = StitchSettings(
            sift_scale=o.sift_scale, sift_features=o.sift_features,
            sift_contrast_threshold=o.sift_contrast_threshold, ratio=o.ratio,
            ransac_reproj_px=o.ransac_reproj_px, min_matches=o.min_matches,
            min_inliers=o.min_inliers, max_linear_deviation=o.max_linear_deviation,
            max_perspective_per_m=o.max_perspective_per_m,
            max_odometry_disagreement_m=o.max_odometry_disagreement_m,
            motion_model=o.motion_model,
        )  # fmt: skip
        margin = math.ceil(o.max_plant_length_m / gsd_m)
        rows = max(math.ceil(o.strip_length_m / gsd_m), h + margin)
        strip = Strip(w, h, rows=rows, slack=h, lateral_margin_px=round(o.lateral_margin_m / gsd_m))
        mask = MaskSettings(
            index=o.index, threshold=o.threshold, threshold_value=o.threshold_value,
            index_floor=o.index_floor, morph_radius_px=round(o.morph_radius_m / gsd_m),
            min_area_px=max(round(o.min_area_m2 / gsd_m**2), 1),
            erosion_radius_px=round(o.weed_erosion_radius_m / gsd_m),
            fitted=self._fitted,
        )  # fmt: skip
        classical = PlantMasker(mask)
        masker: PlantMasker | _LearnedCropMasker = classical
        finder = StemFinder(mask)
        if self.learned is not None:  # crops from the class mask: no weed erosion
            masker = _LearnedCropMasker(self.learned, mask.min_area_px)
            finder = StemFinder(dataclasses.replace(mask, erosion_radius_px=0))
        tracker = PlantTracker(
            strip, masker, finder, mapper, centre_px=centre[0], centre_ground=centre_ground,
            margin_px=margin, merge_radius_m=o.merge_radius_m,
            reuse_px=o.reuse_stem_within_m / gsd_m,
        )  # fmt: skip
        return _Setup(
            camera=cam, mapper=mapper, ground_from_image=g,
            extractor=FeatureExtractor(stitch, w, h), registrar=Registrar(stitch, g), strip=strip,
            masker=masker, classical_masker=classical, finder=finder, centre_px=centre[0],
            centre_ground=centre_ground, footprint_length_m=length,
            nominal_step_m=(1.0 - o.overlap) * length, margin_px=margin, gsd_m=gsd_m,
            undistort=undistort,
            undistorted=None if undistort is None else np.empty((h, w, 3), np.uint8),
            tracker=tracker,
        )  # fmt: skip

    def trigger(self, *, metres_per_tick: float | None = None) -> DistanceTrigger:
        """Return a :class:`DistanceTrigger` for this camera's footprint and ``options.overlap``."""
        return DistanceTrigger(self._setup.footprint_length_m, overlap=self.options.overlap,
                               metres_per_tick=metres_per_tick)  # fmt: skip

    def reset(self) -> None:
        """Forget the strip and its plants (start of a new row)."""
        self._setup.strip.reset()
        self._setup.tracker.reset()
        self._prev: Features | None = None
        self._prev_odometry: float | None = None
        self._mosaic_from_newest = np.eye(3)
        self._frame_index = -1

    # -- introspection ------------------------------------------------------------------------

    @property
    def camera(self) -> cm.PinholeCamera:
        """The distortion-free camera of the current frame size (mosaic = its first frame)."""
        return self._setup.camera

    @property
    def mosaic_from_newest(self) -> np.ndarray:
        """The 3x3 homography from the newest frame's pixels to mosaic pixels."""
        return self._mosaic_from_newest.copy()

    def strip_image(self) -> tuple[np.ndarray, tuple[int, int]]:
        """Return a copy of the strip (newest frame top to the back edge) and its mosaic (u, v)
        origin."""
        s = self._setup.strip
        if s.is_empty:
            return np.zeros((0, s.cols, 3), np.uint8), (s.origin_u, 0)
        r0, r1 = s.rows_of(s.newest_top_v, s.back_v)
        return s.canvas[r0:r1].copy(), (s.origin_u, s.origin_v + r0)

    def mosaic_to_field(self, mosaic_px: np.ndarray) -> np.ndarray:
        """Map mosaic pixels (n, 2) to the field frame (the machine frame at the first frame), m."""
        return self._setup.mapper(np.asarray(mosaic_px, float).reshape(-1, 2))

    # -- per frame ----------------------------------------------------------------------------

    def plant_mask(self, frame_bgr: np.ndarray) -> np.ndarray:
        """Return the plant mask (255 = plant) of one frame by this pipeline's mask step (Fig. 6
        e-g), without stitching it. Raises ops.FrameError on a bad frame."""
        frame = ops.check_frame(frame_bgr)
        h, w = frame.shape[:2]
        su = self._setup
        if (w, h) != su.strip.frame_size:
            su = self._build(scaled_camera(self.rig_camera, w, h))
        if self.learned is not None:
            return (learned_classes(frame, self) > 0).astype(np.uint8) * np.uint8(255)
        mask, _ = su.masker(frame)
        return mask.copy()

    def classical_plant_mask(self, frame_bgr: np.ndarray) -> tuple[np.ndarray, MaskSettings]:
        """Return the classical Fig. 6 plant mask of one frame (a copy) and its pixel settings,
        whatever ``options.separator`` says. Raises ops.FrameError on a bad frame."""
        frame = ops.check_frame(frame_bgr)
        h, w = frame.shape[:2]
        su = self._setup
        if (w, h) != su.strip.frame_size:
            su = self._build(scaled_camera(self.rig_camera, w, h))
        mask, _ = su.classical_masker(frame)
        return mask.copy(), su.classical_masker.settings

    def process(self, frame_bgr: object, *, odometry_m: float | None = None) -> FrameResult:
        """Stitch one new frame into the strip and return the stems held in it.

        Args:
            frame_bgr: HxWx3 uint8 BGR frame.
            odometry_m: cumulative odometer reading at capture (m), e.g. the trigger's
                ``distance_m``; used for the sanity check and to dead-reckon failed matches.

        Returns:
            FrameResult with status "ok" (stems held), "no_plants" or "bad_frame" (the frame is
            skipped; the strip is unchanged). ``outputs``: ``plant_spacing_m`` (list, eq. 17,
            between consecutive stems in ``plants`` order), ``stitch_status`` ("first", "ok" or the
            failure), ``stitch_fallback`` (None, "odometry" or "nominal": how a frame was placed
            when matching failed), ``stitch_keypoints``, ``stitch_matches``, ``stitch_inliers``,
            ``stitch_shift_px`` (new frame centre in the previous frame minus the centre, (du,
            dv)), ``stitch_step_m`` (ground step (x, y) from the previous frame), ``travel_m``
            (newest machine origin in the field frame), ``odometry_step_m``, ``frame_index``,
            ``weeds_dropped`` (regions the weed erosion dropped; with ``separator="learned"``
            the learned model's weed components), ``stems_detected`` (whole plants measured in
            this frame's window), ``stems_reused`` (whole plants found unchanged, stem kept),
            ``threshold`` (index value used), ``detect_window_mosaic_px`` (u0, v0, u1, v1),
            ``notes`` (faults in words).
            ``mask`` is the plant mask of that detection window of the strip.
        """
        try:
            frame = ops.check_frame(frame_bgr)
            check = getattr(self.learned, "check_frame", None)
            if check is not None:  # refused before the strip is touched
                try:
                    check(frame)
                except ValueError as exc:
                    raise ops.FrameError(f"learned separator: {exc}") from None
        except ops.FrameError as e:
            self.faults += 1
            out = {"stitch_status": "skipped", "plant_spacing_m": []}
            return FrameResult("bad_frame", message=str(e), outputs=out)
        h, w = frame.shape[:2]
        notes: list[str] = []
        if (w, h) != self._setup.strip.frame_size:
            self._setup = self._build(scaled_camera(self.rig_camera, w, h))
            self.reset()
            notes.append(f"frame size changed to {w}x{h} px: strip restarted")
        su = self._setup
        if su.undistort is not None and su.undistorted is not None:
            frame = cv2.remap(frame, su.undistort[0], su.undistort[1], cv2.INTER_LINEAR,
                              dst=su.undistorted)  # fmt: skip
        self._frame_index += 1
        feats = su.extractor(frame)

        step_m = self._odometry_step(odometry_m, notes)
        reg: Registration | None = None
        fallback: Fallback | None = None
        if self._prev is None:
            status = "first"
            mosaic_from_new = np.eye(3)
            prev_from_new = np.eye(3)
        else:
            reg = su.registrar.register(feats, self._prev, odometry_step_m=step_m)
            status = reg.status
            if reg.prev_from_new is not None:
                prev_from_new = reg.prev_from_new
            else:
                fallback = "nominal" if step_m is None else "odometry"
                travel = su.nominal_step_m if step_m is None else step_m
                prev_from_new = su.registrar.dead_reckoned(travel)
                notes.append(f"stitching failed ({reg.message}): placed by {fallback} "
                             f"travel {travel:.4f} m")  # fmt: skip
            mosaic_from_new = self._mosaic_from_newest @ prev_from_new
            mosaic_from_new = mosaic_from_new / mosaic_from_new[2, 2]
        self._prev = feats
        if odometry_m is not None and math.isfinite(float(odometry_m)):
            d = float(odometry_m)  # a reading that went back is not a new reference
            if self._prev_odometry is None or d >= self._prev_odometry:
                self._prev_odometry = d
        self._mosaic_from_newest = mosaic_from_new
        su.strip.place(frame, mosaic_from_new)

        det = su.tracker.detect(mosaic_from_new, self._frame_index)
        plants, spacing, travel_xy = su.tracker.update(det.found, mosaic_from_new,
                                                       self._frame_index)  # fmt: skip
        shift = apply_homography(prev_from_new, su.centre_px[None])[0] - su.centre_px
        g = su.ground_from_image
        step_xy = apply_homography(g @ prev_from_new, su.centre_px[None])[0] - su.centre_ground
        outputs: dict[str, Any] = {
            "plant_spacing_m": spacing,
            "stitch_status": status,
            "stitch_fallback": fallback,
            "stitch_keypoints": len(feats.points_px),
            "stitch_matches": 0 if reg is None else reg.matches,
            "stitch_inliers": 0 if reg is None else reg.inliers,
            "stitch_shift_px": [float(shift[0]), float(shift[1])],
            "stitch_step_m": [float(step_xy[0]), float(step_xy[1])],
            "travel_m": [float(travel_xy[0]), float(travel_xy[1])],
            "odometry_step_m": step_m,
            "frame_index": self._frame_index,
            "weeds_dropped": (
                su.masker.weeds if isinstance(su.masker, _LearnedCropMasker) else det.weeds
            ),
            "stems_detected": len(det.found),
            "stems_reused": det.reused,
            "threshold": det.threshold,
            "detect_window_mosaic_px": list(det.window),
            "notes": notes,
        }
        return FrameResult("ok" if plants else "no_plants", tuple(plants), outputs,
                           mask=det.mask)  # fmt: skip

    def _odometry_step(self, odometry_m: float | None, notes: list[str]) -> float | None:
        if odometry_m is None:
            return None
        d = float(odometry_m)
        if not math.isfinite(d):
            notes.append(f"odometry reading {d} m is not finite: ignored")
            return None
        if self._prev_odometry is None:
            return None
        step = d - self._prev_odometry
        if step < 0.0:
            notes.append(f"odometry went back {-step:.4g} m: ignored")
            return None
        return step


__all__ = [
    "DistanceTrigger",
    "TriggerDecision",
    "Zhang2025Options",
    "Zhang2025Pipeline",
    "camera_coordinates",
    "image_coordinates",
    "nadir_ground_from_pixels",
    "plant_distance_m",
]
