"""Scoring a blade trial (:mod:`._blades`): the controller's plans against the simulated truth."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wdopt._numeric import scalar
from wdopt.runtime.controllers._blades_tracks import LATE
from wdopt.trial import _blades_truth as truth
from wdopt.trial.field import TrialField
from wdopt.trial.result import Trace

MATCH_M = 0.03  # a track within this of a true crop along and across the row is that crop's
LOCATION_TOL_M = 0.015  # Li 2015's stated location error (Table 1)
PATH_EVERY = 5  # ticks between the tool path's samples


@dataclass
class Plan:
    """One track the controller acted on as a crop (a ``plan`` record, or a crop found ``late``):
    its id and row, its world position in the controller's frame, the law's predicted axis-to-stem
    offset (NaN when late), and at that tick the odometry reading, the true distance and the
    controller's estimate of the machine's lateral position."""

    ident: int
    row: int
    x_m: float
    y_m: float
    lateral_pred_m: float
    t_s: float
    odometry_m: float
    true_m: float
    machine_y_m: float
    late: bool


@dataclass
class Plans:
    """The controller's plans, taken from its event records as it writes them (:meth:`listen`)."""

    records: list[Plan] = field(default_factory=list)

    @classmethod
    def listen(cls, session: Any, odometry: Any) -> Plans:
        """Record every ``plan`` and ``late`` of ``session``'s blade controller."""
        out = cls()
        events, ctl, write = session.events, session.controller, session.events.write
        seen: set[int] = set()

        def note(ident: int, row: int, x: float, y: float, lat: float, t: float, late: bool):
            seen.add(ident)
            out.records.append(Plan(ident, row, x, y, lat, t, float(session.runner.distance_m),
                                    float(odometry.true_distance_m()),
                                    float(ctl.ground.lateral_m), late))  # fmt: skip

        def listening(kind: str, *, t_s: float, **fields: Any) -> None:
            if kind == "plan":
                note(int(fields["crop"]), int(fields["row"]), float(fields["x_m"]),
                     float(fields["y_m"]), float(fields["lateral_m"]), t_s, False)  # fmt: skip
            elif kind == "fault" and fields.get("fault") == "late":
                tr = ctl.tracks
                for i in np.flatnonzero(tr.mode == LATE):
                    if int(tr.ident[i]) not in seen:
                        note(int(tr.ident[i]), int(tr.row[i]), float(tr.x_m[i]),
                             float(tr.y_m[i]), math.nan, t_s, True)  # fmt: skip
            write(kind, t_s=t_s, **fields)

        events.write = listening
        return out


def error_stats(name: str, err_m: np.ndarray) -> dict[str, float]:
    """Mean, sd, max |.| and the fraction within +-15 mm of ``err_m`` (NaN when empty)."""
    e = np.asarray(err_m, dtype=float)
    e = e[np.isfinite(e)]
    if len(e) == 0:
        return {f"{name}_{k}": math.nan for k in ("mean_m", "sd_m", "max_abs_m", "within_15mm")}
    return {f"{name}_mean_m": float(e.mean()),
            f"{name}_sd_m": float(e.std(ddof=1)) if len(e) > 1 else 0.0,
            f"{name}_max_abs_m": float(np.abs(e).max()),
            f"{name}_within_15mm": float(np.mean(np.abs(e) <= LOCATION_TOL_M + 1e-12))}  # fmt: skip


def _rate(k: int, n: int) -> float:
    return k / n if n > 0 else math.nan


def score(rig: Any, session: Any, hw: Any, fld: TrialField, track: truth.Track, plans: Plans,
          steer: Callable[[float], float], *, keep: bool = False,
          ) -> tuple[dict[str, float], dict[str, int], Trace | None]:  # fmt: skip
    """Outcome, counts and (``keep``) trace of a finished blade trial (:mod:`._blades`)."""
    row_y = tuple(float(y) for y in session.controller.cfg.row_y_m)
    lines = np.asarray(fld.layout.row_y_m, dtype=float)
    reach = scalar(rig.blade.radius_m) + truth.TRANSIT_MARGIN_M
    end = float(track.distance_m[-1])
    crops = np.array([(p.x_m, p.y_m) for p in fld.layout.crops]).reshape(-1, 2)
    stems = np.asarray(fld.stem_radius_m, dtype=float)
    crop_row = np.abs(crops[:, 1:] - lines[None, :]).argmin(axis=1)
    passed = crops[:, 0] + reach <= end
    weeds = np.array([(p.x_m, p.y_m) for p in fld.layout.weeds]).reshape(-1, 2)
    band = np.array([-1 if (b := fld.in_band(float(y))) is None else b for y in weeds[:, 1]],
                    dtype=int)  # fmt: skip
    lo, hi = fld.x_range_m
    in_band = (band >= 0) & (weeds[:, 0] >= lo) & (weeds[:, 0] <= hi) & (weeds[:, 0] + reach <= end)
    wi = np.flatnonzero(in_band)
    p = truth.passes(rig, hw, track, np.concatenate([crops, weeds[wi]]),
                     np.concatenate([crop_row, band[wi]]).astype(int), row_y)  # fmt: skip
    n = len(crops)
    hit = ((p.signed_m[:n] < stems[:, None]) & ~p.lifted[:n]).any(axis=1) & passed
    removed_band = ((p.signed_m[n:] < 0.0) & ~p.lifted[n:]).any(axis=1)
    removed = np.zeros(len(weeds), dtype=bool)
    removed[wi] = removed_band

    # Recognition: each record matched to the nearest true crop of its row (module docstring).
    owner = np.full(n, -1)
    false = duplicates = too_late = 0
    dist_err, lat_err, axis_err, det = [], [], [], []
    per_row: dict[int, list[float]] = {}
    for k, r in enumerate(plans.records):
        xw = r.x_m - r.odometry_m + r.true_m  # the estimate, true world frame
        yw = r.y_m - r.machine_y_m + steer(r.true_m)
        det.append((xw, yw))
        dx, dy = np.abs(crops[:, 0] - xw), np.abs(crops[:, 1] - yw)
        ok = (crop_row == r.row) & (dx <= MATCH_M) & (dy <= MATCH_M)
        if not ok.any():
            false += 1
            continue
        c = int(np.flatnonzero(ok)[np.argmin(np.hypot(dx, dy)[ok])])
        if r.true_m >= crops[c, 0]:
            too_late += 1
            continue
        if owner[c] >= 0:
            duplicates += 1
            continue
        owner[c] = k
        e = (r.x_m - r.odometry_m) - (crops[c, 0] - r.true_m)
        dist_err.append(e)
        per_row.setdefault(r.row, []).append(e)
        lat_err.append((r.y_m - r.machine_y_m) - (crops[c, 1] - steer(r.true_m)))
        axis_err.append(r.lateral_pred_m - (p.axis_y_m[c, p.axis_y_m.shape[1] // 2] - crops[c, 1]))
    crops_n = int(passed.sum())
    recognised = int(((owner >= 0) & passed).sum())
    unrecognised = crops_n - recognised
    correct = max(crops_n - false - unrecognised, 0)
    outcome = {
        "recognition_rate": _rate(recognised, crops_n),
        "correct_recognition_rate": _rate(correct, crops_n),
        "crop_cut_rate": _rate(int(hit.sum()), crops_n),
        "weeds_removed_rate": _rate(int(removed_band.sum()), len(wi)),
        **error_stats("distance_error", np.array(dist_err)),
        **error_stats("lateral_offset_error", np.array(lat_err)),
        **error_stats("axis_offset_error", np.array(axis_err)),
    }
    for j in range(len(row_y)):
        e = per_row.get(j, [])
        outcome[f"distance_error_row{j}_mean_m"] = float(np.mean(e)) if e else math.nan
    counts = {"crops": crops_n, "crops_recognised": recognised, "correct_recognitions": correct,
              "false_crops": false, "unrecognised": unrecognised, "duplicate_plans": duplicates,
              "plans_too_late": too_late, "crops_cut": int(hit.sum()), "weeds": len(wi),
              "weeds_removed": int(removed_band.sum()),
              "late": int(session.controller.counts["late"])}  # fmt: skip
    if not keep:
        return outcome, counts, None
    return outcome, counts, Trace(crops=crops, weeds=weeds, crop_hit=hit, weed_removed=removed,
                                  detections=np.array(det).reshape(-1, 2),
                                  tool_path=_tool_path(rig, hw, track, row_y),
                                  band_m=fld.bands_m)  # fmt: skip


def _tool_path(rig: Any, hw: Any, track: truth.Track, row_y: tuple[float, ...]) -> np.ndarray:
    """The disc axes' ground path, (units x samples, 2), disc after disc."""
    t, d, y = track.t_s[::PATH_EVERY], track.distance_m[::PATH_EVERY], track.lateral_m[::PATH_EVERY]
    h = np.zeros(len(t))
    if hw.hitch is not None:
        h = np.array(truth.replayed(hw.hitch, truth.twin_hitch(hw.hitch), t, truth.hitch_position))
    lat = scalar(rig.blade.axis_lateral_m)
    return np.concatenate([np.stack([d, y + h + r + lat], axis=1) for r in row_y])
