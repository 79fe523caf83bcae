"""Put a run together from a rig: devices, recording, controller, frame source, run loop, log.

What ``wdopt run`` and the closed-loop tests both use, so a test runs what a user runs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wdopt.runtime.clock import Clock, VirtualClock
from wdopt.runtime.events import Events
from wdopt.runtime.frames import FrameSource
from wdopt.runtime.log import RunLog
from wdopt.runtime.recording import inventory, recorded
from wdopt.runtime.runner import Runner

if TYPE_CHECKING:
    from wdopt.rigs import Rig
    from wdopt.runtime.controller import Controller


@dataclass
class Session:
    """A run ready to go: ``session.runner.run(...)``, then ``session.close()``.

    Attributes:
        rig, clock, events, source: as given or built.
        hardware: the devices themselves (simulated or hardware), to inspect in tests.
        devices: the recorded device set the controller commands.
        controller, runner: the controller and its run loop.
        log: the run log, or None.
    """

    rig: Rig
    clock: Clock
    events: Events
    hardware: Any
    devices: Any
    controller: Controller
    runner: Runner
    source: FrameSource | None
    log: RunLog | None
    _armed: bool = False
    _last_arm_s: float = -math.inf

    def poll_and_rearm(self, *, every_s: float = 0.5) -> Any:
        """Poll the hardware link (the run loop's per-tick poll); re-arm a microcontroller whose
        watchdog put it in its safe state once the link is up again (at most every ``every_s``).

        A stalled host (a slow first frame, a loaded computer) lets the watchdog trip; the
        microcontroller then refuses every command, the controller's tools fault into their safe
        state, and without a new ARM they would stay there for the rest of the run. Re-arming only
        once the link is up again means the host is alive; the tools leave their safe state by
        the controller's own rules (a safe command acknowledged first).
        """
        events = self.hardware.poll()
        bus = self.hardware.bus
        now = time.monotonic()
        if (
            self._armed
            and bus.link_ok()
            and bus.link.device_mode == "SAFE"
            and now - self._last_arm_s >= every_s
        ):
            self.hardware.arm()
            self._last_arm_s = now
            self.events.write("rearm", t_s=self.clock.now_s(), reason="microcontroller in SAFE")
        return events

    def arm(self, *, timeout_s: float = 1.0) -> None:
        """Arm a microcontroller (hardware devices) and wait until it says it runs.

        The microcontroller boots in its safe state and refuses set-points until armed; commands
        sent before its acknowledgement would be reported unacknowledged. Simulated devices
        need nothing. Raises RuntimeError when it does not arm within ``timeout_s`` (wall time).
        """
        arm = getattr(self.hardware, "arm", None)
        if arm is None:
            return
        arm()
        end = time.monotonic() + timeout_s
        bus = self.hardware.bus
        resent = False
        while time.monotonic() < end:
            self.hardware.poll()
            if bus.link_ok() and bus.link.device_mode == "RUN":
                if not resent:
                    # What the controller sent before the link was up (its safe state at start,
                    # during compilation without heartbeats) went unacknowledged: send it again.
                    self.hardware.safe_all()
                    resent = True
                elif not any(bus.fault(ch) or bus.is_pending(ch) for ch in bus.safe_setpoints()):
                    self._armed, self._last_arm_s = True, time.monotonic()
                    return
            time.sleep(0.002)
        raise RuntimeError(
            f"the microcontroller did not arm within {timeout_s:g} s (link "
            f"{bus.link.state}, mode {bus.link.device_mode})"
        )

    def close(self, *, flush_s: float = 0.3) -> None:
        """Close the source, the log and the devices; hardware devices first get up to
        ``flush_s`` (wall time) to have the last commands (the safe state of ``stop``)
        acknowledged; without, the microcontroller's watchdog takes the safe state anyway."""
        bus = getattr(self.hardware, "bus", None)
        if bus is not None:
            end = time.monotonic() + flush_s
            channels = list(bus.safe_setpoints())
            while time.monotonic() < end and any(bus.is_pending(ch) for ch in channels):
                self.hardware.poll()
                time.sleep(0.002)
        close = getattr(self.hardware, "close", None)
        if close is not None:
            close()
        if self.source is not None:
            self.source.close()
        if self.log is not None:
            self.log.close()


class AtTrueDistance:
    """A simulated camera over a simulated machine: it sees the real field, so it is given the
    machine's true distance (the simulated encoder's ``true_distance_m``), not the odometry
    reading the controller gets, which may be faulty by design."""

    def __init__(self, camera: FrameSource, truth: Callable[[], float]) -> None:
        self.camera, self.truth = camera, truth

    def read(self, t_s: float, distance_m: float) -> Any:
        return self.camera.read(t_s, self.truth())

    def close(self) -> None:
        self.camera.close()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.camera, name)


def open_session(
    rig: Rig,
    *,
    source: FrameSource | None,
    devices: Any = None,
    clock: Clock | None = None,
    log_path: str | Path | None = None,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    timer: Callable[[], float] = time.perf_counter,
    source_name: str = "",
    **runner_options: Any,
) -> Session:
    """Build a run of ``rig``'s controller.

    Args:
        rig: the rig.
        source: the frame source (None: run without frames).
        devices: the devices (default: the rig's simulated ones,
            :func:`wdopt.runtime.sim.devices_for`
            on ``clock`` with ``seed``).
        clock: the clock (default: a virtual clock at 0).
        log_path: where to write the run log (None: no log).
        seed: the simulation's seed (logged).
        options: keyword options of the controller (JSON-able: they are logged for replay).
        timer: the run loop's wall-clock timer.
        source_name: how the source was named (logged).
        runner_options: further :class:`~wdopt.runtime.runner.Runner` options.
    """
    from wdopt.runtime.controllers import controller_for

    clock = VirtualClock() if clock is None else clock
    if devices is None:
        from wdopt.runtime.sim import devices_for

        devices = devices_for(rig, clock, seed)
    truth = getattr(devices.odometry, "true_distance_m", None)
    if source is not None and truth is not None:
        from wdopt.runtime.sources import SimCamera

        if isinstance(source, SimCamera):
            source = AtTrueDistance(source, truth)
    log = None if log_path is None else RunLog(log_path)
    events = Events(log)
    options = dict(options or {})
    events.write(
        "start",
        t_s=clock.now_s(),
        rig=str(rig.source),
        inventory=inventory(devices),
        options=options,
        seed=seed,
        source=source_name,
    )
    rec = recorded(devices, events, clock)
    controller = controller_for(rig, rec, events, **options)
    runner = Runner(rig, controller, rec, source, clock, events, timer=timer, **runner_options)
    session = Session(rig, clock, events, devices, rec, controller, runner, source, log)
    if hasattr(devices, "arm"):
        runner.on_start = session.arm
        rec.poll = session.poll_and_rearm
    return session
