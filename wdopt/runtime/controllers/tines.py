"""The inter-plant tine controller (Zhang et al. 2025): stems from distance-triggered, stitched
frames, and tine spin and phase so that each stem passes between two tines.

Chain, per tick: the rig's Zhang 2025 pipeline's :class:`~wdopt.vision.DistanceTrigger` asks for
a frame every (1 - overlap) of the camera footprint of travel; the pipeline stitches it into its
strip and finds the stems (machine frame at the capture), which become world positions (capture
distance + machine x, :mod:`._tines_track`). The control law (:mod:`._tines_law`) plans the tine
phase over the coming stems; the controller follows the plan by travelled distance and commands
the motor's spin and phase every tick; each stem's clearance under the commands actually sent is
logged when its pass is over. Zhang sets the tine speed from the measured plant spacing (one tine
per plant, 2 pi v / (N s)); the plan does that where the drive's range allows and otherwise
spreads the phase error over the neighbouring stems to keep the smallest clearance largest.
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from typing import TYPE_CHECKING, Any

import equinox as eqx
import numpy as np

from wdopt import _jax_cache
from wdopt.runtime.controller import ControllerBase
from wdopt.runtime.controllers._tines_solver import LawSettings, Profile, TineLaw
from wdopt.runtime.controllers._tines_track import CommandRing, SpeedEstimate, StemTrack
from wdopt.runtime.devices import Ack
from wdopt.runtime.events import Events
from wdopt.runtime.observation import Observation

if TYPE_CHECKING:
    from wdopt.rigs import Rig
    from wdopt.vision.frame import FrameResult

TWO_PI = 2.0 * math.pi
TOOL = "tines"
# A plan needs at least this long to the first stem's pass (the DP's first interval).
MIN_LEAD_S = 0.15
# Replan when the measured speed leaves the planned one by this fraction.
SPEED_REPLAN = 0.01
# Speeds the clearance table covers: the rig's travel range widened by this fraction.
SPEED_RANGE_MARGIN = 0.2


class TineController(ControllerBase):
    """Tine spin and phase for the stems ahead (module docstring); one tool, ``tines``.

    Per tick (odometry trusted): the speed is the trusted distance's slope over the last second;
    the distance trigger asks for the next frame (and every tick after a frame fault, until a good
    one); detections update the stems; a stem whose pass window (the axis within R + reach of it)
    is behind is retired with its clearance from the commands sent (``pass`` event). The tines
    follow the plan by distance: at axis distance d + v L (L the actuation latency) the planned
    phase, and the planned spin scaled by the measured / planned speed. A replan (new or moved
    stems, a speed change over 1 %, a tracking error, re-acquisition) is dispatched in one tick
    and used from the next. Stems whose pass window has begun (within R + reach + 2 cm) keep the
    plan in force: the new one starts at the last such stem's pass.

    Re-acquiring phase (at start and after every safe state): the motor's phase and spin are read,
    extrapolated one tick plus the latency, and a plan starts there: the tines take up the stems'
    phases from wherever the free-running rotor happens to be.

    Faults (every kind puts the tines in their safe state, ``[runtime] tine_safe_spin``, free
    running, within the tick; the drive ramps to it at its acceleration):

    - odometry (stall, jump, backwards, non-finite): no stem can be placed under the axis; safe
      until the odometry is trusted again, then re-acquire. The stems are kept when the recovered
      distance is where dead reckoning from before the fault puts it (from stall_s + 0.1 s before
      it was found, as a stall shows only after stall_s; within ``[runtime] odometry_jump`` plus
      5 % of the distance since), else the odometry's origin moved: all are dropped
      (``stems_dropped``) and the strip restarted. Until a stall is found the tines follow the
      frozen distance as far as the drive's minimum spin lets them (tracking errors).
    - frame (missing, corrupt, late, black, duplicated, the pipeline's bad frame): safe until the
      next good frame, which is asked for every tick; the stems already seen are kept.
    - deadline (the previous tick overran): safe for that tick, then re-acquire.
    - actuator (a command not acknowledged): safe, re-sent every 10 ticks until acknowledged.
    - model (a non-finite plan): safe; a plan is tried every tick until one is finite.
    - speed (the measured speed outside the rig's travel range +-20 %, where the clearance table
      holds): safe until it is back inside.

    When it cannot act in time: a stem first seen, or still ahead at re-acquisition, with its pass
    less than 0.15 s of travel beyond the plan's start is *late* (``late`` event, counted): there
    is no crop-specific safe state for tines (free running passes a stem at a random phase), so
    the tines keep the plan of the stems after it and that stem passes at whatever phase results;
    its pass clearance is still computed and logged. A stem whose spacing to the previous one
    needs a spin outside the drive's range for one tine per plant gets the least-damage plan
    (``least_damage`` event, counted, with the spacing, the spin it would need and the predicted
    clearance). A stem whose pass window was not wholly under phase commands (a safe state came
    between) is counted ``passed_unplanned``, clearance unknown.

    Args:
        rig: the rig: a [blade] of tines with the drive's spin range and acceleration, a [camera]
            and a [vision] pipeline (zhang2025).
        devices: the device set (its ``tines``: a TineMotor).
        events: the run's event sink.
        stems, phase_bins, spin_levels: sizes of the law (:class:`LawSettings`).
        damage_scale_mm: the law's damage scale (sigma of exp(-clearance / sigma)), mm.
        frame_scale: frames are this fraction of the rig camera's size (a scaled camera model;
            give the run loop the same ``frame_shape``).
        track_tolerance_rad: a measured phase this far from the planned one is a tracking error.
        check_every_ticks: how often the motor's phase is read back.
    """

    name = "tines"

    def __init__(
        self,
        rig: Rig,
        devices: Any,
        events: Events,
        *,
        stems: int = 6,
        phase_bins: int = 64,
        spin_levels: int = 6,
        damage_scale_mm: float = 3.0,
        frame_scale: float = 1.0,
        track_tolerance_rad: float = 0.05,
        check_every_ticks: int = 10,
    ) -> None:
        super().__init__((TOOL,), events)
        if getattr(devices, "tines", None) is None:
            raise ValueError(f"{rig.source}: the tine controller needs a tine motor device")
        if rig.camera is None:
            raise ValueError(f"{rig.source}: the tine controller needs a [camera] section")
        if not (math.isfinite(frame_scale) and 0.0 < frame_scale <= 1.0):
            raise ValueError(f"TineController: frame_scale must be in (0, 1], got {frame_scale}")
        for name, n, least in (("stems", stems, 2), ("phase_bins", phase_bins, 8),
                               ("spin_levels", spin_levels, 2),
                               ("check_every_ticks", check_every_ticks, 1)):  # fmt: skip
            if int(n) != n or n < least:
                raise ValueError(f"TineController: {name} must be an integer >= {least}, got {n}")
        self.rig, self.motor = rig, devices.tines
        self.law = TineLaw(rig, LawSettings(stems=stems, phase_bins=phase_bins,
                                            spin_levels=spin_levels,
                                            damage_scale_m=damage_scale_mm * 1e-3))  # fmt: skip
        c = rig.control
        lat = None if c is None else c.actuation_latency_s
        self.latency_s = 0.0 if lat is None else float(lat)
        self.tick_s = float(rig.runtime.tick_s)
        self.frame_scale = float(frame_scale)
        self.track_tol = float(track_tolerance_rad)
        self.check_every = int(check_every_ticks)
        self.jump_m = float(rig.runtime.odometry_jump_m)
        self.stem_track = StemTrack(merge_radius_m=0.06, behind_m=self.law.window_m)
        self.ring = CommandRing(self.law.settings.ring)
        self.speed = SpeedEstimate()
        lo, hi = self.law.speed_min, self.law.speed_max
        self.speed_range = ((1 - SPEED_RANGE_MARGIN) * lo, (1 + SPEED_RANGE_MARGIN) * hi)
        self.freeze_m = self.law.window_m + 0.02
        self.pipeline: Any = None
        self.trigger: Any = None
        self.passes: list[dict[str, Any]] = []
        self.counts = {k: 0 for k in ("plans", "commands", "late", "least_damage",
                                      "passed_unplanned", "tracking", "reacquired",
                                      "stems_dropped", "frames_asked")}  # fmt: skip
        self._plan: Profile | None = None
        self._next: Profile | None = None
        self._pending: tuple[Any, dict[str, Any]] | None = None
        self._planned: dict[int, float] = {}  # stem id -> pass distance under the plans in force
        self._dirty = True
        self._want = False
        self._retry_frames = False
        self._frame_tick = False
        self._lost: tuple[float, float, float] | None = None  # the reference when it went
        self.stall_s = float(rig.runtime.odometry_stall_s)
        keep = math.ceil((self.stall_s + 0.5) / self.tick_s) + 1  # reaches past a stall's onset
        self._recent: deque[tuple[float, float, float]] = deque(maxlen=keep)  # trusted (t, d, v)
        self._ticks = 0
        self._retiring: list[tuple[Any, Any]] = []  # (stem, its clearance being computed)

    # -- the Controller protocol ----------------------------------------------------------------
    def start(self) -> None:
        """Build the clearance table, compile the law and the pipeline, put the tines safe."""
        from wdopt.vision import build_pipeline
        from wdopt.vision.frame import scaled_camera

        _jax_cache.enable()
        self.law.compile()
        rig = self.rig
        cam = rig.camera
        assert cam is not None  # checked at construction
        if self.frame_scale != 1.0:
            w = round(cam.image_width_px * self.frame_scale)
            h = round(cam.image_height_px * self.frame_scale)
            with warnings.catch_warnings():  # intended: frames are this size
                warnings.simplefilter("ignore")
                rig = eqx.tree_at(lambda r: r.camera, rig, scaled_camera(cam, w, h))
        self.pipeline = build_pipeline(rig)
        self.trigger = self.pipeline.trigger()
        self.make_safe(TOOL)

    def wants_frame(self, t_s: float) -> bool:
        want, self._want = self._want or self._retry_frames, False
        if want:
            self.counts["frames_asked"] += 1
        return want

    def detect(self, image: np.ndarray, *, distance_m: float) -> FrameResult:
        """Stitch the frame into the strip and find the stems (the run loop has checked it)."""
        d = float(distance_m)
        return self.pipeline.process(image, odometry_m=d if math.isfinite(d) else None)

    def make_safe(self, tool: str) -> Ack:
        self._plan = self._next = None
        self._pending = None
        self._planned = {}
        return self.motor.safe()

    def stop(self, reason: str) -> None:
        self._log_passes()
        super().stop(reason)

    def summary(self) -> dict[str, Any]:
        clear = [p["clearance_m"] for p in self.passes if p["planned"]]
        out: dict[str, Any] = {"controller": self.name, **self.counts,
                               "stems_seen": self.stem_track.next_id, "passes": len(self.passes),
                               "safe_entries": len(self.safe_entries),
                               "faults": dict(self.events.faults)}  # fmt: skip
        if clear:
            out["clearance_min_m"] = min(clear)
            out["clearance_median_m"] = float(np.median(clear))
        return out

    # -- one tick ---------------------------------------------------------------------------------
    def control(self, obs: Observation, tools: tuple[str, ...]) -> None:
        self._ticks += 1
        self._log_passes()
        t, d = obs.t_s, obs.distance_m
        if obs.odometry_fault or not math.isfinite(d):
            if self._lost is None and self._recent:
                # A stall is found only after stall_s: the readings just before it are suspect.
                old = [r for r in self._recent if r[0] <= t - self.stall_s - 0.1]
                self._lost = old[-1] if old else self._recent[0]
            self._recent.clear()
            self.speed.reset()
            self.ring.gap(math.nan)
            return
        v = self.speed.update(t, d, obs.speed_m_per_s)
        if self._lost is not None:
            self._check_origin(t, d)
        self._recent.append((t, d, v))
        self._frames(obs, d, v)
        for stem in self.stem_track.passed(self.ring.last_d, self.law.window_m):
            self._retire(stem)  # its window lies wholly behind the last command sent
        if not self._speed_ok(v):
            self.ring.gap(d)
            return
        if TOOL not in tools:
            if self.active[TOOL] == {"model"}:
                self._retry_model(t, d, v)
            self.ring.gap(d)
            return
        self._drive(t, d, v)

    def _frames(self, obs: Observation, d: float, v: float) -> None:
        """Trigger the next frame; take the detections delivered this tick."""
        self._want = self.trigger.update(d + v * self.tick_s).capture
        r = obs.detections
        self._frame_tick = r is not None or bool(obs.frame_fault)
        bad = bool(obs.frame_fault) or (r is not None and r.status == "bad_frame")
        if bad:
            self._retry_frames = True
        elif r is not None:
            self._retry_frames = False
            fd = obs.frame_distance_m
            if fd is not None and math.isfinite(fd):
                self._dirty |= self.stem_track.ingest(r, fd, d, obs.t_s)

    def _speed_ok(self, v: float) -> bool:
        lo, hi = self.speed_range
        if lo <= v <= hi:
            self.clear(TOOL, "speed")
            return True
        if "speed" not in self.active[TOOL]:
            self.fault(TOOL, "speed", f"speed {v:.3f} m/s outside the planned range "
                                      f"{lo:.3f}-{hi:.3f} m/s")  # fmt: skip
        return False

    def _check_origin(self, t: float, d: float) -> None:
        """After an odometry fault: keep the stems if the distance is where dead reckoning from
        before the fault puts it (within the jump threshold plus 5 % of the distance since)."""
        assert self._lost is not None
        t0, d0, v0 = self._lost
        self._lost = None
        predicted = d0 + v0 * (t - t0)
        if abs(d - predicted) <= self.jump_m + 0.05 * abs(predicted - d0):
            return
        n = self.stem_track.drop_all()
        self.counts["stems_dropped"] += n
        self.events.write("stems_dropped", t_s=t, stems=n, distance_m_read=d,
                          distance_m_predicted=predicted)  # fmt: skip
        self.pipeline.reset()
        self.trigger.reset()

    # -- planning and commanding ------------------------------------------------------------------
    def _drive(self, t: float, d: float, v: float) -> None:
        d_eff = d + v * self.latency_s
        if self._pending is not None and not self._install(t, d_eff):
            return
        if self._next is not None and d_eff >= self._next.d_start_m:
            self._plan, self._next = self._next, None
        plan = self._plan
        need = plan is None or self._dirty
        if plan is not None and abs(v - plan.speed_m_per_s) > SPEED_REPLAN * plan.speed_m_per_s:
            need = True
        if need and self._pending is None and self._next is None:
            self._dispatch(t, d, v)
        if plan is None:
            self.ring.gap(d_eff)
            return
        phi, w = self._profile_at(d_eff)
        ack = self.motor.command(w * v / plan.speed_m_per_s, phi % TWO_PI)
        self.counts["commands"] += 1
        if not self.check_ack(TOOL, ack, "tine spin and phase"):
            return
        self.ring.add(d_eff, phi, True)
        if self._ticks % self.check_every == 0 and not self._frame_tick:
            # Not in a tick that ran the vision: on a real clock its command goes out that much
            # after the odometry was read, and the motor is then ahead of the stale distance.
            self._check_tracking(t, d)

    def _profile_at(self, d_m: float) -> tuple[float, float]:
        """(phase, spin in plan time) of the plans in force at axis distance d_m."""
        p = self._next if self._next is not None and d_m >= self._next.d_start_m else self._plan
        assert p is not None
        return p.at(d_m)

    def _dispatch(self, t: float, d: float, v: float) -> None:
        """Plan from the state the motor will have when the next tick's command acts."""
        d_c = d + v * (self.tick_s + self.latency_s)
        if self._plan is None:  # re-acquire: from the measured phase and spin
            phase, spin = self.motor.phase_rad(), self.motor.spin_rad_per_s()
            d_s, w = d_c, spin
            phase += spin * (self.tick_s + self.latency_s)
            self.counts["reacquired"] += 1
        else:
            frozen = [x for x in self._planned.values() if x <= d_c + self.freeze_m]
            d_s = max([d_c, *frozen])
            phase, w_plan = self._profile_at(d_s)
            w = w_plan * v / self._plan.speed_m_per_s
        lead = d_s + v * MIN_LEAD_S
        chosen: list[tuple[int, float, float, float]] = []
        last_x = None
        for s in self.stem_track.stems:
            if s.x_m <= lead or (last_x is not None and s.x_m - last_x < v * MIN_LEAD_S):
                if s.id not in self._planned and s.x_m > d_s and not s.late:
                    s.late = True
                    self.counts["late"] += 1
                    self.events.write("late", t_s=t, stem=s.id, x_m=s.x_m,
                                      ahead_m=s.x_m - d)  # fmt: skip
                continue
            if len(chosen) == self.law.settings.stems:
                break
            prev = self.stem_track.previous_x(s)
            chosen.append((s.id, s.x_m, s.y_m, 0.0 if prev is None else s.x_m - prev))
            last_x = s.x_m
        self._pending = self.law.dispatch(d_start_m=d_s, phase_rad=phase, spin_rad_per_s=w,
                                          speed_m_per_s=v, stems=chosen)  # fmt: skip
        self._dirty = False

    def _install(self, t: float, d_eff: float) -> bool:
        """Collect the plan dispatched last tick; False when it is not usable (model fault)."""
        assert self._pending is not None
        plan = self.law.collect(*self._pending)
        self._pending = None
        self.counts["plans"] += 1
        if not plan.finite:
            self.fault(TOOL, "model", "non-finite tine plan")
            return False
        if plan.d_start_m <= d_eff or self._plan is None:
            self._plan, self._next = plan, None
        else:
            self._next = plan
        self._planned = {k: x for k, x in self._planned.items() if x <= plan.d_start_m}
        self._planned.update(zip(plan.stem_ids, plan.pass_d_m, strict=True))
        self.events.write(
            "plan", t_s=t, start_m=plan.d_start_m, speed_m_per_s=plan.speed_m_per_s,
            stems=plan.stem_ids, pass_m=plan.pass_d_m, clearance_m=plan.clearance_m,
            pass_spin_rad_per_s=plan.pass_w,
        )  # fmt: skip
        by_id = {s.id: s for s in self.stem_track.stems}
        for sid, clear, req in zip(plan.stem_ids, plan.clearance_m, plan.required_w,
                                   strict=True):  # fmt: skip
            s = by_id.get(sid)
            if s is None or s.least_damage or not math.isfinite(req):
                continue
            if not self.law.spin_min <= req <= self.law.spin_max:
                s.least_damage = True
                self.counts["least_damage"] += 1
                prev = self.stem_track.previous_x(s)
                self.events.write("least_damage", t_s=t, stem=sid, x_m=s.x_m,
                                  spacing_m=None if prev is None else s.x_m - prev,
                                  required_spin_rad_per_s=req,
                                  predicted_clearance_m=clear)  # fmt: skip
        return True

    def _check_tracking(self, t: float, d: float) -> None:
        measured = self.motor.phase_rad()
        expected, _ = self._profile_at(d)
        err = (measured - expected + math.pi) % TWO_PI - math.pi
        if abs(err) > self.track_tol:
            self.counts["tracking"] += 1
            self.events.write("tracking", t_s=t, error_rad=err)
            self._plan = self._next = None
            self._pending = None
            self._planned = {}

    def _retry_model(self, t: float, d: float, v: float) -> None:
        """While the law gives non-finite plans: one per tick (dispatched, collected the next);
        clear the fault when one is finite (the tines then re-acquire)."""
        if self._pending is not None:
            plan = self.law.collect(*self._pending)
            self._pending = None
            if plan.finite:
                self.clear(TOOL, "model")
                return
        self._plan = None
        self._dispatch(t, d, v)

    def _retire(self, stem: Any) -> None:
        """A stem's pass is over: start computing its clearance under the commands sent."""
        dist, phase, ok = self.ring.chronological()
        turns = TWO_PI * math.floor(phase[-1] / TWO_PI)  # keep the numbers small
        running = self.law.record_clearance(dist - stem.x_m, phase - turns, ok, stem.y_m)
        self._retiring.append((stem, running))

    def _log_passes(self) -> None:
        """Log the passes retired last tick, with their clearance (``pass`` events)."""
        for stem, running in self._retiring:
            self._log_pass(stem, math.nan if running is None else float(running))
        self._retiring = []

    def _log_pass(self, stem: Any, clear: float) -> None:
        planned = math.isfinite(clear)
        if not planned:
            self.counts["passed_unplanned"] += 1
        prev = self.stem_track.previous_x(stem)
        rec = {"stem": stem.id, "x_m": stem.x_m, "y_m": stem.y_m, "planned": planned,
               "clearance_m": clear if planned else None, "late": stem.late,
               "least_damage": stem.least_damage,
               "spacing_m": None if prev is None else stem.x_m - prev}  # fmt: skip
        self.passes.append(rec)
        self._planned.pop(stem.id, None)
        self.events.write("pass", t_s=self.t_s, **rec)
