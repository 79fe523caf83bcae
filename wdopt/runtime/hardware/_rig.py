"""The hardware devices of a rig over one serial link, chosen from its data as the simulated ones
are (:func:`wdopt.runtime.sim.devices_for`), and the safe set-points its microcontroller holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from wdopt._numeric import scalar
from wdopt.models import CutoutDisc, TineRotor
from wdopt.runtime.clock import Clock, MonotonicClock
from wdopt.runtime.hardware._bus import SerialBus
from wdopt.runtime.hardware._gimbal_laser import HardwareGimbal, HardwareLaser
from wdopt.runtime.hardware._motion import HardwareOdometry, HardwarePlatform
from wdopt.runtime.hardware._motors import (
    PHASE_FREE,
    HardwareDiscs,
    HardwareHitch,
    HardwareTineMotor,
)
from wdopt.runtime.interlock import Verdict, laser_may_fire
from wdopt.runtime.serial import LinkEvent, SerialLink
from wdopt.runtime.sim import SimDiscs, SimGimbal, SimHitch, SimTineMotor, quantise_angles

if TYPE_CHECKING:
    from collections.abc import Callable

    from wdopt.rigs import Rig

# SimGimbal's angle range (its constructor's default; the rig files give none).
_GIMBAL_ANGLE_MAX_RAD = math.pi / 2


@dataclass
class HardwareDevices:
    """The hardware devices of one rig, with the fields and methods of
    :class:`~wdopt.runtime.sim.SimDevices`, and the bus they share."""

    bus: SerialBus
    odometry: HardwareOdometry
    tines: HardwareTineMotor | None = None
    discs: HardwareDiscs | None = None
    hitch: HardwareHitch | None = None
    gimbals: tuple[HardwareGimbal, ...] = ()
    lasers: tuple[HardwareLaser, ...] = ()
    platform: HardwarePlatform | None = None

    def actuators(
        self,
    ) -> list[
        HardwareTineMotor
        | HardwareDiscs
        | HardwareHitch
        | HardwareGimbal
        | HardwareLaser
        | HardwarePlatform
    ]:
        """Return every actuator present, in the order of ``SimDevices.actuators``."""
        one = [self.tines, self.discs, self.hitch]
        return [
            *(a for a in one if a is not None),
            *self.gimbals,
            *self.lasers,
            *([self.platform] if self.platform is not None else []),
        ]

    def safe_all(self) -> bool:
        """Send every actuator to its safe state; True when every Ack says acknowledged."""
        return all([a.safe().acknowledged for a in self.actuators()])

    def poll(self) -> list[LinkEvent]:
        """Pump the link and route its events (once per control tick); return the events."""
        return self.bus.poll()

    def link_ok(self) -> bool:
        """Return whether the link is ``up``."""
        return self.bus.link_ok()

    def arm(self) -> int:
        """Ask the microcontroller to leave its safe state; the ARM's seq."""
        return self.bus.arm()

    def close(self) -> None:
        """Close the serial link."""
        self.bus.link.close()


def _tine_safe_spin(rig: Rig, blade: TineRotor) -> float:
    """The tine motor's safe spin as ``SimTineMotor.from_rig`` takes it: [runtime]
    tine_safe_spin, else the drive's slowest spin, else the nominal spin."""
    if rig.runtime.tine_safe_spin_rad_per_s is not None:
        return float(rig.runtime.tine_safe_spin_rad_per_s)
    lo = None if blade.drive is None else blade.drive.spin_min_rad_per_s
    return scalar(blade.spin_rad_per_s) if lo is None else scalar(lo)


def safe_setpoints(rig: Rig) -> dict[str, float]:
    """Return the safe value of every channel the rig's devices use, from the rig's data.

    What the microcontroller holds at boot and puts back when its watchdog fires (the emulated
    one is made with it): lasers 0 (off); ``tine_spin`` the [runtime] tine_safe_spin (else the
    drive's slowest spin) and ``tine_phase`` free; discs lifted (``disc{i}_lift`` 1, phase the
    crop-safe one) when [runtime] disc_safe is ``lift``, else lowered (0) at the crop-safe phase
    (``disc_safe_phase``, else 0); ``hitch`` the safe position; gimbals the parking angles on the
    servo lattice; ``platform_step`` 0 (stopped).
    """
    rt, blade = rig.runtime, rig.blade
    out: dict[str, float] = {}
    if isinstance(blade, TineRotor):
        out["tine_spin"] = _tine_safe_spin(rig, blade)
        out["tine_phase"] = PHASE_FREE
    elif isinstance(blade, CutoutDisc):
        phase = 0.0 if rt.disc_safe_phase_rad is None else float(rt.disc_safe_phase_rad)
        for i in range(blade.units):
            out[f"disc{i}_phase"] = phase % (2.0 * math.pi)
            out[f"disc{i}_lift"] = 1.0 if rt.disc_safe == "lift" else 0.0
    if rig.hitch is not None:
        out["hitch"] = float(rig.hitch.safe_position_m)
    for i, g in enumerate(rig.gimbals):
        (a, t), _ = quantise_angles(
            (rt.gimbal_safe_alpha_rad, rt.gimbal_safe_theta_rad),
            step_rad=scalar(g.step_rad),
            angle_max_rad=_GIMBAL_ANGLE_MAX_RAD,
        )
        out[f"gimbal{i}_alpha"], out[f"gimbal{i}_theta"] = a, t
    if rig.laser is not None:
        for i in range(len(rig.gimbals)):
            out[f"laser{i}"] = 0.0
    if rig.platform is not None:
        out[HardwarePlatform.CHANNEL] = 0.0
    return out


def _laser_interlock(
    bus: SerialBus, gimbal: HardwareGimbal, platform: HardwarePlatform | None
) -> Callable[[], Verdict]:
    """The rig's own interlock for a gimbal's laser: link up, platform stopped, gimbal settled,
    aim inside the coverage area. A controller replaces it with one that also checks the aim is
    a planned target."""

    def check() -> Verdict:
        return laser_may_fire(
            gimbal_settled=gimbal.is_settled(),
            target_in_reach=gimbal.aim_in_reach(),
            platform_stopped=True if platform is None else platform.is_stopped(),
            link_ok=bus.link_ok(),
        )

    return check


def hardware_devices_for(
    rig: Rig, port_or_link: str | SerialLink, clock: Clock | None = None
) -> HardwareDevices:
    """Return the hardware devices the rig's data calls for, over one serial link.

    The devices are those of :func:`wdopt.runtime.sim.devices_for`, each with its simulated twin
    on the rig's data as the open-loop estimate of what it reads back.

    Args:
        rig: the rig.
        port_or_link: a serial device path or pyserial URL (a link is opened on it with the
            protocol's defaults), or an open :class:`~wdopt.runtime.serial.SerialLink`.
        clock: the clock (default: the link's; a new link gets a monotonic clock).
    """
    if isinstance(port_or_link, str):
        link = SerialLink(port_or_link, clock=MonotonicClock() if clock is None else clock)
        clock = None
    else:
        link = port_or_link
    bus = SerialBus(link, clock)
    c, rt, blade = bus.clock, rig.runtime, rig.blade
    tines = discs = hitch = None
    if isinstance(blade, TineRotor):
        accel = None if blade.drive is None else blade.drive.accel_rad_per_s2
        if accel is None:
            raise ValueError(
                f"{rig.source}: [blade] spin_accel is required to estimate the tine motor"
            )
        est = SimTineMotor.from_rig(
            rig, c, accel_rad_per_s2=scalar(accel), safe_spin_rad_per_s=_tine_safe_spin(rig, blade)
        )
        tines = HardwareTineMotor(bus, est)
    elif isinstance(blade, CutoutDisc):
        discs = HardwareDiscs(bus, SimDiscs.from_rig(rig, c))
    if rig.hitch is not None:
        h = rig.hitch
        est_h = SimHitch(
            c,
            speed_max_m_per_s=float(h.speed_m_per_s),
            travel_min_m=float(h.travel_m[0]),
            travel_max_m=float(h.travel_m[1]),
            safe_position_m=float(h.safe_position_m),
            latency_s=_latency(rig),
        )
        hitch = HardwareHitch(bus, est_h)
    gimbals = tuple(
        HardwareGimbal(
            bus,
            SimGimbal.from_rig(
                rig,
                c,
                i,
                settle_s=rt.gimbal_settle_s,
                safe_angles_rad=(rt.gimbal_safe_alpha_rad, rt.gimbal_safe_theta_rad),
            ),
            i,
        )
        for i in range(len(rig.gimbals))
    )
    platform = HardwarePlatform.from_rig(bus, rig) if rig.platform is not None else None
    lasers: tuple[HardwareLaser, ...] = ()
    if rig.laser is not None:
        lasers = tuple(
            HardwareLaser(bus, i, interlock=_laser_interlock(bus, g, platform))
            for i, g in enumerate(gimbals)
        )
    return HardwareDevices(
        bus, HardwareOdometry(bus), tines, discs, hitch, gimbals, lasers, platform
    )


def _latency(rig: Rig) -> float:
    c = rig.control
    return 0.0 if c is None or c.actuation_latency_s is None else float(c.actuation_latency_s)
