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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import cv2
import equinox as eqx
import jax.numpy as jnp
import numpy as np

from wdopt.models import camera as cm
from wdopt.vision import ops
from wdopt.vision._zhang2025_stems import (
    MaskSettings,
    PlantMasker,
    StemFinder,
    StemFinding,
)
from wdopt.vision._zhang2025_stitch import (
    FeatureExtractor,
    Features,
    MotionModel,
    Registrar,
    Registration,
    StitchSettings,
    Strip,
    apply_homography,
)
from wdopt.vision._zhang2025_trigger import DistanceTrigger as DistanceTrigger
from wdopt.vision._zhang2025_trigger import TriggerDecision as TriggerDecision
from wdopt.vision.frame import FrameResult, GroundMapper, Plant, scaled_camera

Fallback = Literal["odometry", "nominal"]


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
        index: colour index (paper: excess green, "exg").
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
    index: ops.Index = "exg"
    threshold: ops.Threshold = "otsu"
    threshold_value: float = 0.0
    index_floor: float = 20.0
    morph_radius_m: float = 0.002
    min_area_m2: float = 2e-4
    weed_erosion_radius_m: float = 0.010
    max_plant_length_m: float = 0.25
    merge_radius_m: float = 0.08
    reuse_stem_within_m: float = 0.001

    def __post_init__(self) -> None:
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


def _f(x: Any) -> float:
    """Return a camera parameter (a float or a 0-d array) as a float."""
    return float(np.asarray(x))


# --- Eqs. (14)-(17): pixels -> camera coordinates with the depth d --------------------------------


def image_coordinates(
    pixels: np.ndarray, *, fx_px: float, fy_px: float, cx_px: float, cy_px: float
) -> np.ndarray:
    """Return normalised image coordinates (n, 2), eq. (15): u = (x - C_x)/f_x, v = (y - C_y)/f_y.

    The intrinsics are those of K, eq. (14).
    """
    p = np.asarray(pixels, float).reshape(-1, 2)
    return np.stack([(p[:, 0] - cx_px) / fx_px, (p[:, 1] - cy_px) / fy_px], axis=-1)


def camera_coordinates(image_xy: np.ndarray, depth_m: float) -> np.ndarray:
    """Return camera-frame points (n, 3), eq. (16): X = u d, Y = v d, Z = d."""
    uv = np.asarray(image_xy, float).reshape(-1, 2)
    return np.concatenate([uv * depth_m, np.full((len(uv), 1), depth_m)], axis=-1)


def plant_distance_m(p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Return the Euclidean distance between points (..., 2 or 3), eq. (17)."""
    return np.sqrt(np.sum((np.asarray(p2, float) - np.asarray(p1, float)) ** 2, axis=-1))


def nadir_ground_from_pixels(cam: cm.PinholeCamera, pixels: np.ndarray) -> np.ndarray:
    """Return machine-frame ground (x, y) (n, 2) of pixels by eqs. (14)-(16), camera looking down.

    With d = the mounting height, eq. (16) gives the camera-frame point on the ground; a camera
    with zero tilt, roll and yaw has camera x = machine -y and camera y = machine -x, so
    x = x_cam - Y and y = y_cam - X. This is :func:`wdopt.models.camera.image_to_ground` for that
    camera without distortion (the test shows it); for a tilted camera the depth differs per pixel
    and eqs. (14)-(16) no longer hold.
    """
    xy = image_coordinates(pixels, fx_px=_f(cam.fx_px), fy_px=_f(cam.fy_px),
                           cx_px=_f(cam.cx_px), cy_px=_f(cam.cy_px))  # fmt: skip
    xyz = camera_coordinates(xy, _f(cam.mount_height_m))
    return np.stack([_f(cam.x_m) - xyz[:, 1], _f(cam.y_m) - xyz[:, 0]], axis=-1)


# --- The pipeline --------------------------------------------------------------------------------


@dataclass
class _Stored:
    """A stem held in the strip (field frame), refreshed whenever it is detected whole again."""

    field_xy: np.ndarray  # (2,) m
    mosaic_uv: np.ndarray  # (2,) px
    centroid_uv: np.ndarray  # (2,) mosaic px
    area_px: float
    n_junctions: int
    has_junction: bool
    last_frame: int
    times_seen: int = 1


@dataclass
class _Setup:
    """Everything built per camera / frame size."""

    camera: cm.PinholeCamera  # distortion-free camera the mosaic is in
    mapper: GroundMapper
    ground_from_image: np.ndarray
    extractor: FeatureExtractor
    registrar: Registrar
    strip: Strip
    masker: PlantMasker
    finder: StemFinder
    centre_px: np.ndarray
    centre_ground: np.ndarray
    footprint_length_m: float
    nominal_step_m: float
    margin_px: int
    gsd_m: float
    undistort: tuple[np.ndarray, np.ndarray] | None
    undistorted: np.ndarray | None


def _ground_homography(mapper: GroundMapper, w: int, h: int) -> np.ndarray:
    """Return the 3x3 ground <- image homography of a distortion-free camera (normalised DLT)."""
    us, vs = np.meshgrid(np.linspace(0, w - 1, 4), np.linspace(0, h - 1, 4))
    px = np.stack([us.ravel(), vs.ravel()], axis=-1)
    g = mapper(px)
    ok = np.all(np.isfinite(g), axis=-1)
    if ok.sum() < 4:
        raise ValueError("camera sees less than 4 ground points: cannot stitch over the ground")
    px, g = px[ok], g[ok]

    def norm(p: np.ndarray) -> np.ndarray:
        c, s = p.mean(axis=0), np.sqrt(2.0) / np.mean(np.linalg.norm(p - p.mean(axis=0), axis=1))
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1]])

    ta, tb = norm(px), norm(g)
    a = apply_homography(ta, px)
    b = apply_homography(tb, g)
    rows = []
    for (x, y), (X, Y) in zip(a, b, strict=True):
        rows.append([x, y, 1, 0, 0, 0, -X * x, -X * y, -X])
        rows.append([0, 0, 0, x, y, 1, -Y * x, -Y * y, -Y])
    hn = np.linalg.svd(np.asarray(rows))[2][-1].reshape(3, 3)
    hmat = np.linalg.inv(tb) @ hn @ ta
    return hmat / hmat[2, 2]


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
        dist = [_f(getattr(cam, k)) for k in ("k1", "k2", "p1", "p2", "k3")]
        if any(dist):
            # A homography relates two views of a plane only without lens distortion: undistort
            # every frame (same K) and put the mosaic in the distortion-free camera.
            k = np.asarray(cm.intrinsic_matrix(cam), float)
            undistort = cv2.initUndistortRectifyMap(k, np.asarray(dist), None, k, (w, h),
                                                    cv2.CV_16SC2)  # fmt: skip
            cam = eqx.tree_at(lambda c: (c.k1, c.k2, c.p1, c.p2, c.k3), cam,
                              (0.0, 0.0, 0.0, 0.0, 0.0))  # fmt: skip
        mapper = GroundMapper(cam, capacity=64)
        g = _ground_homography(mapper, w, h)
        centre = np.array([[_f(cam.cx_px), _f(cam.cy_px)]])
        centre_ground = mapper(centre)[0]
        gsd = np.asarray(cm.ground_sampling_distance(cam, jnp.asarray(centre)))[0]
        gsd_m = float(np.mean(gsd))
        fp = cm.ground_footprint(cam)
        x0, x1 = cm.footprint_row_interval(fp, _f(cam.y_m))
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
        )  # fmt: skip
        return _Setup(
            camera=cam, mapper=mapper, ground_from_image=g,
            extractor=FeatureExtractor(stitch, w, h), registrar=Registrar(stitch, g), strip=strip,
            masker=PlantMasker(mask), finder=StemFinder(mask), centre_px=centre[0],
            centre_ground=centre_ground, footprint_length_m=length,
            nominal_step_m=(1.0 - o.overlap) * length, margin_px=margin, gsd_m=gsd_m,
            undistort=undistort,
            undistorted=None if undistort is None else np.empty((h, w, 3), np.uint8),
        )  # fmt: skip

    def trigger(self, *, metres_per_tick: float | None = None) -> DistanceTrigger:
        """Return a :class:`DistanceTrigger` for this camera's footprint and ``options.overlap``."""
        return DistanceTrigger(self._setup.footprint_length_m, overlap=self.options.overlap,
                               metres_per_tick=metres_per_tick)  # fmt: skip

    def reset(self) -> None:
        """Forget the strip and its plants (start of a new row)."""
        self._setup.strip.reset()
        self._prev: Features | None = None
        self._prev_odometry: float | None = None
        self._mosaic_from_newest = np.eye(3)
        self._plants: list[_Stored] = []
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
        mask, _ = su.masker(frame)
        return mask.copy()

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
            ``weeds_dropped``, ``stems_detected`` (whole plants measured in this frame's window),
            ``stems_reused`` (whole plants found unchanged, stem kept), ``threshold`` (index value
            used), ``detect_window_mosaic_px`` (u0, v0, u1, v1), ``notes`` (faults in words).
            ``mask`` is the plant mask of that detection window of the strip.
        """
        try:
            frame = ops.check_frame(frame_bgr)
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

        findings, weeds, reused, window, mask, thr = self._detect(mosaic_from_new)
        plants, spacing, travel_xy = self._update_plants(findings, mosaic_from_new)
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
            "weeds_dropped": weeds,
            "stems_detected": len(findings),
            "stems_reused": reused,
            "threshold": thr,
            "detect_window_mosaic_px": list(window),
            "notes": notes,
        }
        return FrameResult("ok" if plants else "no_plants", tuple(plants), outputs, mask=mask)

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

    def _detect(
        self, mosaic_from_new: np.ndarray
    ) -> tuple[list[tuple[StemFinding, np.ndarray, np.ndarray]], int, int, tuple[int, ...],
               np.ndarray, float]:  # fmt: skip
        """Find whole crop plants in the newest frame's part of the strip (plus a back margin)."""
        su = self._setup
        strip = su.strip
        u0, v0, u1, v1 = strip.frame_bounds(mosaic_from_new)
        bottom = min(v1 + su.margin_px, strip.written_bottom_v, strip.back_v)
        r0, r1 = strip.rows_of(v0, bottom)
        c0, c1 = strip.cols_of(u0, u1)
        window = (strip.origin_u + c0, strip.origin_v + r0, strip.origin_u + c1,
                  strip.origin_v + r1)  # fmt: skip
        if r1 - r0 < 3 or c1 - c0 < 3:
            return [], 0, 0, window, np.zeros((0, 0), np.uint8), math.nan
        view = strip.canvas[r0:r1, c0:c1]
        mask, thr = su.masker(view)
        offset = np.array([window[0], window[1]], float)
        known = np.array([p.centroid_uv for p in self._plants]).reshape(-1, 2) - offset
        new_from_mosaic = np.linalg.inv(mosaic_from_new)
        w = strip.frame_size[0]
        wh, ww = r1 - r0, c1 - c0

        def skip(
            cu: float, cv: float, bbox: tuple[int, int, int, int], contour: np.ndarray
        ) -> bool:
            x, y, bw, bh = bbox
            if y + bh >= wh or x <= 0 or x + bw >= ww:
                return True  # cut by the window's back or side edge: seen whole in another window
            in_new = apply_homography(new_from_mosaic, contour.reshape(-1, 2) + offset)
            if in_new[:, 1].min() < 1.0 or in_new[:, 0].min() < 1.0 or in_new[:, 0].max() > w - 2:
                return True  # cut by the newest frame's forward or side edge: not seen whole yet
            # A region with a stored plant's centroid is that plant, unchanged (re-warped from a
            # newer frame at most): keep its stem rather than thin it again.
            if not len(known) or reuse_px <= 0.0:
                return False
            d = np.hypot(known[:, 0] - cu, known[:, 1] - cv)
            i = int(np.argmin(d))
            if d[i] > reuse_px:
                return False
            reused.add(i)
            return True

        reused: set[int] = set()
        reuse_px = self.options.reuse_stem_within_m / su.gsd_m
        findings, weeds, _ = su.finder(mask, skip)
        for i in reused:
            self._plants[i].last_frame = self._frame_index
            self._plants[i].times_seen += 1
        out = []
        for f in findings:
            stem = np.array([f.stem_u, f.stem_v]) + offset
            centroid = np.array([f.centroid_u, f.centroid_v]) + offset
            out.append((f, stem, centroid))
        return out, weeds, len(reused), window, mask.copy(), thr

    def _update_plants(
        self,
        findings: list[tuple[StemFinding, np.ndarray, np.ndarray]],
        mosaic_from_new: np.ndarray,
    ) -> tuple[list[Plant], list[float], np.ndarray]:
        su = self._setup
        o = self.options
        new_from_mosaic = np.linalg.inv(mosaic_from_new)
        centre_mosaic = apply_homography(mosaic_from_new, su.centre_px[None])
        n = len(findings)
        new_stems = np.array([st for _, st, _ in findings]).reshape(-1, 2)
        old_stems = np.array([p.mosaic_uv for p in self._plants]).reshape(-1, 2)
        in_new = apply_homography(new_from_mosaic, np.concatenate([new_stems, old_stems]))
        # One mapper call per frame: mosaic pixels through the first frame's camera (field frame),
        # newest-frame pixels through the same camera model (machine frame now).
        mapped = su.mapper(np.concatenate([centre_mosaic, new_stems, in_new]))
        travel_xy = mapped[0] - su.centre_ground
        field_new, machine = mapped[1 : 1 + n], mapped[1 + n :]
        machine_of = {id(p): machine[n + k] for k, p in enumerate(self._plants)}
        for k, ((f, stem, centroid), fxy) in enumerate(zip(findings, field_new, strict=True)):
            entry = _Stored(fxy, stem, centroid, f.area_px, f.n_junctions, f.has_junction,
                            self._frame_index)  # fmt: skip
            machine_of[id(entry)] = machine[k]
            near = [(float(np.hypot(*(p.field_xy - fxy))), i) for i, p in enumerate(self._plants)]
            near = [(d, i) for d, i in near if d <= o.merge_radius_m]
            if near:
                i = min(near)[1]
                entry.times_seen = self._plants[i].times_seen + 1
                self._plants[i] = entry
            else:
                self._plants.append(entry)
        back = su.strip.back_v
        self._plants = [p for p in self._plants if p.mosaic_uv[1] <= back]
        if not self._plants:
            return [], [], travel_xy
        xy = np.array([machine_of[id(p)] for p in self._plants])
        order = np.argsort(xy[:, 0], kind="stable")  # nearest the tines first
        self._plants = [self._plants[i] for i in order]
        xy = xy[order]
        stems = np.array([p.mosaic_uv for p in self._plants])
        cents = np.array([p.centroid_uv for p in self._plants])
        k = len(stems)
        px = apply_homography(new_from_mosaic, np.concatenate([stems, cents]))
        plants = []
        for i, p in enumerate(self._plants):
            plants.append(Plant(
                u_px=float(px[i, 0]), v_px=float(px[i, 1]), x_m=float(xy[i, 0]),
                y_m=float(xy[i, 1]), area_px=p.area_px, cls="crop",
                extra={
                    "field_x_m": float(p.field_xy[0]), "field_y_m": float(p.field_xy[1]),
                    "mosaic_u_px": float(p.mosaic_uv[0]), "mosaic_v_px": float(p.mosaic_uv[1]),
                    "centroid_u_px": float(px[k + i, 0]), "centroid_v_px": float(px[k + i, 1]),
                    "stem_from_junction": float(p.has_junction),
                    "n_junctions": float(p.n_junctions),
                    "frames_since_seen": float(self._frame_index - p.last_frame),
                    "times_seen": float(p.times_seen),
                },
            ))  # fmt: skip
        field_xy = np.array([p.field_xy for p in self._plants])
        spacing = plant_distance_m(field_xy[:-1], field_xy[1:])  # eq. (17), Z equal on the ground
        return plants, [float(d) for d in spacing], travel_xy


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
