"""Scoring a laser tray trial against the simulated truth (definitions in :mod:`._laser`).

:class:`BeamProbe` samples, once a tick, where each simulated gimbal's beam meets the ground (its
own angles through its exact model, at the platform's true position) and whether its laser is
on; :func:`score_lasing` judges every on interval the simulated lasers recorded against the true
plants' canopies (the shapes the simulated camera renders), with the platform's true stops for
reachability and the pipeline's sightings for detection.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from wdopt._numeric import scalar
from wdopt.runtime.field import FieldLayout
from wdopt.vision.synthetic import GroundPlant, plant_masks

if TYPE_CHECKING:
    from wdopt.rigs import Rig

STRAY_M = 0.005  # a dwell farther than a weed's radius + this from every weed treats none
DETECT_RADIUS_M = 0.01  # a sighting within max(radius, this) of a weed found it
EPS_S = 1e-9


@dataclass
class BeamProbe:
    """Each call: per gimbal, (t, on, world x, world y) of its beam's ground point now.

    Args:
        hardware: the simulated devices (gimbals, lasers, platform).
        x0_m: world x of the machine at the start (platform position 0).
    """

    hardware: Any
    x0_m: float
    samples: list[list[tuple[float, bool, float, float]]] = field(default_factory=list)

    def __call__(self) -> None:
        hw = self.hardware
        if not self.samples:
            self.samples = [[] for _ in hw.gimbals]
        t = hw.platform.clock.now_s()
        x = self.x0_m + hw.platform.position_m()
        for i, (g, laser) in enumerate(zip(hw.gimbals, hw.lasers, strict=True)):
            ax, ay = g.aim_point_m()
            self.samples[i].append((t, bool(laser.is_on()), x + ax, ay))

    def arrays(self, i: int) -> np.ndarray:
        """(k, 4) samples of gimbal ``i``: t, on, x, y."""
        return np.asarray(self.samples[i] if self.samples else [], float).reshape(-1, 4)

    def path(self) -> np.ndarray:
        """(k, 2) world points of every beam while its laser was on, in time order per gimbal."""
        parts = [a[a[:, 1] > 0.5, 2:] for a in (self.arrays(i) for i in range(len(self.samples)))]
        return np.concatenate(parts) if parts else np.zeros((0, 2))


@dataclass(frozen=True)
class LasingScore:
    """What the lasers did to the true plants (module docstring of :mod:`._laser`)."""

    outcome: dict[str, float]
    counts: dict[str, int]
    crops: np.ndarray
    weeds: np.ndarray
    crop_hit: np.ndarray
    weed_hit: np.ndarray


def inside(plant: GroundPlant, points_m: np.ndarray) -> np.ndarray:
    """(k,) whether each world point lies in the plant's canopy (the rendered shape)."""
    return plant_masks(np.asarray(points_m, float).reshape(1, -1, 2), [plant])[0] > 0


def reachable(rig: Rig, hardware: Any, weeds: tuple[GroundPlant, ...], x0_m: float) -> np.ndarray:
    """(n,) whether each weed's centre lies in some gimbal's coverage area at some stop."""
    stops = [x0_m] + [x0_m + x + v * (t1 - t0) for t0, t1, v, x in hardware.platform.moves]
    out = np.zeros(len(weeds), bool)
    for k, p in enumerate(weeds):
        for s in stops:
            for g in rig.gimbals:
                along = scalar(g.reach_x_min_m) <= p.x_m - s <= scalar(g.reach_x_max_m)
                across = scalar(g.reach_y_min_m) <= p.y_m <= scalar(g.reach_y_max_m)
                out[k] |= bool(along and across)
    return out


def score_lasing(rig: Rig, layout: FieldLayout, hardware: Any, probe: BeamProbe,
                 sightings_m: np.ndarray, x0_m: float) -> LasingScore:  # fmt: skip
    """Judge every laser interval against the true plants (module docstring of :mod:`._laser`).

    Args:
        rig: the rig (its dwell and coverage areas).
        layout: the true plants, world frame.
        hardware: the simulated devices after the run.
        probe: the beam samples of the run.
        sightings_m: (m, 2) the weeds the pipeline reported, world frame by the odometry.
        x0_m: world x of the machine at the start.
    """
    assert rig.laser is not None
    dwell = float(rig.laser.dwell_s)
    weeds, crops = layout.weeds, layout.crops
    wxy = np.array([(p.x_m, p.y_m) for p in weeds], float).reshape(-1, 2)
    crop_hit = np.zeros(len(crops), bool)
    full_in = np.zeros(len(weeds), bool)  # a full dwell inside the canopy
    error = np.full(len(weeds), np.nan)  # first full dwell's mean distance to the centre
    dwells = stray = 0
    now = hardware.platform.clock.now_s()
    for i, laser in enumerate(hardware.lasers):
        a_i = probe.arrays(i)
        for a, b in laser.intervals:
            b = min(b, now)
            dwells += 1
            on = a_i[(a_i[:, 0] >= a - EPS_S) & (a_i[:, 0] <= b + EPS_S)]
            if not len(on):  # shorter than a tick: the beam where it was nearest in time
                on = a_i[[int(np.argmin(np.abs(a_i[:, 0] - a)))]]
            pts = on[:, 2:]
            if crops:
                labels = plant_masks(pts.reshape(1, -1, 2), list(crops))[0]
                crop_hit[np.unique(labels[labels > 0]) - 1] = True
            if not len(weeds):
                stray += 1
                continue
            d = np.hypot(*(wxy - pts.mean(axis=0)).T)
            j = int(np.argmin(d))
            if d[j] > weeds[j].radius_m + STRAY_M:
                stray += 1
                continue
            if b - a >= dwell - EPS_S:
                if np.isnan(error[j]):
                    error[j] = float(np.mean(np.hypot(*(pts - wxy[j]).T)))
                full_in[j] |= bool(inside(weeds[j], pts).all())
    treated = np.isfinite(error)
    reach = reachable(rig, hardware, weeds, x0_m)
    found = np.zeros(len(weeds), bool)
    if len(sightings_m):
        for k, p in enumerate(weeds):
            dk = np.hypot(*(sightings_m - wxy[k]).T)
            found[k] = bool(dk.min() <= max(p.radius_m, DETECT_RADIUS_M))
    miss = ~full_in
    unreach = miss & ~reach
    undetected = miss & reach & ~found
    off = miss & reach & found & treated
    untreated = miss & reach & found & ~treated
    n_w, n_c = len(weeds), len(crops)
    e = error[treated]
    outcome = {
        "hit_rate": float(full_in.sum() / n_w) if n_w else float("nan"),
        "pointing_error_mean_m": float(e.mean()) if len(e) else float("nan"),
        "pointing_error_sd_m": float(e.std(ddof=1)) if len(e) > 1 else float("nan"),
        "pointing_error_max_m": float(e.max()) if len(e) else float("nan"),
        "crop_hit_rate": float(crop_hit.sum() / n_c) if n_c else float("nan"),
    }
    counts = {
        "weeds": n_w, "weeds_hit": int(full_in.sum()), "weeds_treated": int(treated.sum()),
        "weeds_detected": int(found.sum()), "weeds_reachable": int(reach.sum()),
        "crops": n_c, "crops_hit": int(crop_hit.sum()), "dwells": dwells, "stray_dwells": stray,
        "missed_unreachable": int(unreach.sum()), "missed_not_detected": int(undetected.sum()),
        "missed_off_canopy": int(off.sum()), "missed_not_treated": int(untreated.sum()),
    }  # fmt: skip
    cxy = np.array([(p.x_m, p.y_m) for p in crops], float).reshape(-1, 2)
    return LasingScore(outcome, counts, cxy, wxy, crop_hit, full_in)
