"""The one interlock every laser-on passes (STYLE.md section 9), tested on its own.

The laser may fire only when every condition holds: the gimbal reports it reached the commanded
angles, the aim point is a planned target inside the gimbal's coverage area, the platform is
stopped, and the link to the microcontroller is alive. Anything else is a refusal with the first
failing reason, so a log says why the laser stayed off.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Verdict:
    """Whether an action may go ahead; ``reason``: the first condition that failed ("" if ok)."""

    ok: bool
    reason: str = ""

    def __bool__(self) -> bool:
        return self.ok


# Checked in this order; the reason of the first failing one is reported.
_CONDITIONS = (
    ("link_ok", "link to the microcontroller lost"),
    ("platform_stopped", "platform moving"),
    ("gimbal_settled", "gimbal not settled on the commanded angles"),
    ("target_in_reach", "aim point not a planned target inside the coverage area"),
)


def laser_may_fire(
    *, gimbal_settled: bool, target_in_reach: bool, platform_stopped: bool, link_ok: bool
) -> Verdict:
    """Return whether the laser may be switched on; only all four conditions true fires.

    Args:
        gimbal_settled: the gimbal reports both servos at the commanded (quantised) angles.
        target_in_reach: the aim point is a planned target inside the gimbal's coverage area.
        platform_stopped: the platform reports it is stopped.
        link_ok: the serial link (heartbeat, acknowledgements) is alive.
    """
    values = {
        "gimbal_settled": gimbal_settled,
        "target_in_reach": target_in_reach,
        "platform_stopped": platform_stopped,
        "link_ok": link_ok,
    }
    for name, reason in _CONDITIONS:
        if values[name] is not True:  # only a real True fires: None, 1 or an array refuse
            return Verdict(False, reason)
    return Verdict(True)
