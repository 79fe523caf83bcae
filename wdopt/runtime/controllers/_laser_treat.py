"""One gimbal's treatment at a stop, for :class:`~wdopt.runtime.controllers.laser.LaserController`:
command the next target, wait until the gimbal reports it settled there, laser on when the
interlock passes, off after the dwell (on the observation clock) or as soon as the interlock fails.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from wdopt.runtime.controllers._laser_book import GimbalWork

if TYPE_CHECKING:
    from wdopt.runtime.controllers.laser import LaserController

# Slack on comparisons of clock times (ticks are sums of floats), seconds.
EPS_S = 1e-9


def gimbal_tick(c: LaserController, w: GimbalWork, t_s: float) -> None:
    """Gimbal ``w``'s work this tick (the controller's step 4): command the next target, wait
    until the gimbal reports it settled there, laser on when the interlock passes, off after
    the dwell or as soon as the interlock fails (an interrupted dwell)."""
    i = w.index
    if w.phase == "idle":
        if not w.queue:
            return
        nxt = w.queue.popleft()
        w.current = nxt
        ack = c.devices.gimbals[i].command(*nxt.angles_rad)
        if not c.check_ack(w.tool, ack, "gimbal command"):
            return
        if ack.refused or ack.clipped:
            why = f"refused: {ack.refused}" if ack.refused else "clipped"
            abandon(c, w, t_s, f"gimbal command {why}")
            return
        w.phase, w.t_cmd_s, w.settled_on_target = "move", t_s, False
        return
    target = w.current
    assert target is not None
    gimbal = c.devices.gimbals[i]
    settled = bool(gimbal.is_settled())
    a = gimbal.angles_rad()
    h = c.half_step_rad[i]
    w.settled_on_target = (settled and abs(a[0] - target.angles_rad[0]) <= h
                           and abs(a[1] - target.angles_rad[1]) <= h)  # fmt: skip
    laser = c.devices.lasers[i]
    if w.phase == "move":
        if w.settled_on_target and c.verdict(i):
            ack = laser.on()
            if ack.refused:
                c.counts["refused"] += 1
                c.events.write("laser_refused", t_s=t_s, tool=w.tool, reason=ack.refused)
            elif c.check_ack(w.tool, ack, "laser on"):
                w.phase, w.t_on_s = "fire", t_s
                return
            else:
                return
        if not c.platform_ok or c.is_safe("platform"):
            w.t_cmd_s = t_s  # waiting for the platform, not for this gimbal: no timeout
        elif t_s - w.t_cmd_s > c.settle_timeout_s + EPS_S:
            abandon(
                c,
                w,
                t_s,
                "not settled on the target in time"
                if not w.settled_on_target
                else "laser refused until the timeout",
            )
        return
    verdict = c.verdict(i)
    if not verdict:
        interrupt(c, w, verdict.reason)
        c.check_ack(w.tool, laser.off(), "laser off")
    elif t_s - w.t_on_s >= c.dwell_s - EPS_S:
        c.hits.append({"world_m": target.world_m, "machine_m": target.machine_m,
                          "gimbal": i, "t_on_s": w.t_on_s, "t_off_s": t_s,
                          "aim_m": target.aim_m})  # fmt: skip
        c.book.add_treated(target.world_m)
        c.events.write("treated", t_s=t_s, tool=w.tool, world_m=list(target.world_m),
                          dwell_s=t_s - w.t_on_s)  # fmt: skip
        w.current, w.phase, w.settled_on_target = None, "idle", False
        c.check_ack(w.tool, laser.off(), "laser off")


def interrupt(c: LaserController, w: GimbalWork, reason: str) -> None:
    """A dwell cut short: not a hit; treat the weed again with a full dwell, or give up."""
    target = w.current
    assert target is not None
    c.counts["interrupted"] += 1
    c.partial_doses_s.append(max(c.t_s - w.t_on_s, 0.0))
    target.interrupts += 1
    c.events.write("dwell_interrupted", t_s=c.t_s, tool=w.tool, reason=reason,
                      world_m=list(target.world_m), on_s=c.t_s - w.t_on_s)  # fmt: skip
    if target.interrupts > c.max_interrupts:
        abandon(c, w, c.t_s, f"{target.interrupts} dwells interrupted")
    else:
        w.requeue()


def abandon(c: LaserController, w: GimbalWork, t_s: float, why: str) -> None:
    """Give up the current target of ``w`` (reported; the laser stays off)."""
    target = w.current
    assert target is not None
    c.book.note(c.book.abandoned, target.world_m)
    c.events.write("target_abandoned", t_s=t_s, tool=w.tool, reason=why,
                      world_m=list(target.world_m))  # fmt: skip
    w.current, w.phase, w.settled_on_target = None, "idle", False
