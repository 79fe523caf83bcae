"""The crop stems held in the stitched strip of Zhang et al. 2025, tracked from frame to frame.

Per frame, :meth:`PlantTracker.detect` finds the whole plants in the newest frame's part of the
strip (plus a back margin, so plants cut by the frame's back edge are seen whole) by the mask and
stem steps (:mod:`wdopt.vision._zhang2025_stems`); a region whose centroid is a stored plant's
keeps that plant's stem instead of being thinned again. :meth:`PlantTracker.update` merges the new
stems with the stored ones (field frame, ``merge_radius_m``), drops those behind the strip, and
returns them in the machine frame of the newest frame, nearest the tines first, with the spacing
between consecutive stems (eq. 17).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from wdopt.vision._zhang2025_geometry import plant_distance_m
from wdopt.vision._zhang2025_stems import PlantMasker, StemFinder, StemFinding
from wdopt.vision._zhang2025_stitch import Strip, apply_homography
from wdopt.vision.frame import GroundMapper, Plant

# A stem found in a detection window: the finding, its stem and centroid in mosaic pixels (2,).
Found = tuple[StemFinding, np.ndarray, np.ndarray]


@dataclass
class StoredStem:
    """A stem held in the strip (field frame), refreshed whenever it is detected whole again."""

    field_xy: np.ndarray  # (2,) m
    mosaic_uv: np.ndarray  # (2,) px
    centroid_uv: np.ndarray  # (2,) mosaic px
    area_px: float
    n_junctions: int
    has_junction: bool
    last_frame: int
    times_seen: int = 1


class Detection(NamedTuple):
    """What :meth:`PlantTracker.detect` found in the newest frame's window of the strip."""

    found: list[Found]  # whole plants measured in this window
    weeds: int  # regions dropped as weeds
    reused: int  # whole plants found unchanged, stem kept
    window: tuple[int, ...]  # mosaic px (u0, v0, u1, v1)
    mask: np.ndarray  # plant mask of the window (a copy)
    threshold: float  # index value used (NaN: window too small)


class PlantTracker:
    """Find whole plants in the strip and hold their stems from frame to frame.

    Args:
        strip: the strip the frames are stitched into.
        masker, finder: the mask (Fig. 6) and stem (eqs. 5-13) steps.
        mapper: pixels -> ground metres of the mosaic's (distortion-free) camera.
        centre_px, centre_ground: the image centre (2,) and the ground point under it (2,), m.
        margin_px: how far the detection window reaches behind the newest frame, pixels.
        merge_radius_m: a stem this close to a stored one (field frame) is that plant.
        reuse_px: a region whose centroid lies this close to a stored centroid keeps its stem.
    """

    def __init__(
        self,
        strip: Strip,
        masker: PlantMasker | Callable[[np.ndarray], tuple[np.ndarray, float]],
        finder: StemFinder,
        mapper: GroundMapper,
        *,
        centre_px: np.ndarray,
        centre_ground: np.ndarray,
        margin_px: int,
        merge_radius_m: float,
        reuse_px: float,
    ) -> None:
        self.strip, self.masker, self.finder, self.mapper = strip, masker, finder, mapper
        self.centre_px, self.centre_ground = centre_px, centre_ground
        self.margin_px, self.merge_radius_m, self.reuse_px = margin_px, merge_radius_m, reuse_px
        self.plants: list[StoredStem] = []

    def reset(self) -> None:
        """Forget the stored stems (start of a new row)."""
        self.plants = []

    def detect(self, mosaic_from_new: np.ndarray, frame_index: int) -> Detection:
        """Find whole crop plants in the newest frame's part of the strip (plus a back margin)."""
        strip = self.strip
        u0, v0, u1, v1 = strip.frame_bounds(mosaic_from_new)
        bottom = min(v1 + self.margin_px, strip.written_bottom_v, strip.back_v)
        r0, r1 = strip.rows_of(v0, bottom)
        c0, c1 = strip.cols_of(u0, u1)
        window = (strip.origin_u + c0, strip.origin_v + r0, strip.origin_u + c1,
                  strip.origin_v + r1)  # fmt: skip
        if r1 - r0 < 3 or c1 - c0 < 3:
            return Detection([], 0, 0, window, np.zeros((0, 0), np.uint8), math.nan)
        view = strip.canvas[r0:r1, c0:c1]
        mask, thr = self.masker(view)
        offset = np.array([window[0], window[1]], float)
        known = np.array([p.centroid_uv for p in self.plants]).reshape(-1, 2) - offset
        new_from_mosaic = np.linalg.inv(mosaic_from_new)
        w = strip.frame_size[0]
        wh, ww = r1 - r0, c1 - c0
        reuse_px = self.reuse_px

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
        findings, weeds, _ = self.finder(mask, skip)
        for i in reused:
            self.plants[i].last_frame = frame_index
            self.plants[i].times_seen += 1
        out = []
        for f in findings:
            stem = np.array([f.stem_u, f.stem_v]) + offset
            centroid = np.array([f.centroid_u, f.centroid_v]) + offset
            out.append((f, stem, centroid))
        return Detection(out, weeds, len(reused), window, mask.copy(), thr)

    def update(
        self, found: list[Found], mosaic_from_new: np.ndarray, frame_index: int
    ) -> tuple[list[Plant], list[float], np.ndarray]:
        """Merge new stems into the stored ones and return them in the newest machine frame.

        Returns:
            (plants nearest the tines first, spacing between consecutive plants (eq. 17), m, the
            newest machine origin's travel in the field frame (2,), m).
        """
        new_from_mosaic = np.linalg.inv(mosaic_from_new)
        centre_mosaic = apply_homography(mosaic_from_new, self.centre_px[None])
        n = len(found)
        new_stems = np.array([st for _, st, _ in found]).reshape(-1, 2)
        old_stems = np.array([p.mosaic_uv for p in self.plants]).reshape(-1, 2)
        in_new = apply_homography(new_from_mosaic, np.concatenate([new_stems, old_stems]))
        # One mapper call per frame: mosaic pixels through the first frame's camera (field frame),
        # newest-frame pixels through the same camera model (machine frame now).
        mapped = self.mapper(np.concatenate([centre_mosaic, new_stems, in_new]))
        travel_xy = mapped[0] - self.centre_ground
        field_new, machine = mapped[1 : 1 + n], mapped[1 + n :]
        machine_of = {id(p): machine[n + k] for k, p in enumerate(self.plants)}
        for k, ((f, stem, centroid), fxy) in enumerate(zip(found, field_new, strict=True)):
            entry = StoredStem(fxy, stem, centroid, f.area_px, f.n_junctions, f.has_junction,
                               frame_index)  # fmt: skip
            machine_of[id(entry)] = machine[k]
            near = [(float(np.hypot(*(p.field_xy - fxy))), i) for i, p in enumerate(self.plants)]
            near = [(d, i) for d, i in near if d <= self.merge_radius_m]
            if near:
                i = min(near)[1]
                entry.times_seen = self.plants[i].times_seen + 1
                self.plants[i] = entry
            else:
                self.plants.append(entry)
        back = self.strip.back_v
        self.plants = [p for p in self.plants if p.mosaic_uv[1] <= back]
        if not self.plants:
            return [], [], travel_xy
        xy = np.array([machine_of[id(p)] for p in self.plants])
        order = np.argsort(xy[:, 0], kind="stable")  # nearest the tines first
        self.plants = [self.plants[i] for i in order]
        xy = xy[order]
        stems = np.array([p.mosaic_uv for p in self.plants])
        cents = np.array([p.centroid_uv for p in self.plants])
        k = len(stems)
        px = apply_homography(new_from_mosaic, np.concatenate([stems, cents]))
        plants = []
        for i, p in enumerate(self.plants):
            plants.append(Plant(
                u_px=float(px[i, 0]), v_px=float(px[i, 1]), x_m=float(xy[i, 0]),
                y_m=float(xy[i, 1]), area_px=p.area_px, cls="crop",
                extra={
                    "field_x_m": float(p.field_xy[0]), "field_y_m": float(p.field_xy[1]),
                    "mosaic_u_px": float(p.mosaic_uv[0]), "mosaic_v_px": float(p.mosaic_uv[1]),
                    "centroid_u_px": float(px[k + i, 0]), "centroid_v_px": float(px[k + i, 1]),
                    "stem_from_junction": float(p.has_junction),
                    "n_junctions": float(p.n_junctions),
                    "frames_since_seen": float(frame_index - p.last_frame),
                    "times_seen": float(p.times_seen),
                },
            ))  # fmt: skip
        field_xy = np.array([p.field_xy for p in self.plants])
        spacing = plant_distance_m(field_xy[:-1], field_xy[1:])  # eq. (17), Z equal on the ground
        return plants, [float(d) for d in spacing], travel_xy
