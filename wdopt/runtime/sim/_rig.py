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

# Our choices where the rig files say nothing (issue 10 asks for the safe state as rig data; the
# rig schema has no such fields yet): see devices_for.
TINE_ACCEL_RAD_PER_S2 = 2.0
HITCH_SPEED_M_PER_S = 0.05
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
    - ``rig.blade`` a TineRotor: a tine motor on its drive's spin range (2 rad/s^2, safe spin the
      range's minimum: our choices), latency from ``rig.control``.
    - ``rig.blade`` a CutoutDisc: ``units`` discs (spin limit from_rig's default, safe phase 0)
      and a hitch shift of +-half a row spacing at 0.05 m/s (our choices: the rig has no hitch).
    - each of ``rig.gimbals``: a gimbal (from_rig); with ``rig.laser``, one laser per gimbal behind
      :func:`_gimbal_interlock`.
    - ``rig.platform``: a platform; the odometry then reads the platform's motion without jitter.
    """
    blade = rig.blade
    tines = discs = hitch = None
    if isinstance(blade, TineRotor):
        tines = SimTineMotor.from_rig(rig, clock, accel_rad_per_s2=TINE_ACCEL_RAD_PER_S2)
    elif isinstance(blade, CutoutDisc):
        discs = SimDiscs.from_rig(rig, clock)
        half = 0.5 * float(rig.field.row_spacing_m or 2.0 * scalar(blade.radius_m))
        hitch = SimHitch(
            clock,
            speed_max_m_per_s=HITCH_SPEED_M_PER_S,
            travel_min_m=-half,
            travel_max_m=half,
            latency_s=discs.latency_s,
        )
    platform = SimPlatform.from_rig(rig, clock) if rig.platform is not None else None
    gimbals = tuple(SimGimbal.from_rig(rig, clock, i) for i in range(len(rig.gimbals)))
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
