"""Laser gimbals on a stop-and-go platform (Xiong 2017): stop, look, plan, treat, step.

The static weeding strategy of Xiong et al. 2017 (sec. 2.2, Fig. 13) on the shared models:

1. **Stop.** The platform reports it stopped; the controller then wants one frame
   (:meth:`LaserController.wants_frame` is true only then) captured after the stop.
2. **Weeds.** The rig's vision pipeline (``[vision] pipeline``, Xiong 2017's erode-and-dilate
   separation) gives plants in the machine frame; those of class ``weed`` are placed in the world
   frame with the odometry at capture (:mod:`._laser_book`). Weeds already treated (within
   ``match_radius_m`` of a treated one) are dropped; untreated weeds behind the coverage area are
   reported as missed (no later stop reaches them).
3. **Plan.** One compiled call of the control law (:mod:`._laser_law`): reachability per gimbal,
   the planner's split (nearest gimbal that reaches a weed) and order (``segmentation`` by
   default), servo angles snapped to the servo step, and the check that those angles aim inside
   the coverage area within ``pointing_tolerance_m`` of the weed.
4. **Treat.** The gimbals work in parallel, each through its own queue (:mod:`._laser_treat`):
   command the angles, wait until the gimbal reports them settled, laser on, off after
   ``[laser] dwell`` on the observation clock, next weed (the paper's Fig. 8: the next target is
   released when the previous exposure ends).
5. **Step.** When every gimbal is done and every laser is off, the platform steps by
   ``step_m`` (default ``[platform] step``) and the cycle repeats; when a frame shows no
   untreated weed at or ahead of the coverage area (``finish_when_clear``) the run is finished
   (the paper: "until no weeds were detected").

**Interlock.** The laser of a gimbal is switched on only when
:func:`wdopt.runtime.interlock.laser_may_fire` passes on this tick's readings: the gimbal reports
it settled on the angles of its current planned target, that target's aim is inside the coverage
area, the platform reports it is stopped (and the trusted odometry speed is zero), and neither the
gimbal nor the platform has an actuator fault (the link). The same check is installed as the
laser's own interlock where the device takes one (``SimLaser.interlock``), and it refuses outside
the controller's tick, so a stray ``on()`` is refused by the device too. While a laser is on, the
check is repeated every tick; when it fails the laser is switched off.

**Faults** (:mod:`wdopt.runtime.controller`): every input fault (odometry, frame, deadline) puts
every tool in its safe state in the tick it is observed: lasers off, gimbals parked at
``[runtime] gimbal_safe_*``, platform stopped (a step is cut short). An actuator that does not
acknowledge faults its own tool; a platform that does not also switches the lasers off (its
state is unknown). A laser that does not acknowledge its off keeps its gimbal where it is (a
parking move would sweep a beam that may be on across the ground) and the platform does not step
until that laser acknowledges. The odometry is also checked against the platform's own position
(``odometry_tolerance_m``): a stall while the platform moves, or a reading left off after a jump,
is an odometry fault until the two agree again.

**A dwell cut short** by a fault or a failed check is not counted as a hit; the weed is treated
again with a full dwell once the fault clears (at most ``max_interrupts`` times, then it is
abandoned and reported). Why a full dwell and not the rest of one: the dose the dwell is sized
for (Mathiassen et al. 2006: 90 W, 810 nm, 0.64 s) is one continuous exposure that heats the
meristem; a pause lets it cool, so two partial exposures are not one lethal dose. A full
re-treatment costs one dwell per fault and at worst doubles the energy on a weed, never on a crop.

**When it cannot act in time** (there is no deadline per weed on a stopped platform): a gimbal
that has not settled on its target ``settle_timeout_s`` after the command, or whose laser stays
refused that long, abandons that weed (counted, logged; the laser stays off); a weed the
quantised angles cannot aim at within the tolerance inside the coverage area is reported
unreachable; a frame with more weeds in the window than ``capacity`` is planned in batches at the
same stop. A step longer than the coverage area along travel leaves strips no stop reaches; the
controller says so at start (``coverage_gap_m``) and reports the weeds it sees pass untreated.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

from wdopt._numeric import scalar
from wdopt.runtime.controller import ControllerBase
from wdopt.runtime.controllers import _laser_treat
from wdopt.runtime.controllers._laser_book import METHODS, GimbalWork, Target, WeedBook
from wdopt.runtime.devices import Ack
from wdopt.runtime.interlock import Verdict, laser_may_fire
from wdopt.runtime.observation import Observation

if TYPE_CHECKING:
    from wdopt.rigs import Rig
    from wdopt.runtime.controllers._laser_law import PlanLaw
    from wdopt.runtime.events import Events
    from wdopt.vision.frame import FrameResult

# Below this trusted odometry speed the platform counts as standing, m/s.
STOPPED_SPEED_M_PER_S = 0.002
# A step whose odometry advance is off the commanded length by more than this fraction (or the
# odometry tolerance) is reported.
STEP_SLACK = 0.05


def _positive(name: str, value: Any, unit: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"laser controller: {name} must be finite and > 0 {unit}, got {value}")
    return v


class LaserController(ControllerBase):
    """The laser gimbal controller (module docstring).

    Args:
        rig: a rig with [[gimbal]]s, a [laser] and a [platform].
        devices: ``gimbals`` and ``lasers`` (one per rig gimbal) and ``platform``.
        events: the run's event sink.
        step_m: the platform step, metres (default: ``[platform] step``).
        method: ordering method of the planner: ``segmentation`` (the paper's), ``follow-x`` or
            ``random``.
        objective: what the ordering minimises, ``angle`` (the paper's route angle) or ``time``.
        capacity: most weeds planned in one compiled call (more are planned in batches).
        pointing_tolerance_m: largest distance between a weed and the aim of its quantised
            angles, metres.
        match_radius_m: two sightings closer than this are one weed, metres.
        odometry_tolerance_m: largest disagreement of odometry and platform position, metres.
        settle_timeout_s: a gimbal not settled on its target (or a laser refused) this long
            after the command, with the platform stopped and healthy, abandons the weed, s.
        max_interrupts: interrupted dwells of one weed before it is abandoned.
        finish_when_clear: finish when a frame shows no untreated weed at or ahead of the
            coverage area (else run until stopped from outside).
        frame_scale: frames are this fraction of the rig camera's size (the pipeline then works
            on a scaled camera model; simulated trials render at half size).

    Attributes:
        book: weeds treated, missed, unreachable and abandoned (world frame).
        hits: one dict per treated weed: world and machine position, gimbal, laser on and off
            times.
        finished: the run is done (``finish_when_clear``); ``finished_t_s`` when.
        platform_ok: this tick, the platform reports it is stopped, the odometry agrees and
            neither has a fault (the interlock's ``platform_stopped``).
        half_step_rad: per gimbal, half its servo step: how close the reported angles must be to
            the planned ones to count as settled on the target.
    """

    name = "laser"

    def __init__(
        self,
        rig: Rig,
        devices: Any,
        events: Events,
        *,
        step_m: float | None = None,
        method: str = "segmentation",
        objective: str = "angle",
        capacity: int = 32,
        pointing_tolerance_m: float = 0.002,
        match_radius_m: float = 0.01,
        odometry_tolerance_m: float = 0.005,
        settle_timeout_s: float = 1.0,
        max_interrupts: int = 2,
        finish_when_clear: bool = True,
        frame_scale: float = 1.0,
    ) -> None:
        if not rig.gimbals or rig.laser is None or rig.platform is None:
            raise ValueError(f"{rig.source}: the laser controller needs [[gimbal]] sections, a "
                             "[laser] and a [platform]")  # fmt: skip
        n = len(rig.gimbals)
        if len(devices.gimbals) != n or len(devices.lasers) != n or devices.platform is None:
            raise ValueError(
                f"laser controller: the rig has {n} gimbal(s) with lasers and a platform; the "
                f"devices have {len(devices.gimbals)} gimbal(s), {len(devices.lasers)} laser(s) "
                f"and {'a' if devices.platform is not None else 'no'} platform"
            )
        if method not in METHODS:
            raise ValueError(f"laser controller: method must be one of {list(METHODS)}, got "
                             f"{method!r}")  # fmt: skip
        if objective not in ("angle", "time"):
            raise ValueError(f"laser controller: objective must be 'angle' or 'time', got "
                             f"{objective!r}")  # fmt: skip
        if int(capacity) != capacity or capacity < 1:
            raise ValueError(f"laser controller: capacity must be an integer >= 1, got {capacity}")
        if int(max_interrupts) != max_interrupts or max_interrupts < 0:
            raise ValueError(f"laser controller: max_interrupts must be an integer >= 0, got "
                             f"{max_interrupts}")  # fmt: skip
        names = [g.name or str(i) for i, g in enumerate(rig.gimbals)]
        tools = (*(f"gimbal:{nm}" for nm in names), "platform")
        super().__init__(tools, events)
        self.rig, self.devices = rig, devices
        self.dwell_s = _positive("[laser] dwell", rig.laser.dwell_s, "s")
        self.step_m = _positive("step_m", rig.platform.step_m if step_m is None else step_m, "m")
        self.method, self.objective, self.capacity = method, objective, int(capacity)
        self.pointing_tolerance_m = _positive("pointing_tolerance_m", pointing_tolerance_m, "m")
        self.odometry_tolerance_m = _positive("odometry_tolerance_m", odometry_tolerance_m, "m")
        self.settle_timeout_s = _positive("settle_timeout_s", settle_timeout_s, "s")
        self.max_interrupts = int(max_interrupts)
        self.finish_when_clear = bool(finish_when_clear)
        self.frame_scale = float(frame_scale)
        if not (math.isfinite(self.frame_scale) and 0.0 < self.frame_scale <= 1.0):
            raise ValueError(f"laser controller: frame_scale must be in (0, 1], got {frame_scale}")
        self.book = WeedBook(_positive("match_radius_m", match_radius_m, "m"))
        self._x_lo = min(scalar(g.reach_x_min_m) for g in rig.gimbals)
        self._x_hi = max(scalar(g.reach_x_max_m) for g in rig.gimbals)
        self._y_lo = min(scalar(g.reach_y_min_m) for g in rig.gimbals)
        self._y_hi = max(scalar(g.reach_y_max_m) for g in rig.gimbals)
        self.coverage_gap_m = max(self.step_m - (self._x_hi - self._x_lo), 0.0)
        self.half_step_rad = [0.5 * scalar(g.step_rad) for g in rig.gimbals]
        p = rig.platform
        step_time = p.step_time_s or (p.step_m / p.speed_max_m_per_s if p.speed_max_m_per_s
                                      else 1.0)  # fmt: skip
        self._step_timeout_s = 2.0 * float(step_time) * self.step_m / float(p.step_m) + 1.0
        self.work = [GimbalWork(tools[i], i) for i in range(n)]
        self._by_tool = {w.tool: w for w in self.work}
        self._law: PlanLaw | None = None
        self._pipeline: Any = None
        # The run's state (module docstring): "step" (waiting for the platform to stop),
        # "capture" (wanting a frame), "treat", "finished".
        self.phase = "step"
        self._seen_moving = True  # the platform at start counts as arrived
        self._t_step_s = 0.0
        self._d_step_start = math.nan
        self._step_cut = False
        self._stop_t_s = -math.inf
        self._d_capture = math.nan
        self._pending: tuple[np.ndarray, np.ndarray] | None = None
        self._ahead = 0
        self._stopped = False
        self.platform_ok = False
        self._in_tick = False
        self._offset_m: float | None = None  # odometry minus platform position
        self._odometry_ok = False
        self.finished = False
        self.finished_t_s = math.nan
        self.hits: list[dict[str, Any]] = []
        self.partial_doses_s: list[float] = []
        self.counts = {"stops": 0, "moves": 0, "frames": 0, "interrupted": 0, "refused": 0,
                       "step_timeouts": 0, "step_mismatches": 0, "plans": 0,
                       "replans": 0}  # fmt: skip

    # --- start-up -------------------------------------------------------------------------
    def start(self) -> None:
        """Compile the law for every bucket, build the vision pipeline, install the interlock
        on the lasers that take one, and put every tool in its safe state."""
        from wdopt import _jax_cache
        from wdopt.plan.planner import Settings
        from wdopt.runtime.controllers._laser_law import PlanLaw
        from wdopt.vision import build_pipeline

        _jax_cache.enable()
        if self._law is None:
            self._law = PlanLaw(
                tuple(self.rig.gimbals), dwell_s=self.dwell_s,
                tolerance_m=self.pointing_tolerance_m, capacity=self.capacity,
                method=self.method, settings=Settings(objective=self.objective),  # type: ignore[arg-type]
            )  # fmt: skip
        if self._pipeline is None and self.rig.camera is not None:
            self._pipeline = build_pipeline(self._frame_rig())
        for i, laser in enumerate(self.devices.lasers):
            if hasattr(laser, "interlock"):
                laser.interlock = partial(self.verdict, i)
        if self.coverage_gap_m > 0.0:
            self.events.write("coverage_gap", t_s=self.t_s, step_m=self.step_m,
                              gap_m=self.coverage_gap_m)  # fmt: skip
        for tool in self.tools:
            if not self.make_safe(tool).acknowledged:
                self.fault(tool, "actuator", "safe state at start not acknowledged")

    def _frame_rig(self) -> Rig:
        """The rig with the camera model of the frames (scaled by ``frame_scale``)."""
        cam = self.rig.camera
        if self.frame_scale == 1.0 or cam is None:
            return self.rig
        import equinox as eqx

        from wdopt.vision.frame import scaled_camera

        w = round(cam.image_width_px * self.frame_scale)
        h = round(cam.image_height_px * self.frame_scale)
        with warnings.catch_warnings():  # intended: frames are this size
            warnings.simplefilter("ignore")
            return eqx.tree_at(lambda r: r.camera, self.rig, scaled_camera(cam, w, h))

    def detect(self, image: np.ndarray, *, distance_m: float) -> FrameResult:
        """Run the rig's vision pipeline on one frame (the run loop has checked it, its size
        against the rig camera's included: a torn frame would misplace every weed)."""
        if self._pipeline is None:
            raise RuntimeError(f"{self.rig.source}: no vision pipeline (no [camera], or not "
                               "started)")  # fmt: skip
        return self._pipeline.process(image)

    def wants_frame(self, t_s: float) -> bool:
        """True only while stopped and waiting for this stop's frame, with the odometry trusted
        at the last tick (a frame is placed in the world by it)."""
        return self.phase == "capture" and self._odometry_ok

    # --- the interlock ----------------------------------------------------------------------
    def verdict(self, i: int) -> Verdict:
        """Whether gimbal ``i``'s laser may fire now (module docstring); refuses outside a tick."""
        w = self.work[i]
        t = w.current
        live = self._in_tick
        return laser_may_fire(
            gimbal_settled=live and w.settled_on_target,
            target_in_reach=live and t is not None and t.aim_ok and w.phase in ("move", "fire"),
            platform_stopped=live and self.platform_ok,
            link_ok=live and not self.is_safe(w.tool) and not self.is_safe("platform"),
        )

    # --- safe states ------------------------------------------------------------------------
    def make_safe(self, tool: str) -> Ack:
        """Platform: stop. Gimbal: laser off, then park (held where it is if the laser's off is
        not acknowledged)."""
        if tool == "platform":
            self._step_cut = self._step_cut or self.phase == "step"
            return self.devices.platform.safe()
        w = self._by_tool[tool]
        if w.phase == "fire":
            _laser_treat.interrupt(self, w, "fault")
        else:
            w.requeue()
        ack = self.devices.lasers[w.index].safe()
        if not ack.acknowledged:
            self.events.write("beam_held", t_s=self.t_s, tool=tool)
            return ack
        return self.devices.gimbals[w.index].safe()

    def _fault_all(self, kind: str, detail: str) -> None:
        for tool in self.tools:
            self.fault(tool, kind, detail)

    # --- the tick ---------------------------------------------------------------------------
    def step(self, obs: Observation) -> None:
        """Read the platform, check the odometry against it, then the base tick."""
        platform = self.devices.platform
        self._stopped = bool(platform.is_stopped())
        super().step(self._check_odometry(obs, float(platform.position_m())))

    def _check_odometry(self, obs: Observation, position_m: float) -> Observation:
        """The observation, with an odometry fault when it disagrees with the platform.

        The odometry minus the platform's position is fixed at the first trusted reading; a
        reading off it by more than ``odometry_tolerance_m`` is a fault until they agree again.
        An odometry that comes back with a new origin therefore holds the machine in its safe
        state (re-anchoring it to a platform position that may itself be wrong is not done).
        """
        d = obs.distance_m
        if obs.odometry_fault or not math.isfinite(d):
            self._odometry_ok = False
            return obs
        why = ""
        if not math.isfinite(position_m):
            why = "platform position non-finite"
        elif self._offset_m is None:
            self._offset_m = d - position_m
        else:
            err = d - position_m - self._offset_m
            if abs(err) > self.odometry_tolerance_m:
                why = f"odometry disagrees with the platform by {err * 1e3:+.1f} mm"
        self._odometry_ok = not why
        if why:
            return dataclasses.replace(obs, odometry_fault=why, distance_m=math.nan,
                                       speed_m_per_s=math.nan)  # fmt: skip
        return obs

    def control(self, obs: Observation, tools: tuple[str, ...]) -> None:
        """The tick's work (module docstring) for the tools not in their safe state."""
        if self.phase == "finished":
            return
        ok = set(tools)
        v = obs.speed_m_per_s
        self.platform_ok = (self._stopped and "platform" in ok and math.isfinite(v)
                             and abs(v) <= STOPPED_SPEED_M_PER_S)  # fmt: skip
        self._in_tick = True
        try:
            if self.phase == "step":
                self._follow_step(obs)
            if self.phase == "capture":
                self._capture(obs)
            if self.phase == "treat":
                self._treat(obs, ok)
        finally:
            self._in_tick = False

    def _follow_step(self, obs: Observation) -> None:
        if not self._stopped:
            self._seen_moving = True
            return
        if not self._seen_moving and obs.t_s - self._t_step_s < self._step_timeout_s:
            return  # the step command has not shown yet
        if not self._seen_moving:
            self.counts["step_timeouts"] += 1
            self.events.write("step_timeout", t_s=obs.t_s)
        advance = obs.distance_m - self._d_step_start
        if (self._seen_moving and not self._step_cut and math.isfinite(advance)
                and abs(advance - self.step_m) > max(self.odometry_tolerance_m,
                                                     STEP_SLACK * self.step_m)):  # fmt: skip
            # The odometry says the platform moved another distance than it was told to: the
            # weeds' world positions (what a treated weed is recognised by) are that far off.
            self.counts["step_mismatches"] += 1
            self.events.write("step_mismatch", t_s=obs.t_s, step_m=self.step_m,
                              odometry_m=advance)  # fmt: skip
        self._step_cut = False
        self.phase, self._stop_t_s = "capture", obs.t_s

    def _capture(self, obs: Observation) -> None:
        det = obs.detections
        if det is None or det.status == "bad_frame" or obs.frame_t_s is None:
            return
        if obs.frame_t_s < self._stop_t_s - _laser_treat.EPS_S:
            return  # captured before this stop
        d, now = obs.frame_distance_m, obs.distance_m
        if d is None or not (math.isfinite(d) and math.isfinite(now)):
            return
        if abs(now - d) > self.odometry_tolerance_m or not self._stopped:
            return  # moved since the capture: wait for another frame
        self.counts["frames"] += 1
        weeds = [(p.x_m, p.y_m) for p in det.plants
                 if p.cls == "weed" and math.isfinite(p.x_m) and math.isfinite(p.y_m)]  # fmt: skip
        machine = np.asarray(weeds, float).reshape(-1, 2)
        world = machine + np.array([d, 0.0])
        done = self.book.is_treated(world)
        x = machine[:, 0]
        y = machine[:, 1]
        across = (y >= self._y_lo) & (y <= self._y_hi)  # inside some gimbal's lateral reach
        behind, ahead = x < self._x_lo, x > self._x_hi
        for k in np.flatnonzero(behind & ~done):
            pos = (float(world[k, 0]), float(world[k, 1]))
            which = "missed" if across[k] else "unreachable"
            if self.book.note(getattr(self.book, which), pos):
                self.events.write(which, t_s=obs.t_s, world_m=list(pos))
        self._ahead = int(np.sum(ahead & across & ~done))
        keep = np.flatnonzero(~behind & ~ahead & ~done)
        self._pending = (machine[keep], world[keep])
        self._d_capture = d
        self.counts["stops"] += 1
        self.events.write("stop_frame", t_s=obs.t_s, weeds=len(machine), to_treat=len(keep),
                          ahead=self._ahead, treated_before=int(np.sum(done)))  # fmt: skip
        self._plan_next(obs.t_s)

    def _plan_next(self, t_s: float) -> None:
        """Plan the next batch of pending weeds; phase ``treat``, or back to ``capture`` on a
        non-finite plan (a model fault of those gimbals; a new frame is planned)."""
        assert self._pending is not None and self._law is not None
        machine, world = self._pending
        batch, rest = slice(0, self.capacity), slice(self.capacity, None)
        self._pending = (machine[rest], world[rest])
        m, w = machine[batch], world[batch]
        self.phase = "treat"
        if not len(m):
            return
        if len(machine) > self.capacity:
            self.counts["replans"] += 1
        plan = self._law(m)
        self.counts["plans"] += 1
        bad = [i for i in range(len(self.work)) if not plan.finite[i]]
        if bad:
            for i in bad:
                self.fault(self.work[i].tool, "model", "the control law gave non-finite angles")
            self._pending, self.phase = None, "capture"
            for wk in self.work:
                wk.clear()
            return
        for wk in self.work:
            self.clear(wk.tool, "model")
        for k in np.flatnonzero(plan.owner < 0):
            pos = (float(w[k, 0]), float(w[k, 1]))
            if self.book.note(self.book.unreachable, pos):
                self.events.write("unreachable", t_s=t_s, world_m=list(pos))
        for i, wk in enumerate(self.work):
            for j, k in enumerate(plan.orders[i]):
                a, p = plan.angles_rad[i][j], plan.aim_m[i][j]
                t = Target((float(m[k, 0]), float(m[k, 1])), (float(w[k, 0]), float(w[k, 1])),
                           (float(a[0]), float(a[1])), (float(p[0]), float(p[1])),
                           bool(plan.aim_ok[i][j]))  # fmt: skip
                if not t.aim_ok:
                    if self.book.note(self.book.unreachable, t.world_m):
                        self.events.write("unreachable", t_s=t_s, world_m=list(t.world_m),
                                          tool=wk.tool)  # fmt: skip
                    continue
                wk.queue.append(t)

    def _treat(self, obs: Observation, ok: set[str]) -> None:
        for w in self.work:
            if w.tool in ok:
                self._gimbal_tick(w, obs.t_s)
        d = obs.distance_m
        off = math.isfinite(d) and abs(d - self._d_capture) > self.odometry_tolerance_m
        moved = not self._stopped or off
        if moved and "platform" in ok and math.isfinite(d):
            # The platform moved with the plan unfinished (after a fault cut a step short, or
            # on its own): drop the plan and look again where it stops.
            for w in self.work:
                if w.busy:
                    self.events.write("plan_dropped", t_s=obs.t_s, tool=w.tool,
                                      left=len(w.queue) + (w.current is not None))  # fmt: skip
                w.clear()
            self._pending, self.phase, self._seen_moving = None, "step", True
            return
        if any(w.busy for w in self.work):
            return
        if self._pending is not None and len(self._pending[0]):
            self._plan_next(obs.t_s)
            return
        if len(ok) < len(self.tools):
            return  # a tool is in its safe state: wait for it before moving on
        if self.finish_when_clear and self._ahead == 0:
            self.phase, self.finished, self.finished_t_s = "finished", True, obs.t_s
            self.events.write("finished", t_s=obs.t_s, treated=len(self.book.treated))
            return
        ack = self.devices.platform.step(self.step_m)
        if ack.refused:
            self.events.write("step_refused", t_s=obs.t_s, reason=ack.refused)
            return
        if not ack.acknowledged:
            self._fault_all("actuator", "platform step not acknowledged")
            return
        self.counts["moves"] += 1
        self.phase, self._t_step_s, self._seen_moving = "step", obs.t_s, False
        self._d_step_start, self._step_cut = obs.distance_m, False

    def _gimbal_tick(self, w: GimbalWork, t_s: float) -> None:
        _laser_treat.gimbal_tick(self, w, t_s)

    # --- reporting ------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """Counts of the run (JSON-ready: None where a time does not exist yet)."""
        b = self.book
        on_s = [h["t_off_s"] - h["t_on_s"] for h in self.hits]
        return {
            "controller": self.name,
            "step_m": self.step_m,
            "coverage_gap_m": self.coverage_gap_m,
            **self.counts,
            "treated": len(b.treated),
            "missed": len(b.missed),
            "unreachable": len(b.unreachable),
            "abandoned": len(b.abandoned),
            "partial_dose_s": float(sum(self.partial_doses_s)),
            "dwell_s_min": min(on_s) if on_s else None,
            "finished": self.finished,
            "finished_t_s": self.finished_t_s if self.finished else None,
            "faults": dict(self.events.faults),
            "safe_entries": len(self.safe_entries),
        }
