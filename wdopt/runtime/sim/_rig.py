"""The simulated devices of a rig, chosen from its data (blade kind, gimbals, laser, platform).

Never from its name (STYLE.md section 1): a rig with a tine rotor blade gets a tine motor, one with
cut-out discs gets the discs and the hitch's lateral shift, each [[gimbal]] gets a gimbal and its
laser when the rig has a [laser], a [platform] gets a platform (and the odometry follows it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from wdopt._numeric import scalar
from wdopt.models import CutoutDisc, TineRotor
from wdopt.runtime.clock import Clock
from wdopt.runtime.interlock import Verdict, laser_may_fire
from wdopt.runtime.sim._gimbal import SimGimbal
from wdopt.runtime.sim._laser_platform import SimLaser, SimPlatform
from wdopt.runtime.sim._motors import SimDiscs, SimHitch, SimTineMotor
from wdopt.runtime.sim._odometry import SimOdometry

if TYPE_CHECKING:
    from collections.abc import Callable

    from wdopt.rigs import Rig

# The odometry's speed jitter: our choice (the rig files give no encoder data).
ODOMETRY_JITTER_REL = 0.01


@dataclass
class SimDevices:
    """The simulated devices of one rig; a device the rig does not have is None (or empty)."""

    odometry: SimOdometry
    tines: SimTineMotor | None = None
    discs: SimDiscs | None = None
    hitch: SimHitch | None = None
    gimbals: tuple[SimGimbal, ...] = ()
    lasers: tuple[SimLaser, ...] = ()
    platform: SimPlatform | None = None

    def actuators(
        self,
    ) -> list[SimTineMotor | SimDiscs | SimHitch | SimGimbal | SimLaser | SimPlatform]:
        """Every actuator present, in a fixed order."""
        one = [self.tines, self.discs, self.hitch]
        return [
            *(a for a in one if a is not None),
            *self.gimbals,
            *self.lasers,
            *([self.platform] if self.platform is not None else []),
        ]

    def safe_all(self) -> bool:
        """Send every actuator to its safe state; True when all acknowledged."""
        return all([a.safe().acknowledged for a in self.actuators()])


def _gimbal_interlock(gimbal: SimGimbal, platform: SimPlatform | None) -> Callable[[], Verdict]:
    """The simulated rig's own interlock for a gimbal's laser: settled, aim inside the coverage
    area, platform stopped; the link is always up in simulation. A controller replaces it with one
    that also checks the aim is a planned target."""

    def check() -> Verdict:
        return laser_may_fire(
            gimbal_settled=gimbal.is_settled(),
            target_in_reach=gimbal.aim_in_reach(),
            platform_stopped=True if platform is None else platform.is_stopped(),
            link_ok=True,
        )

    return check


def devices_for(rig: Rig, clock: Clock, seed: int = 0) -> SimDevices:
    """Return the simulated devices the rig's data calls for, on ``clock``, seeded by ``seed``.

    - odometry: always; at the rig's travel speed with 1 % jitter, or following the platform.
    - ``rig.blade`` a TineRotor: a tine motor on its drive's spin range and acceleration
      (``[blade] spin_accel``, required), safe spin ``[runtime] tine_safe_spin`` (default the
      range's minimum), latency from ``rig.control``.
    - ``rig.blade`` a CutoutDisc: ``units`` discs (spin limit from_rig's default, safe state
      ``[runtime] disc_safe``).
    - ``rig.hitch``: the hitch's lateral shift (travel, speed, safe position).
    - each of ``rig.gimbals``: a gimbal (from_rig, settle time and parking angles from
      ``[runtime]``); with ``rig.laser``, one laser per gimbal behind :func:`_gimbal_interlock`.
    - ``rig.platform``: a platform; the odometry then reads the platform's motion without jitter.
    """
    blade = rig.blade
    tines = discs = hitch = None
    latency = 0.0
    if rig.control is not None and rig.control.actuation_latency_s is not None:
        latency = float(rig.control.actuation_latency_s)
    if isinstance(blade, TineRotor):
        accel = None if blade.drive is None else blade.drive.accel_rad_per_s2
        if accel is None:
            raise ValueError(
                f"{rig.source}: [blade] spin_accel is required to simulate the tine motor"
            )
        tines = SimTineMotor.from_rig(
            rig,
            clock,
            accel_rad_per_s2=scalar(accel),
            safe_spin_rad_per_s=rig.runtime.tine_safe_spin_rad_per_s,
        )
    elif isinstance(blade, CutoutDisc):
        discs = SimDiscs.from_rig(rig, clock)
    if rig.hitch is not None:
        hitch = SimHitch(
            clock,
            speed_max_m_per_s=float(rig.hitch.speed_m_per_s),
            travel_min_m=float(rig.hitch.travel_m[0]),
            travel_max_m=float(rig.hitch.travel_m[1]),
            safe_position_m=float(rig.hitch.safe_position_m),
            latency_s=latency,
        )
    platform = SimPlatform.from_rig(rig, clock) if rig.platform is not None else None
    rt = rig.runtime
    gimbals = tuple(
        SimGimbal.from_rig(
            rig,
            clock,
            i,
            settle_s=rt.gimbal_settle_s,
            safe_angles_rad=(rt.gimbal_safe_alpha_rad, rt.gimbal_safe_theta_rad),
        )
        for i in range(len(rig.gimbals))
    )
    lasers: tuple[SimLaser, ...] = ()
    if rig.laser is not None:
        lasers = tuple(SimLaser(clock, interlock=_gimbal_interlock(g, platform)) for g in gimbals)
    if platform is not None:
        odometry = SimOdometry(clock, platform.speed_at, seed=seed)
    else:
        odometry = SimOdometry.constant(
            clock, float(rig.travel.speed_m_per_s), seed=seed, jitter_rel=ODOMETRY_JITTER_REL
        )
    return SimDevices(odometry, tines, discs, hitch, gimbals, lasers, platform)
