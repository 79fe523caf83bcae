"""Hardware laser gimbal and laser over the serial bus.

The gimbal's angles are an open-loop estimate (see :mod:`._motors`): its simulated twin, driven
by the angles the microcontroller acknowledged, moves each servo at its speed and is settled the
twin's settle time after the slower one arrived. The laser never sends ``on`` while the link is
not ``up``, whatever its replaceable interlock says.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from wdopt.runtime.devices import Ack
from wdopt.runtime.hardware._bus import SerialBus
from wdopt.runtime.interlock import Verdict
from wdopt.runtime.sim import SimGimbal, quantise_angles

LINK_LOST = "link to the microcontroller lost"


class HardwareGimbal:
    """A two-servo gimbal: set-points ``gimbal{i}_alpha`` and ``gimbal{i}_theta`` (rad), each
    clipped and snapped to the servo lattice as the simulated gimbal does.

    Args:
        bus: the serial bus.
        estimate: the simulated gimbal on the rig's data (step, speed, settle time, parking
            angles, latency, model) that gives the open-loop estimate of angles and settling.
        index: the gimbal's index in the rig (its channel names).
    """

    def __init__(self, bus: SerialBus, estimate: SimGimbal, index: int) -> None:
        self._bus, self.estimate = bus, estimate
        self.alpha, self.theta = f"gimbal{index}_alpha", f"gimbal{index}_theta"
        a, t = estimate.safe_angles
        bus.register(self.alpha, a, on_applied=self._applied)
        bus.register(self.theta, t, on_applied=self._applied)

    def command(self, alpha_rad: float, theta_rad: float) -> Ack:
        if not (math.isfinite(alpha_rad) and math.isfinite(theta_rad)):
            return Ack(False, refused="non-finite command")
        e = self.estimate
        q, clipped = quantise_angles(
            (alpha_rad, theta_rad), step_rad=e.step, angle_max_rad=e.angle_max
        )
        self._bus.send(self.alpha, q[0])
        self._bus.send(self.theta, q[1])
        return self._bus.ack((self.alpha, self.theta), value=q, clipped=clipped)

    def safe(self) -> Ack:
        """Back to the safe (parking) angles."""
        a, t = self.estimate.safe_angles
        self._bus.send(self.alpha, a)
        self._bus.send(self.theta, t)
        return self._bus.ack((self.alpha, self.theta), value=(a, t))

    def angles_rad(self) -> tuple[float, float]:
        """Return the estimated angles on the servo lattice, rad (open loop: the
        microcontroller does not report positions)."""
        return self.estimate.angles_rad()

    def target_rad(self) -> tuple[float, float]:
        """Return the angles the microcontroller holds as set-points, as far as the host knows."""
        return self._bus.acked(self.alpha), self._bus.acked(self.theta)

    def is_settled(self) -> bool:
        """Return whether both servos are estimated settled on the last commanded angles.

        True only when the microcontroller acknowledged both set-points last asked for, still
        holds them (no safe state since), and the twin's |delta| / speed + settle time since the
        acknowledgement (after its latency) has passed: an open-loop estimate, not a report.
        """
        b = self._bus
        return (
            b.is_confirmed(self.alpha) and b.is_confirmed(self.theta) and self.estimate.is_settled()
        )

    def aim_point_m(self) -> tuple[float, float] | None:
        """Return where the beam is estimated to meet the ground, machine (x, y) m, or None."""
        return self.estimate.aim_point_m()

    def aim_in_reach(self) -> bool:
        """Return whether the estimated aim point lies inside the model's coverage area."""
        return self.estimate.aim_in_reach()

    def _applied(self, _value: float) -> None:
        b = self._bus
        self.estimate.command(b.acked(self.alpha), b.acked(self.theta))
        self.estimate.commands.clear()


class HardwareLaser:
    """A treatment laser: set-point ``laser{i}`` (1 on, 0 off).

    ``on()`` is refused, and nothing sent, when the link is not ``up`` (checked first, whatever
    ``interlock`` is), or when ``interlock()`` refuses.

    Args:
        bus: the serial bus.
        index: the laser's index (its gimbal's).
        interlock: called at every ``on()``; replaceable (a controller installs one that also
            checks the aim is a planned target).

    Attributes:
        refused: number of refused ``on()``.
        refusals: (t_s, reason) of each refusal.
    """

    def __init__(self, bus: SerialBus, index: int, *, interlock: Callable[[], Verdict]) -> None:
        self._bus = bus
        self.channel = f"laser{index}"
        self.interlock = interlock
        self.refused = 0
        self.refusals: list[tuple[float, str]] = []
        bus.register(self.channel, 0.0)

    def on(self) -> Ack:
        verdict = Verdict(False, LINK_LOST) if not self._bus.link_ok() else self.interlock()
        if not verdict.ok:
            self.refused += 1
            self.refusals.append((self._bus.clock.now_s(), verdict.reason))
            return Ack(False, refused=verdict.reason)
        self._bus.send(self.channel, 1.0)
        return self._bus.ack((self.channel,))

    def off(self) -> Ack:
        self._bus.send(self.channel, 0.0)
        return self._bus.ack((self.channel,))

    def safe(self) -> Ack:
        """Off."""
        return self.off()

    def is_on(self) -> bool:
        """Return whether the laser is or may be on: the microcontroller acknowledged on, or an
        on is in flight or went unacknowledged, and no off, SAFE or STATE report settled it."""
        return self._bus.may_hold(self.channel, 1.0)
