"""A field trial of a tine rotor rig (Zhang 2025): weed control rate and seedling damage, eq. (30).

The run: the trial's machine (:mod:`wdopt.trial.machine`) drives the row at the trial speed; the
camera, triggered by the controller (it asks for a frame by travelled distance), renders the
field; the rig's Zhang 2025 pipeline finds the stems and the tine controller spins the rotor. Every
tick the trial samples the simulated truth: the clock, the machine's true distance and the
simulated motor's integrated tine phase. The run ends when the axis has passed the last crop by
the rotor's reach.

Scoring (truth only), Zhang eq. (30): between ticks the distance and phase are linear in time
(the motor integrates its spin in the tick), so each plant's pass window (axis within ``WINDOW_M``
of it along the row) is resampled ``SAMPLES`` times and the tine tips placed by
:func:`wdopt.runtime.controllers._tines_law.tip_positions` (the blade model). A weed counts
(R_H) when its centre lies in the tool's band (``|y - row| <= control_width / 2``) between the
first and last crop; it is removed when a tip passes within half the tine's working width of its
centre (``TrialOptions.tine_working_width_m``, default the tine width); P_C = 1 - R_S / R_H.
A seedling is damaged when a tip passes closer than its stem radius plus half the tine width to
its centre; P_D = R_D / R_E. The stem's clearance (that distance less the radius and half
width) is reported too.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from wdopt._numeric import scalar
from wdopt.models import TineRotor
from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.session import open_session
from wdopt.trial.field import TrialField
from wdopt.trial.machine import frame_shape, trial_camera, trial_devices, trial_speed_m_per_s
from wdopt.trial.options import TrialOptions
from wdopt.trial.result import Trace, TrialRun

if TYPE_CHECKING:
    from wdopt.rigs import Rig

WINDOW_M = 0.3  # a plant's pass window: the axis within 0.3 m (> tip radius 0.12 m + loop)
SAMPLES = 600  # resampled tip positions per pass window (0.6 m / 600: 1 mm of travel apart)
BATCH = 64  # plants scored per compiled call (fixed shape: one compilation)
_TIPS: dict[int, Any] = {}


def _never_late() -> float:
    """The run loop's timer: 0, so no tick overruns (the trial judges control, not the VM)."""
    return 0.0


def run_tines_trial(rig: Rig, field: TrialField, opts: TrialOptions, seed: int, *,
                    keep: bool = False, timer: Callable[[], float] = _never_late,
                    session_options: dict[str, Any] | None = None) -> TrialRun:  # fmt: skip
    """Run one trial of a tine rotor rig over ``field`` and score it (module docstring)."""
    wall0 = time.perf_counter()
    tick = float(rig.runtime.tick_s)
    clock = VirtualClock()
    hw = trial_devices(rig, opts, seed, clock)
    cam = trial_camera(rig, field, opts, seed, period_s=tick)
    options = {"frame_scale": opts.frame_scale, **(session_options or {})}
    s = open_session(rig, source=cam, devices=hw, clock=clock, seed=seed, timer=timer,
                     options=options, frame_shape=frame_shape(rig, opts))  # fmt: skip
    samples: list[tuple[float, float, float, float]] = []
    x_end = max(p.x_m for p in field.layout.crops) + WINDOW_M + 0.05

    def sample() -> bool:
        d = hw.odometry.true_distance_m()
        turns = hw.tines.turns_rad()  # type: ignore[union-attr]
        samples.append((clock.now_s(), d, turns, s.runner.distance_m))
        return d >= x_end

    try:
        v = trial_speed_m_per_s(rig, opts)
        s.runner.run(duration_s=3.0 * x_end / v + 5.0, until=sample)
    finally:
        s.close()
    t, d, phase, d_read = (np.array(a) for a in zip(*samples, strict=True))
    # ``until`` runs before each tick: the loop's reading then is the previous tick's.
    d_read = np.append(d_read[1:], math.nan)
    out = _score(rig, field, t, d, phase, opts)
    out["outcome"].update(stem_errors(field, s.controller.passes, t, d, d_read))  # type: ignore[attr-defined]
    crops, weeds = out.pop("_crops"), out.pop("_weeds")
    trace = None
    if keep:
        trace = _trace(rig, field, t, d, phase, s.controller, crops, weeds)
    return TrialRun(
        rig=str(rig.source), kind="tines", seed=int(seed), speed_m_per_s=v,
        outcome=out["outcome"], counts=out["counts"], sim_time_s=float(t[-1] - t[0]),
        distance_m=float(d[-1]), wall_s=time.perf_counter() - wall0,
        frames=s.runner.stats.frames, faults=dict(s.events.faults), trace=trace,
    )  # fmt: skip


def stem_errors(field: TrialField, passes: list[dict[str, Any]], t: np.ndarray, d: np.ndarray,
                d_read: np.ndarray) -> dict[str, float]:  # fmt: skip
    """Mean and sd of the along-row error of the stems the controller passed, metres: where the
    axis truly was relative to the stem (true distance - true stem x) at the tick the controller
    reckoned it abeam (its odometry reading reached its estimate of the stem), so vision, odometry
    slip and the delay of the estimate all count. Estimates matching no true crop within 50 mm
    are left out."""
    crops = np.array([c.x_m for c in field.layout.crops])
    ok = np.isfinite(d_read)
    err = []
    for p in passes:
        k = np.flatnonzero(ok & (d_read >= p["x_m"]))
        if len(k) == 0 or len(crops) == 0:
            continue
        j = int(np.argmin(np.abs(crops - p["x_m"])))
        if abs(crops[j] - p["x_m"]) > 0.05:
            continue
        i = int(k[0])  # first tick at or past the estimate: interpolate back to the crossing
        if i > 0 and d_read[i] > d_read[i - 1]:
            a = (p["x_m"] - d_read[i - 1]) / (d_read[i] - d_read[i - 1])
            d_at = d[i - 1] + a * (d[i] - d[i - 1])
        else:
            d_at = d[i]
        err.append(d_at - crops[j])
    e = np.array(err)
    if len(e) < 2:
        return {"stem_error_mean_m": math.nan, "stem_error_sd_m": math.nan}
    return {"stem_error_mean_m": float(e.mean()), "stem_error_sd_m": float(e.std(ddof=1))}


def _tips_fn(rig: Rig) -> Any:
    import jax
    import jax.numpy as jnp

    from wdopt.runtime.controllers._tines_law import tip_positions

    rotor = rig.blade
    assert isinstance(rotor, TineRotor)
    key = id(rotor)
    if key not in _TIPS:

        def min_distance(phase: Any, axis_rel_x: Any, y: Any) -> Any:
            """(B,) smallest tip distance to a plant at (0, y) over its window samples (B, S)."""
            tips = tip_positions(rotor, phase, axis_rel_x)  # (B, S, N, 2), relative along x
            dist = jnp.hypot(tips[..., 0], tips[..., 1] - y[:, None, None])
            return dist.min(axis=(1, 2))

        _TIPS.clear()
        _TIPS[key] = jax.jit(min_distance)
    return _TIPS[key]


def min_tip_distances_m(rig: Rig, t: np.ndarray, d: np.ndarray, phase: np.ndarray,
                        xy: np.ndarray) -> np.ndarray:  # fmt: skip
    """The smallest distance (n,) from each point ``xy`` (n, 2, world) to a tine tip over the
    run sampled by (t, true distance d, tine phase); NaN for a point the axis never passed."""
    n = len(xy)
    out = np.full(n, math.nan)
    fn = _tips_fn(rig)
    rows = []
    for k, (x, _) in enumerate(xy):
        near = np.flatnonzero(np.abs(d - x) < WINDOW_M)
        if len(near) < 2 or d[-1] < x + WINDOW_M - 0.01:
            continue
        tf = np.linspace(t[near[0]], t[near[-1]], SAMPLES)
        rows.append((k, np.interp(tf, t, phase), np.interp(tf, t, d) - x))
    for b in range(0, len(rows), BATCH):
        chunk = rows[b : b + BATCH]
        ph = np.zeros((BATCH, SAMPLES))
        ax = np.full((BATCH, SAMPLES), 10.0)  # padding: far from everything
        y = np.zeros(BATCH)
        for i, (k, p, a) in enumerate(chunk):
            ph[i], ax[i], y[i] = p, a, xy[k, 1]
        dist = np.asarray(fn(ph, ax, y))
        for i, (k, _, _) in enumerate(chunk):
            out[k] = dist[i]
    return out


def _score(rig: Rig, field: TrialField, t: np.ndarray, d: np.ndarray, phase: np.ndarray,
           opts: TrialOptions) -> dict[str, Any]:  # fmt: skip
    assert isinstance(rig.blade, TineRotor)
    half_w = 0.5 * scalar(rig.blade.tine_width_m)
    work = opts.tine_working_width_m
    half_work = half_w if work is None else 0.5 * float(work)
    layout = field.layout
    crops = np.array([[c.x_m, c.y_m] for c in layout.crops])
    stems = np.array(field.stem_radius_m)
    x0, x1 = field.x_range_m
    weeds = np.array(
        [
            [w.x_m, w.y_m]
            for w in layout.weeds
            if x0 <= w.x_m <= x1 and field.in_band(w.y_m) is not None
        ]
    ).reshape(-1, 2)
    dc = min_tip_distances_m(rig, t, d, phase, crops)
    dw = min_tip_distances_m(rig, t, d, phase, weeds) if len(weeds) else np.zeros(0)
    passed_c, passed_w = np.isfinite(dc), np.isfinite(dw)
    clearance = dc[passed_c] - stems[passed_c] - half_w
    damaged = clearance < 0.0
    removed = dw[passed_w] <= half_work
    n_c, n_w = int(passed_c.sum()), int(passed_w.sum())
    outcome = {
        "weed_control_rate": float(removed.mean()) if n_w else math.nan,
        "seedling_damage_rate": float(damaged.mean()) if n_c else math.nan,
        "stem_clearance_min_m": float(clearance.min()) if n_c else math.nan,
        "stem_clearance_median_m": float(np.median(clearance)) if n_c else math.nan,
    }
    counts = {"crops": n_c, "crops_damaged": int(damaged.sum()), "weeds": n_w,
              "weeds_removed": int(removed.sum())}  # fmt: skip
    crop_hit = np.zeros(len(crops), bool)
    crop_hit[passed_c] = damaged
    weed_rm = np.zeros(len(weeds), bool)
    weed_rm[passed_w] = removed
    return {"outcome": outcome, "counts": counts, "_crops": (crops, crop_hit),
            "_weeds": (weeds, weed_rm)}  # fmt: skip


def _trace(rig: Rig, field: TrialField, t: np.ndarray, d: np.ndarray, phase: np.ndarray,
           controller: Any, crops: Any, weeds: Any) -> Trace:  # fmt: skip
    import jax.numpy as jnp

    from wdopt.runtime.controllers._tines_law import tip_positions

    assert isinstance(rig.blade, TineRotor)
    stride = max(1, len(t) // 4000)
    tips = np.asarray(tip_positions(rig.blade, jnp.asarray(phase[::stride]),
                                    jnp.zeros(len(d[::stride]))))  # fmt: skip
    path = tips + np.stack([d[::stride], np.zeros_like(d[::stride])], -1)[:, None, :]
    # One polyline per tine, NaN rows between them (a plot breaks the line there).
    path = np.concatenate([path.transpose(1, 0, 2), np.full((path.shape[1], 1, 2), np.nan)], 1)
    seen = np.array([[p["x_m"], p["y_m"]] for p in controller.passes]).reshape(-1, 2)
    return Trace(crops=crops[0], weeds=weeds[0], crop_hit=crops[1], weed_removed=weeds[1],
                 detections=seen, tool_path=path.reshape(-1, 2), band_m=field.bands_m)  # fmt: skip
