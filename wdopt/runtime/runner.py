"""The run loop: one tick every ``[runtime] tick``, on virtual or real time.

Each tick: poll the hardware link (when there is one), read and judge the odometry, take a frame
when the controller wants one, judge it and run the vision pipeline on it, deliver the detections
``[control] processing_latency`` after the capture (the time the robot's computer needs for them),
hand the controller one :class:`~wdopt.runtime.observation.Observation`, and measure the tick's
own work (camera and vision excluded) against the deadline. Everything the controller saw is
logged (``obs`` records) and every call it made to its devices (``call`` records,
:mod:`.recording`), so :mod:`.replay` can run the same controller again on the same inputs.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from wdopt.runtime.clock import Clock, VirtualClock
from wdopt.runtime.events import Events
from wdopt.runtime.frames import FrameSource
from wdopt.runtime.health import FrameMonitor, OdometryMonitor
from wdopt.runtime.observation import Observation

if TYPE_CHECKING:
    from wdopt.rigs import Rig
    from wdopt.runtime.controller import Controller
    from wdopt.vision.frame import FrameResult


@dataclass
class RunStats:
    """What a run did, for the status line and the summary."""

    ticks: int = 0
    frames: int = 0
    detections: int = 0
    overruns: int = 0
    tick_work_s: list[float] = field(default_factory=list)
    vision_s: list[float] = field(default_factory=list)


class Runner:
    """Drive a controller over its devices and frame source.

    Args:
        rig: the rig (its [runtime] and [control] data).
        controller: the controller (:func:`wdopt.runtime.controllers.controller_for`).
        devices: the device set the controller commands (recorded by the caller if wanted).
        source: where frames come from, or None.
        clock: the clock; a :class:`VirtualClock` is advanced by the loop, a real one waited on.
        events: the run's event sink (and log).
        timer: wall-clock timer measuring each tick's work (tests inject one to force overruns).
        processing_latency_s: detections reach the controller this long after capture (default:
            the rig's [control] processing_latency, else 0).
        moving: whether the machine should move all the time (odometry stall check); default: it
            has no stop-and-go platform.
        frame_shape: (height, width) a frame must have (default: the rig camera's image size); a
            frame of another size is corrupt (a torn frame would otherwise misplace every plant).
        keep_timings: keep each tick's work time in ``stats`` (the benchmarks read them).
    """

    def __init__(
        self,
        rig: Rig,
        controller: Controller,
        devices: Any,
        source: FrameSource | None,
        clock: Clock,
        events: Events,
        *,
        timer: Callable[[], float] = time.perf_counter,
        processing_latency_s: float | None = None,
        moving: bool | None = None,
        frame_shape: tuple[int, int] | None = None,
        keep_timings: bool = True,
    ) -> None:
        rt = rig.runtime
        self.rig, self.controller, self.devices, self.source = rig, controller, devices, source
        self.clock, self.events, self.timer = clock, events, timer
        self.tick_s = float(rt.tick_s)
        self.deadline_s = float(rt.tick_deadline_s)
        if processing_latency_s is None:
            c = rig.control
            lat = None if c is None else c.processing_latency_s
            processing_latency_s = 0.0 if lat is None else float(lat)
        self.processing_latency_s = processing_latency_s
        if moving is None:
            moving = rig.platform is None
        self.odometry = OdometryMonitor(
            jump_m=float(rt.odometry_jump_m), stall_s=float(rt.odometry_stall_s), moving=moving
        )
        if frame_shape is None and rig.camera is not None:
            cam = rig.camera
            frame_shape = (int(cam.image_height_px), int(cam.image_width_px))
        self.frames = FrameMonitor(max_age_s=float(rt.frame_max_age_s), shape=frame_shape)
        self.stats = RunStats()
        self.keep_timings = keep_timings
        self._overrun_s = 0.0
        self._due: deque[tuple[float, float, float, FrameResult]] = deque()
        self._history: deque[tuple[float, float]] = deque(maxlen=256)  # (t, trusted distance)
        self.distance_m = math.nan
        self.speed_m_per_s = math.nan
        self.on_start: Callable[[], None] | None = None
        """Called after the controller started, before the first tick (the session arms a
        microcontroller there); the run's time and distance count from its end."""

    def _distance_at(self, t_s: float) -> float:
        """The trusted distance at an earlier time, interpolated from the recent ticks."""
        h = self._history
        if not h:
            return math.nan
        if t_s >= h[-1][0]:
            return h[-1][1]
        for (t0, d0), (t1, d1) in zip(reversed(list(h)[:-1]), reversed(h), strict=False):
            if t0 <= t_s <= t1:
                return d0 if t1 == t0 else d0 + (d1 - d0) * (t_s - t0) / (t1 - t0)
        return math.nan

    def tick(self) -> Observation:
        """Run one tick at the clock's time; return what the controller was given."""
        t = self.clock.now_s()
        start = self.timer()
        poll = getattr(self.devices, "poll", None)
        if poll is not None:
            poll()
        reading = self.devices.odometry.read()
        odo_fault = self.odometry.check(reading)
        if odo_fault:
            self.distance_m = self.speed_m_per_s = math.nan
        else:
            self.distance_m, self.speed_m_per_s = reading.distance_m, reading.speed_m_per_s
            self._history.append((t, self.distance_m))
        self.events.distance_m = self.distance_m
        frame_fault = ""
        vision_s = 0.0
        if self.source is not None and self.controller.wants_frame(t):
            v0 = self.timer()
            frame = self.source.read(t, reading.distance_m)
            vision_s += self.timer() - v0  # the camera's time (a simulated one renders), not ours
            if frame is not None:
                self.stats.frames += 1
                frame_fault = self.frames.check(frame, t)
                if not frame_fault:
                    d_capture = self._distance_at(frame.t_s)
                    v0 = self.timer()
                    result = self.controller.detect(frame.image, distance_m=d_capture)  # type: ignore[arg-type]
                    vision_s += self.timer() - v0
                    self._due.append(
                        (frame.t_s + self.processing_latency_s, frame.t_s, d_capture, result)
                    )
        obs_kw: dict[str, Any] = {}
        if self._due and self._due[0][0] <= t + 1e-12:
            _, t_cap, d_cap, result = self._due.popleft()
            self.stats.detections += 1
            obs_kw = {"detections": result, "frame_t_s": t_cap, "frame_distance_m": d_cap}
        obs = Observation(
            t_s=t,
            odometry=reading,
            odometry_fault=odo_fault,
            distance_m=self.distance_m,
            speed_m_per_s=self.speed_m_per_s,
            frame_fault=frame_fault,
            overrun_s=self._overrun_s,
            **obs_kw,
        )
        self.events.write("obs", t_s=t, **obs.to_json())
        self.controller.step(obs)
        work = self.timer() - start - vision_s
        self._overrun_s = max(work - self.deadline_s, 0.0)
        if self._overrun_s > 0.0:
            self.stats.overruns += 1
        self.stats.ticks += 1
        if self.keep_timings:
            self.stats.tick_work_s.append(work)
            if vision_s:
                self.stats.vision_s.append(vision_s)
        return obs

    def run(
        self,
        *,
        duration_s: float | None = None,
        distance_m: float | None = None,
        until: Callable[[], bool] | None = None,
        on_status: Callable[[Runner], None] | None = None,
        status_every_s: float = 0.5,
    ) -> RunStats:
        """Tick until ``duration_s`` of clock time, ``distance_m`` travelled, or ``until()``.

        On a :class:`VirtualClock` the loop advances the clock by one tick per tick; on a real
        clock it sleeps to the next tick (a late tick starts at once). The controller is started
        (and ``on_start`` called) before the first tick, and its tools made safe after the last
        (also on an exception); ``duration_s`` counts from the first tick.
        """
        virtual = isinstance(self.clock, VirtualClock)
        reason = "end of run"
        self.controller.start()
        try:
            if self.on_start is not None:
                self.on_start()  # e.g. arm the microcontroller, once the laws are compiled
            t0 = self.clock.now_s()
            next_status = time.monotonic()
            while True:
                if duration_s is not None and self.clock.now_s() - t0 >= duration_s - 1e-9:
                    break
                if distance_m is not None and self.distance_m >= distance_m:
                    break
                if until is not None and until():
                    break
                self.tick()
                if on_status is not None and time.monotonic() >= next_status:
                    on_status(self)
                    next_status = time.monotonic() + status_every_s
                target = t0 + self.stats.ticks * self.tick_s
                if virtual:
                    self.clock.run_until(max(target, self.clock.now_s()))  # type: ignore[attr-defined]
                else:
                    time.sleep(max(target - self.clock.now_s(), 0.0))
        except KeyboardInterrupt:
            reason = "interrupted"
            raise
        except Exception as exc:
            reason = f"error: {type(exc).__name__}: {exc}"
            raise
        finally:
            self.controller.stop(reason)
        return self.stats
