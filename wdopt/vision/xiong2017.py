"""Xiong et al. 2017 (laser weeding robot) sec. 2.3.2: frame -> crop and weed centroids.

Steps (Fig. 5), each on preallocated buffers with OpenCV kernels:

1. Plant mask, Fig. 5(b). ``"hsv"``: the paper's colour training, a pixel is plant if its HSV lies
   within +-tolerance (0.1, MATLAB [0, 1] scale, hue circular) of any trained sample
   (:func:`train_hsv_from_points`: the paper's clicked points; :func:`train_hsv_from_mask`:
   seeded draws from a reference mask). ``"index"``: the shared colour index and threshold
   (``ops.plant_mask``; by default Li's M > 0, i.e. G > R and G > B), which needs no training.
   Default ``"auto"``: HSV when the options carry a trained model, else the index.
2. Median filter (``median_px``) and hole filling (MATLAB imfill), Fig. 5(c).
3. Erode (c) until the weeds vanish, (d); dilate (d) by a bigger disc, (e); (f) = (e) AND (c), the
   crops without small touching parts; (g) = (c) - (f), the weeds; drop objects below
   ``min_area_m2`` (MATLAB bwareaopen), (h). Erosion radius: ``erosion_radius_m``, or automatic
   (None): the smallest radius at which every isolated object of at most ``weed_max_area_m2``
   vanishes (the paper erodes "until all of the weeds disappeared"; see ``Separator``).
4. Solidity and compactness (P^2 / (4 pi A)) of every object, reported in ``Plant.extra``; with
   ``isolated_by="shape"`` a plant that touches nothing is classed by a :class:`ShapeRule` on them
   (the paper's third method, which it notes fails for touching plants) instead of by size.

Departures: chamfer-distance morphology instead of disc kernels (same result within ~2 % of the
radius, ~10x faster at r = 16 px); a perimeter convention that scores a disc ~1 (see
``_xiong2017_shape``); an automatic erosion radius where the paper tuned it by eye.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, cast

import cv2
import jax.numpy as jnp
import numpy as np

from wdopt.models import camera as cm
from wdopt.vision import ops
from wdopt.vision._xiong2017_colour import PAPER_SAMPLES as PAPER_SAMPLES
from wdopt.vision._xiong2017_colour import PAPER_TOLERANCE as PAPER_TOLERANCE
from wdopt.vision._xiong2017_colour import HsvColourModel as HsvColourModel
from wdopt.vision._xiong2017_colour import HsvMasker
from wdopt.vision._xiong2017_colour import train_hsv_from_mask as train_hsv_from_mask
from wdopt.vision._xiong2017_colour import train_hsv_from_points as train_hsv_from_points
from wdopt.vision._xiong2017_options import Xiong2017Options as Xiong2017Options
from wdopt.vision._xiong2017_separate import Objects, Separator, find_objects
from wdopt.vision._xiong2017_shape import ShapeRule as ShapeRule
from wdopt.vision._xiong2017_shape import contour_descriptors
from wdopt.vision._xiong2017_shape import fit_shape_rule as fit_shape_rule
from wdopt.vision._xiong2017_shape import mask_descriptors as mask_descriptors
from wdopt.vision.aim import clear_aim_at
from wdopt.vision.fitted_index import load_for_options
from wdopt.vision.frame import (
    FrameResult,
    GroundMapper,
    Plant,
    PlantClass,
    Status,
    scaled_camera,
)
from wdopt.vision.separators import learned_classes, learned_segmenter, plant_vote

if TYPE_CHECKING:
    from wdopt.rigs import Rig


@dataclass(frozen=True)
class XiongMasks:
    """Masks of one frame (uint8, 255 = set; copies): plant (Fig. 5(c)), crop and weed (final
    classes, objects below the minimum area dropped), and the radii used (px)."""

    plant: np.ndarray
    crop: np.ndarray
    weed: np.ndarray
    erosion_radius_px: float
    dilation_radius_px: float


class _Obj(NamedTuple):
    """One object of a frame: centroid, pixel count, class, descriptors, one of its pixels."""

    u: float
    v: float
    area: float
    cls: PlantClass
    solidity: float
    compactness: float
    x: int
    y: int


def _describe(objs: Objects, cls: PlantClass) -> list[_Obj]:
    out: list[_Obj] = []
    for (u, v), a, contour, (x, y) in zip(
        objs.centroids_px, objs.areas_px, objs.contours, objs.anchors, strict=True
    ):
        s, c = contour_descriptors(contour, a)
        out.append(_Obj(float(u), float(v), float(a), cls, s, c, int(x), int(y)))
    return out


def _sampling_distance_m(cam: cm.PinholeCamera) -> float:
    centre = jnp.array([[np.asarray(cam.cx_px).item(), np.asarray(cam.cy_px).item()]])
    gsd = np.asarray(cm.ground_sampling_distance(cam, centre))
    return float(np.mean(gsd))


class _Size:
    """What the pipeline builds per frame size: camera, mapper, pixel sizes, buffers."""

    def __init__(self, cam: cm.PinholeCamera, o: Xiong2017Options) -> None:
        self.camera = cam
        self.mapper = GroundMapper(cam, capacity=o.mapper_capacity)
        self.metres_per_px = _sampling_distance_m(cam)
        px, px2 = 1.0 / self.metres_per_px, 1.0 / self.metres_per_px**2
        self.radius_px = None if o.erosion_radius_m is None else o.erosion_radius_m * px
        self.fallback_px = o.fallback_erosion_radius_m * px
        self.weed_max_px = o.weed_max_area_m2 * px2
        self.min_area_px = o.min_area_m2 * px2
        h, w = int(cam.image_height_px), int(cam.image_width_px)
        self.separator = Separator(h, w)
        self.raw = np.zeros((h, w), np.uint8)


class Xiong2017Pipeline:
    """Frame -> crops and weeds (Xiong 2017 Fig. 5), built once per rig camera.

    Buffers, the GroundMapper and the pixel sizes are made for the camera's frame size at
    construction; a frame of another size builds them once more for the camera scaled to it
    (``scaled_camera`` warns), kept for later frames of that size.

    Attributes:
        faults: bad frames seen so far (the runtime's fault counter).
    """

    def __init__(self, camera: cm.PinholeCamera, options: Xiong2017Options | None = None) -> None:
        self.options = options if options is not None else Xiong2017Options()
        self._rig_camera = camera
        self._isolated: dict[int, str] = {}  # plant label -> shape class, last frame
        self._sizes: dict[tuple[int, int], _Size] = {}
        self.faults = 0
        self._hsv = (
            HsvMasker(self.options.hsv) if self.options.uses_hsv and self.options.hsv else None
        )
        self.learned = (
            learned_segmenter(self.options.segmenter_path) if self.options.uses_learned else None
        )
        self._fitted = (
            load_for_options(self.options.index, self.options.fitted_index_path)
            if self._hsv is None
            else None
        )
        self._build(camera)

    @classmethod
    def from_rig(cls, rig: Rig, options: Xiong2017Options | None = None) -> Xiong2017Pipeline:
        """Build the pipeline for a rig's camera.

        Raises:
            ValueError: the rig has no camera.
        """
        if rig.camera is None:
            raise ValueError(f"xiong2017: rig {rig.name!r} has no [camera]")
        return cls(rig.camera, options)

    def _build(self, cam: cm.PinholeCamera) -> None:
        shape = (int(cam.image_height_px), int(cam.image_width_px))
        if shape not in self._sizes:
            self._sizes[shape] = _Size(cam, self.options)
        size = self._sizes[shape]
        self.camera, self.mapper, self.metres_per_px = size.camera, size.mapper, size.metres_per_px
        self._shape, self._sep, self._raw = shape, size.separator, size.raw
        self._radius_px, self._fallback_px = size.radius_px, size.fallback_px
        self._weed_max_px, self._min_area_px = size.weed_max_px, size.min_area_px

    def _raw_mask(self, bgr: np.ndarray) -> np.ndarray:
        o = self.options
        if self._hsv is not None:
            return self._hsv(bgr, out=self._raw)
        if self._fitted is not None:
            return self._fitted.apply(bgr, out=self._raw)
        return ops.plant_mask(
            bgr,
            index=cast(ops.Index, o.index),
            threshold=o.threshold,
            value=o.threshold_value,
            out=self._raw,
        )

    def process(self, frame_bgr: object) -> FrameResult:
        """Return the crops and weeds of one BGR uint8 frame; never raises on a bad frame."""
        return self._run(frame_bgr, keep_masks=False)[0]

    def plant_mask(self, frame_bgr: np.ndarray) -> np.ndarray:
        """Return the cleaned plant mask (Fig. 5c: colour mask, median, holes filled), 255 = plant;
        with ``separator="learned"`` the learned class mask's plant (weed or crop) pixels.

        Raises ops.FrameError on a bad frame.
        """
        bgr = ops.check_frame(frame_bgr)
        if self.learned is not None:
            return (learned_classes(bgr, self) > 0).view(np.uint8) * np.uint8(255)
        if bgr.shape[:2] != self._shape:
            h, w = bgr.shape[:2]
            self._build(self._sizes[(h, w)].camera if (h, w) in self._sizes
                        else scaled_camera(self._rig_camera, w, h))  # fmt: skip
        o = self.options
        return self._sep.clean(self._raw_mask(bgr), median_px=o.median_px,
                               fill_holes=o.fill_holes).copy()  # fmt: skip

    def analyse(self, frame_bgr: object) -> tuple[FrameResult, XiongMasks | None]:
        """Return :meth:`process`'s result and copies of the masks (None for a bad frame)."""
        return self._run(frame_bgr, keep_masks=True)

    def analyse_classical(self, frame_bgr: object) -> tuple[FrameResult, XiongMasks | None]:
        """:meth:`analyse` by the classical separation, whatever ``options.separator`` says."""
        return self._run(frame_bgr, keep_masks=True, classical=True)

    def _run(
        self, frame_bgr: object, *, keep_masks: bool, classical: bool = False
    ) -> tuple[FrameResult, XiongMasks | None]:
        try:
            bgr = ops.check_frame(frame_bgr)
        except ops.FrameError as exc:
            self.faults += 1
            return FrameResult("bad_frame", message=str(exc)), None
        if bgr.shape[:2] != self._shape:
            h, w = bgr.shape[:2]
            self._build(
                self._sizes[(h, w)].camera
                if (h, w) in self._sizes
                else scaled_camera(self._rig_camera, w, h)
            )
        if self.learned is not None and not classical:
            try:
                return self._run_learned(bgr, keep_masks=keep_masks)
            except ops.FrameError as exc:  # the model refuses it (the other colour kind)
                self.faults += 1
                return FrameResult("bad_frame", message=str(exc)), None
        o, sep = self.options, self._sep
        plant = sep.clean(self._raw_mask(bgr), median_px=o.median_px, fill_holes=o.fill_holes)
        if not cv2.countNonZero(plant):
            masks = (
                XiongMasks(plant.copy(), plant.copy(), plant.copy(), 0.0, 0.0)
                if keep_masks
                else None
            )
            return FrameResult(
                "no_plants",
                outputs=_counts(0, 0, 0.0, 0.0, self.metres_per_px, auto=self._radius_px is None),
                mask=plant.copy(),
            ), masks

        sep.labels = None
        radius = self._radius_px
        if radius is None:
            found = sep.auto_radius(
                min_area_px=self._min_area_px, weed_max_area_px=self._weed_max_px
            )
            radius = self._fallback_px if found is None else found
        dilation = o.dilation_ratio * radius
        sep.split(radius, dilation, have_dt=self._radius_px is None)
        weeds = find_objects(sep.weed, self._min_area_px)
        crops = find_objects(sep.crop, self._min_area_px)
        objects = _describe(crops, "crop") + _describe(weeds, "weed")
        if o.isolated_by == "shape":
            objects = self._classify_isolated(objects)

        final = self._final_masks(radius, dilation) if keep_masks or o.aim == "clear" else None
        unreachable = 0
        if o.aim == "clear":
            assert final is not None
            objects, unreachable = self._aim_clear(objects, final.weed, final.crop)
        plants = self._plants(objects)
        n_crop = sum(p.cls == "crop" for p in plants)
        outputs = _counts(
            n_crop,
            len(plants) - n_crop,
            radius,
            dilation,
            self.metres_per_px,
            auto=self._radius_px is None,
        )
        if o.aim == "clear":
            outputs["weeds_unreachable"] = unreachable
        status: Status = "ok" if plants else "no_plants"
        result = FrameResult(status, plants, outputs, mask=plant.copy())
        return result, final if keep_masks else None

    def _run_learned(
        self, bgr: np.ndarray, *, keep_masks: bool
    ) -> tuple[FrameResult, XiongMasks | None]:
        """Steps 3-4 replaced by the learned class mask: its crop and weed pixels' objects."""
        assert self.learned is not None
        classes = learned_classes(bgr, self)
        if self.options.plant_vote:
            classes = plant_vote(classes)
        sep = self._sep
        np.copyto(sep.plant, (classes > 0).view(np.uint8) * np.uint8(255))
        crop = (classes == 2).view(np.uint8) * np.uint8(255)
        weed = (classes == 1).view(np.uint8) * np.uint8(255)
        objects = _describe(find_objects(crop, self._min_area_px), "crop")
        objects += _describe(find_objects(weed, self._min_area_px), "weed")
        unreachable = 0
        if self.options.aim == "clear":
            objects, unreachable = self._aim_clear(objects, weed, crop)
        plants = self._plants(objects)
        n_crop = sum(p.cls == "crop" for p in plants)
        outputs = _counts(n_crop, len(plants) - n_crop, 0.0, 0.0, self.metres_per_px, auto=False)
        outputs["separator"] = "learned"
        if self.options.aim == "clear":
            outputs["weeds_unreachable"] = unreachable
        status: Status = "ok" if plants else "no_plants"
        result = FrameResult(status, plants, outputs, mask=sep.plant.copy())
        if not keep_masks:
            return result, None
        m = math.ceil(self._min_area_px)
        return result, XiongMasks(sep.plant.copy(), ops.remove_small(crop, m),
                                  ops.remove_small(weed, m), 0.0, 0.0)  # fmt: skip

    def _aim_clear(
        self, objects: list[_Obj], weed: np.ndarray, crop: np.ndarray
    ) -> tuple[list[_Obj], int]:
        """Move each weed's point to its clear aim (:func:`~wdopt.vision.aim.clear_aim_at`);
        drop weeds with none. Returns (objects, weeds dropped)."""
        weeds = [ob for ob in objects if ob.cls == "weed"]
        if not weeds:
            return objects, 0
        clearance_px = self.options.aim_clearance_m / self.metres_per_px
        pts = clear_aim_at(weed, crop, np.array([[ob.x, ob.y] for ob in weeds]),
                           clearance_px=clearance_px)  # fmt: skip
        kept = [ob._replace(u=float(p[0]), v=float(p[1]))
                for ob, p in zip(weeds, pts, strict=True) if np.isfinite(p[0])]  # fmt: skip
        return [ob for ob in objects if ob.cls != "weed"] + kept, len(weeds) - len(kept)

    def _plants(self, objects: list[_Obj]) -> tuple[Plant, ...]:
        if not objects:
            return ()
        ground = self.mapper(np.array([[ob.u, ob.v] for ob in objects]))
        return tuple(
            Plant(ob.u, ob.v, float(g[0]), float(g[1]), ob.area, ob.cls,
                  {"solidity": ob.solidity, "compactness": ob.compactness})
            for ob, g in zip(objects, ground, strict=True)
        )  # fmt: skip

    def _classify_isolated(self, objects: list[_Obj]) -> list[_Obj]:
        """Replace the pieces of every plant that touches nothing by the whole plant, classed by
        the shape rule; pieces of touching plants (crop and weed parts) keep their classes.

        A plant of (c) touches another when the separation left kept objects of both classes in
        it; otherwise it is one object, whatever the erosion and dilation did to it.
        """
        sep = self._sep
        if sep.labels is None:
            sep.plant_components()
        labels = sep.labels
        assert labels is not None
        parents: dict[int, set[str]] = {}
        for ob in objects:
            parents.setdefault(int(labels[ob.y, ob.x]), set()).add(ob.cls)
        touching = {p for p, classes in parents.items() if len(classes) == 2}
        kept = [ob for ob in objects if int(labels[ob.y, ob.x]) in touching]
        whole = find_objects(sep.plant, self._min_area_px)
        rule = self.options.shape_rule
        self._isolated = {}
        for (u, v), a, contour, (x, y) in zip(
            whole.centroids_px, whole.areas_px, whole.contours, whole.anchors, strict=True
        ):
            parent = int(labels[y, x])
            if parent in touching:
                continue
            s, c = contour_descriptors(contour, a)
            cls: PlantClass = "weed" if bool(rule.is_weed(s, c)) else "crop"
            self._isolated[parent] = cls
            kept.append(_Obj(float(u), float(v), float(a), cls, s, c, int(x), int(y)))
        return kept

    def _final_masks(self, radius: float, dilation: float) -> XiongMasks:
        sep = self._sep
        crop = ops.remove_small(sep.crop, math.ceil(self._min_area_px))
        weed = ops.remove_small(sep.weed, math.ceil(self._min_area_px))
        if self.options.isolated_by == "shape" and sep.labels is not None:
            # Isolated plants: all of their pixels take the shape rule's class.
            cls = np.zeros(int(sep.labels.max()) + 1, np.uint8)
            for parent, name in self._isolated.items():
                cls[parent] = 1 if name == "weed" else 2
            per_pixel = cls[sep.labels]
            isolated = per_pixel > 0
            crop[isolated] = 0
            weed[isolated] = 0
            crop[per_pixel == 2] = 255
            weed[per_pixel == 1] = 255
        return XiongMasks(sep.plant.copy(), crop, weed, radius, dilation)


def _counts(
    n_crop: int, n_weed: int, radius_px: float, dilation_px: float, m_per_px: float, *, auto: bool
) -> dict[str, object]:
    return {
        "n_crops": n_crop,
        "n_weeds": n_weed,
        "erosion_radius_px": round(float(radius_px), 4),
        "erosion_radius_m": float(radius_px) * m_per_px,
        "dilation_radius_px": round(float(dilation_px), 4),
        "erosion_auto": auto,
    }


__all__ = [
    "PAPER_SAMPLES",
    "PAPER_TOLERANCE",
    "HsvColourModel",
    "ShapeRule",
    "Xiong2017Options",
    "Xiong2017Pipeline",
    "XiongMasks",
    "fit_shape_rule",
    "mask_descriptors",
    "train_hsv_from_mask",
    "train_hsv_from_points",
]
