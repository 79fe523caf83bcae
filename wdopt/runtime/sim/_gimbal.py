"""Simulated two-servo laser gimbal (Xiong 2017): speed limit, step quantisation, settle time.

A command snaps each angle to the servo lattice k x ``step_rad`` (the Dynamixel MX-64's 0.088 deg);
each servo then moves towards it at ``speed_rad_per_s`` (both at once), so a move of |delta| takes
|delta| / speed, and the gimbal is settled ``settle_s`` after the slower servo arrived. Reported
angles are the servo's position on the lattice. The servos' acceleration limit of the model
(``accel_rad_per_s2``) is not simulated: the seed rigs give none (inf).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from wdopt._numeric import scalar
from wdopt.models import Gimbal
from wdopt.runtime.clock import Clock
from wdopt.runtime.devices import Ack
from wdopt.runtime.sim._base import SimActuator, check_number

if TYPE_CHECKING:
    from wdopt.rigs import Rig


def quantise_angles(
    angles_rad: tuple[float, float], *, step_rad: float, angle_max_rad: float
) -> tuple[tuple[float, float], bool]:
    """Clip each angle to [-angle_max, angle_max] and snap it to the servo lattice k x step.

    The hardware gimbal (:mod:`wdopt.runtime.hardware`) sends what this returns, so both
    implementations hold the same angles for the same command.

    Args:
        angles_rad: the commanded [alpha, theta], rad.
        step_rad: servo resolution, rad (> 0).
        angle_max_rad: the angle range's half width, rad (> 0).

    Returns:
        The lattice angles, rad, and whether either angle was clipped.
    """
    out, clipped = [], False
    for a in angles_rad:
        c = min(max(float(a), -angle_max_rad), angle_max_rad)
        clipped |= c != a
        k = round(c / step_rad)
        if abs(k * step_rad) > angle_max_rad + 1e-12:  # keep the lattice point inside
            k -= int(math.copysign(1, k))
        out.append(k * step_rad)
    return (out[0], out[1]), clipped


class SimGimbal(SimActuator):
    """Two servos [alpha, theta] with a speed limit, step lattice, angle range and settle time.

    Args:
        clock: the injected clock.
        step_rad: servo resolution (> 0).
        speed_rad_per_s: servo speed (> 0).
        settle_s: time from arrival to settled, seconds (>= 0).
        angle_max_rad: each angle is clipped to [-angle_max, angle_max] (``Ack.clipped``).
        safe_angles_rad: the safe (parking) angles; also the start angles.
        latency_s: actuation latency, seconds.
        model: the gimbal model the servos carry (its reach and geometry), or None.
    """

    def __init__(
        self,
        clock: Clock,
        *,
        step_rad: float,
        speed_rad_per_s: float,
        settle_s: float = 0.0,
        angle_max_rad: float = math.pi / 2,
        safe_angles_rad: tuple[float, float] = (0.0, 0.0),
        latency_s: float = 0.0,
        model: Gimbal | None = None,
    ) -> None:
        super().__init__(clock, latency_s=latency_s)
        me = "SimGimbal"
        self.step = check_number(me, "step_rad", step_rad, "rad", gt=0.0)
        self.speed = check_number(me, "speed_rad_per_s", speed_rad_per_s, "rad/s", gt=0.0)
        self.settle_s = check_number(me, "settle_s", settle_s, "s", ge=0.0)
        self.angle_max = check_number(me, "angle_max_rad", angle_max_rad, "rad", gt=0.0)
        self.model = model
        safe, _ = self._quantise(safe_angles_rad)
        self.safe_angles = safe
        self._pos = list(safe)
        self._target = list(safe)
        self._t_settled = clock.now_s()

    @classmethod
    def from_model(cls, gimbal: Gimbal, clock: Clock, **kwargs: Any) -> SimGimbal:
        """The servos of a :class:`wdopt.models.Gimbal`: its step and speed (keywords as the
        constructor)."""
        return cls(
            clock,
            step_rad=scalar(gimbal.step_rad),
            speed_rad_per_s=scalar(gimbal.speed_rad_per_s),
            model=gimbal,
            **kwargs,
        )

    @classmethod
    def from_rig(
        cls, rig: Rig, clock: Clock, index: int = 0, *, settle_s: float = 0.02, **kwargs: Any
    ) -> SimGimbal:
        """Gimbal ``index`` of ``rig.gimbals``; latency from ``rig.control``. Settle time: the rig
        files give none; 20 ms is our choice (a Dynamixel's position loop after arrival)."""
        if not 0 <= index < len(rig.gimbals):
            raise ValueError(
                f"SimGimbal.from_rig: rig {rig.name!r} has {len(rig.gimbals)} "
                f"gimbal(s), no gimbal {index}"
            )
        c = rig.control
        latency = 0.0 if c is None or c.actuation_latency_s is None else c.actuation_latency_s
        kwargs.setdefault("latency_s", float(latency))
        return cls.from_model(rig.gimbals[index], clock, settle_s=settle_s, **kwargs)

    def _quantise(self, angles: tuple[float, float]) -> tuple[tuple[float, float], bool]:
        return quantise_angles(angles, step_rad=self.step, angle_max_rad=self.angle_max)

    def command(self, alpha_rad: float, theta_rad: float) -> Ack:
        if not (math.isfinite(alpha_rad) and math.isfinite(theta_rad)):
            return self._refuse("command", (alpha_rad, theta_rad), "non-finite command")
        q, clipped = self._quantise((alpha_rad, theta_rad))
        return self._send(
            "command", (alpha_rad, theta_rad), lambda: self._move_to(q), value=q, clipped=clipped
        )

    def safe(self) -> Ack:
        """Back to the safe (parking) angles."""
        return self._send(
            "safe", (), lambda: self._move_to(self.safe_angles), value=self.safe_angles
        )

    def _move_to(self, q: tuple[float, float]) -> None:
        delta = max(abs(q[0] - self._pos[0]), abs(q[1] - self._pos[1]))
        self._target = list(q)
        self._t_settled = self._t + delta / self.speed + self.settle_s

    def angles_rad(self) -> tuple[float, float]:
        self._sync()
        a, b = (round(p / self.step) * self.step for p in self._pos)
        return a, b

    def target_rad(self) -> tuple[float, float]:
        """The quantised angles last applied (after the latency)."""
        self._sync()
        return self._target[0], self._target[1]

    def is_settled(self) -> bool:
        now = self._sync()
        return not self._pending and self._pos == self._target and now >= self._t_settled - 1e-12

    def aim_point_m(self) -> tuple[float, float] | None:
        """Where the beam meets the ground now, machine (x, y) metres (exact model of
        :mod:`wdopt.models.gimbal`), or None without a model."""
        if self.model is None:
            return None
        alpha, theta = self.angles_rad()
        h = scalar(self.model.height_m)
        x = scalar(self.model.x_m) + h * math.tan(theta) / math.cos(alpha)
        y = scalar(self.model.y_m) + h * math.tan(alpha)
        return x, y

    def aim_in_reach(self) -> bool:
        """Whether the aim point lies inside the model's coverage rectangle (False without one)."""
        p = self.aim_point_m()
        if p is None or self.model is None:
            return False
        g = self.model
        return bool(
            scalar(g.reach_x_min_m) <= p[0] <= scalar(g.reach_x_max_m)
            and scalar(g.reach_y_min_m) <= p[1] <= scalar(g.reach_y_max_m)
        )

    def _integrate(self, t_s: float) -> None:
        reach = self.speed * (t_s - self._t)
        for i in range(2):
            err = self._target[i] - self._pos[i]
            self._pos[i] = (
                self._target[i] if abs(err) <= reach else self._pos[i] + math.copysign(reach, err)
            )
        self._t = t_s
