"""The laser controller under faults, and its interlock under attack (closed loop, virtual time).

Each fault of issue 10 is injected into a tray run at a moment where it matters (odometry jumps
and NaN during a dwell, a stall or a reversal during a step, bad frames at a stop's capture, an
actuator that stops acknowledging, an overrun tick during a dwell, a non-finite law output at a
plan), and the simulated devices' records must show the lasers off within one tick of the
controller seeing it, no laser on while it lasts, and the run recovering: every reachable weed
still gets one full dwell (an interrupted dwell is a partial dose, not a hit, and the weed is
treated again), and no laser is ever on away from a weed.

The truth source stands in for the camera and the pipeline (``laser_support``).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from laser_support import (
    FAULTS,
    TRUTH_SHAPE,
    Probe,
    TruthSource,
    check_lasing,
    lasing_report,
    reachable_weeds,
    tray,
    truth_detect,
)

from wdopt import rigs
from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.log import read_log
from wdopt.runtime.replay import replay
from wdopt.runtime.session import open_session

ROOT = Path(__file__).resolve().parents[2]
RIG = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml")
STEP_M = 0.2  # the step (the rig's is 214 mm: test_controller_laser.py)
TOL_M = 0.002
DWELL_S = float(RIG.laser.dwell_s)
TICK_S = RIG.runtime.tick_s
PLANTS = tray(seed=0, length_m=0.6, weeds=18)  # three stops: enough to fault and recover


class Script:
    """The run loop's ``until``: sample the devices (Probe), then run the test's actions."""

    def __init__(self, s, actions):
        self.s, self.actions = s, list(actions)
        self.probe = Probe(s.hardware)
        self.log: dict[str, float] = {}

    def __call__(self) -> bool:
        self.probe()
        now = self.s.clock.now_s()
        for act in list(self.actions):
            if act(self, now):
                self.actions.remove(act)
        return self.s.controller.finished


def first_on(script, i=0):
    """Clock time laser ``i`` first went on, or None."""
    iv = script.s.hardware.lasers[i].intervals
    return iv[0][0] if iv else None


def session(tmp_path, *, source=None, clock=None, timer=lambda: 0.0, options=None):
    s = open_session(RIG, source=source or TruthSource(), clock=clock, timer=timer,
                     options={"step_m": STEP_M, "capacity": 8, **(options or {})},
                     log_path=tmp_path / "run.jsonl",
                     frame_shape=TRUTH_SHAPE if source is None or isinstance(source, TruthSource)
                     else None)  # fmt: skip
    s.controller.detect = truth_detect(PLANTS, s.hardware.platform)
    return s


def run(s, actions, duration_s=80.0, *, check_replay=True):
    """Run to the end; check that no laser went on while its tool was in its safe state (from
    the log's fault and recovered records) and that the log replays to the same calls (not
    where the test changed the controller itself)."""
    script = Script(s, actions)
    s.runner.run(duration_s=duration_s, until=script)
    s.close()
    assert s.controller.finished, s.controller.summary()
    windows = safe_windows(s.log.path)
    for i, tool in enumerate(s.controller.tools[:2]):
        for t0, t1 in windows[tool] + windows["platform"]:
            starts = [a for a, _ in s.hardware.lasers[i].intervals if t0 <= a < t1]
            assert not starts, (tool, t0, t1, starts)
    if check_replay:
        report = replay(s.log.path)
        assert report.same, report.mismatches[:3]
    return script


def safe_windows(path):
    """Per tool, the (entered, recovered) times of its safe states, from the run log."""
    out: dict[str, list[tuple[float, float]]] = {}
    since: dict[str, float] = {}
    for rec in read_log(path):
        kind, tool = rec.get("kind"), rec.get("tool", "")
        if kind == "fault" and tool and tool not in since:
            since[tool] = rec["t_s"]
        elif kind == "recovered" and tool in since:
            out.setdefault(tool, []).append((since.pop(tool), rec["t_s"]))
    for tool, t0 in since.items():
        out.setdefault(tool, []).append((t0, math.inf))
    for tool in ("gimbal:left", "gimbal:right", "platform"):
        out.setdefault(tool, [])
    return out


def assert_off_within_a_tick(s, t_fault, lasers=(0, 1)):
    """Each laser got its safe command within a tick of ``t_fault``; any interval running at
    ``t_fault`` ended by then."""
    for i in lasers:
        laser = s.hardware.lasers[i]
        safe = [c.t_s for c in laser.commands if c.command == "safe"]
        assert any(t_fault - 1e-9 <= t <= t_fault + TICK_S + 1e-9 for t in safe), (i, safe)
        for a, b in laser.intervals:
            if a <= t_fault < b:
                assert b <= t_fault + TICK_S + 1e-9, (i, a, b)


def assert_no_laser_between(s, t0, t1, lasers=(0, 1)):
    for laser in (s.hardware.lasers[i] for i in lasers):
        assert not [iv for iv in laser.intervals if t0 <= iv[0] < t1], laser.intervals


def assert_recovered(s, script, *, interrupted):
    """Every reachable weed got one full dwell; ``interrupted`` (at least) partial ones."""
    rep, reach = check_lasing(s, script.probe, PLANTS, tol_m=TOL_M, once=False)
    assert len(reach) == len(s.controller.book.treated) == 18
    partial = [d for v in rep["per_weed"].values() for d in v if d < DWELL_S - 1e-9]
    assert len(partial) == s.controller.counts["interrupted"] >= interrupted
    if not interrupted:
        assert not partial


# --- odometry ----------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["jump", "nan"])
def test_odometry_fault_during_a_dwell(kind, tmp_path):
    s = session(tmp_path)
    window = {}

    def inject(sc, now):
        t_on = first_on(sc)
        if t_on is None or now < t_on + 0.2:
            return False
        window["from"], window["until"] = now, now + 0.3
        s.hardware.odometry.fail(kind, from_s=now, until_s=now + 0.3, jump_m=0.5)
        return True

    script = run(s, [inject])
    assert s.events.faults["odometry"] >= 1
    assert_off_within_a_tick(s, window["from"])
    # A jumped odometry agrees with itself again after five readings, not with the platform.
    assert_no_laser_between(s, window["from"], window["until"])
    assert_recovered(s, script, interrupted=2)  # both gimbals were dwelling


@pytest.mark.parametrize("kind", ["stall", "backwards"])
def test_odometry_fault_during_a_step(kind, tmp_path):
    s = session(tmp_path)
    window = {}

    def inject(sc, now):
        moves = s.hardware.platform.moves
        if not moves or now < moves[0][0] + 0.3:
            return False
        window["from"] = now
        s.hardware.odometry.fail(kind, from_s=now, until_s=now + 0.4)
        return True

    script = run(s, [inject])
    assert s.events.faults["odometry"] >= 1
    t0, t1, _, _ = s.hardware.platform.moves[0]
    # The step was cut short by the platform's safe state within a few ticks: a stall is seen
    # when odometry and platform disagree by 5 mm (4 ticks at 0.137 m/s), a reversal at once.
    assert t1 < t0 + STEP_M / s.hardware.platform.speed
    assert t1 <= window["from"] + (5 if kind == "stall" else 1) * TICK_S + 1e-9
    if kind == "stall":  # the frozen reading disagrees with the platform until it thaws
        assert_no_laser_between(s, window["from"], window["from"] + 0.4)
    # A reversal cut after one tick leaves the reading within the 5 mm tolerance once the
    # platform stands: trusted again after five agreeing readings (run() checks no laser went
    # on before that).
    assert_recovered(s, script, interrupted=0)
    # The cut-short step ends at a stop like any other: it was captured and treated.
    assert s.controller.counts["stops"] == s.controller.counts["moves"] + 1


# --- frames ------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", FAULTS)
def test_bad_frames_at_a_capture(kind, tmp_path):
    src = TruthSource()
    src.fail(kind, from_s=0.0, until_s=0.3)
    s = session(tmp_path, source=src)
    script = run(s, [])
    assert s.events.faults["frame"] >= 1
    first_fault = s.controller.safe_entries[0][0]
    assert first_fault <= 0.03
    assert_off_within_a_tick(s, first_fault)
    assert_no_laser_between(s, 0.0, 0.3)
    assert all(t >= 0.3 for laser in s.hardware.lasers for t, _ in laser.intervals)
    assert_recovered(s, script, interrupted=0)


# --- actuators ---------------------------------------------------------------------------------
def test_gimbal_stops_acknowledging(tmp_path):
    s = session(tmp_path)
    seen = {}

    def stop(sc, now):
        t_on = first_on(sc)
        if t_on is None or now < t_on + 0.2:
            return False
        s.hardware.gimbals[0].stop_acknowledging()
        seen["stop"] = now
        return True

    def resume(sc, now):
        if "stop" not in seen or now < seen["stop"] + 1.5:
            return False
        s.hardware.gimbals[0].resume()
        seen["resume"] = now
        return True

    script = run(s, [stop, resume])
    assert s.events.faults["actuator"] >= 1
    t_fault = next(t for t, tool, why in s.controller.safe_entries if tool == "gimbal:left")
    assert seen["stop"] < t_fault < seen["resume"]
    assert_off_within_a_tick(s, t_fault, lasers=(0,))
    assert_no_laser_between(s, t_fault, seen["resume"], lasers=(0,))
    # The other gimbal kept working while the left one was faulted.
    right = s.hardware.lasers[1].intervals
    assert any(t_fault < a < seen["resume"] for a, _ in right)
    assert_recovered(s, script, interrupted=0)


def test_laser_stops_acknowledging_holds_the_beam_and_the_platform(tmp_path):
    s = session(tmp_path)
    seen = {}

    def stop(sc, now):
        t_on = first_on(sc)
        if t_on is None or now < t_on + 0.2:
            return False
        s.hardware.lasers[0].stop_acknowledging()
        seen["stop"], seen["t_on"] = now, t_on
        return True

    def resume(sc, now):
        if "stop" not in seen or now < seen["stop"] + 1.0:
            return False
        s.hardware.lasers[0].resume()
        seen["resume"] = now
        return True

    script = run(s, [stop, resume])
    assert s.events.faults["actuator"] >= 1
    assert s.events.counts["beam_held"] >= 1
    a, b = s.hardware.lasers[0].intervals[0]
    # The off at the dwell's end went unanswered: the (simulated) laser stayed on, on its weed,
    # until it answered a safe command again, re-sent every 10 ticks.
    assert b > a + DWELL_S
    assert seen["resume"] <= b <= seen["resume"] + 10 * TICK_S + 1e-9
    gimbal = s.hardware.gimbals[0]
    assert not [c for c in gimbal.commands if a < c.t_s < b]
    platform = s.hardware.platform.moves
    assert all(t0 >= b for t0, _, _, _ in platform)
    rep = lasing_report(s.hardware, script.probe, PLANTS, TOL_M)
    assert rep["off_target"] == []
    reach = reachable_weeds(s.hardware, RIG, PLANTS)
    assert len(s.controller.book.treated) == len(reach)


def test_platform_stops_acknowledging(tmp_path):
    s = session(tmp_path)
    seen = {}

    def stop(sc, now):
        if now < 0.05:
            return False
        s.hardware.platform.stop_acknowledging()
        seen["stop"] = now
        return True

    def resume(sc, now):
        if not s.events.faults["actuator"]:
            return False
        seen.setdefault("fault", now)
        if now < seen["fault"] + 0.5:
            return False
        s.hardware.platform.resume()
        seen["resume"] = now
        return True

    script = run(s, [stop, resume])
    t_fault = next(t for t, tool, _ in s.controller.safe_entries if tool == "platform")
    assert_off_within_a_tick(s, t_fault)
    assert_no_laser_between(s, t_fault, seen["resume"])
    assert s.hardware.platform.moves[0][0] >= seen["resume"]
    assert_recovered(s, script, interrupted=0)


# --- deadline and model ------------------------------------------------------------------------
class OverrunTimer:
    """A tick timer that makes the tick at ``at_s`` take 50 ms (the deadline is 10 ms)."""

    def __init__(self, clock):
        self.clock, self.at_s, self._t = clock, math.nan, math.nan

    def __call__(self) -> float:
        t = self.clock.now_s()
        late = abs(t - self.at_s) < 1e-9 and t == self._t
        self._t = t
        return 0.05 if late else 0.0


def test_tick_over_its_deadline_during_a_dwell(tmp_path):
    clock = VirtualClock()
    timer = OverrunTimer(clock)
    s = session(tmp_path, clock=clock, timer=timer)

    def arm(sc, now):
        t_on = first_on(sc)
        if t_on is None or now < t_on + 0.2:
            return False
        timer.at_s = now
        return True

    script = run(s, [arm])
    assert s.events.faults["deadline"] == len(s.controller.tools)
    t_fault = timer.at_s + TICK_S  # the next tick sees the overrun
    assert_off_within_a_tick(s, t_fault)
    assert_recovered(s, script, interrupted=2)


def test_non_finite_law_output(tmp_path):
    s = session(tmp_path)
    s.controller.start()
    law = s.controller._law
    calls = []

    def nan_once(m):
        plan = law(m)
        calls.append(len(m))
        if len(calls) > 1:
            return plan
        nan = tuple(np.full_like(a, np.nan) for a in plan.angles_rad)
        return dataclasses.replace(plan, angles_rad=nan, finite=np.zeros_like(plan.finite))

    s.controller._law = nan_once
    script = run(s, [], check_replay=False)
    assert s.events.faults["model"] == 2
    t_fault = s.controller.safe_entries[0][0]
    assert {tool for t, tool, _ in s.controller.safe_entries if t == t_fault} == {
        "gimbal:left",
        "gimbal:right",
    }
    assert_off_within_a_tick(s, t_fault)
    assert calls[1] == calls[0]  # a new frame of the same stop, planned again
    assert_recovered(s, script, interrupted=0)


# --- the interlock -----------------------------------------------------------------------------
def test_laser_on_outside_the_controller_is_refused(tmp_path):
    s = session(tmp_path)
    s.controller.start()
    laser = s.hardware.lasers[0]
    ack = laser.on()
    s.close()
    assert not ack.acknowledged and ack.refused == "link to the microcontroller lost"
    assert not laser.is_on() and laser.intervals == []


def test_rogue_laser_on_is_refused_for_every_reason(tmp_path):
    """Code that switches a laser on where it must not: while the platform moves, while the
    gimbal moves, aimed at a target the plan rejected, with the platform's link down. The
    interlock installed on the device refuses each; the lasers' record stays clean."""
    s = session(tmp_path, options={"settle_timeout_s": 0.3})
    c = s.controller
    c.start()
    reasons: list[str] = []
    rejected = {}

    def rogue_on(i):
        ack = c.devices.lasers[i].on()
        if ack.refused:
            reasons.append(ack.refused)
        return ack

    orig_tick, orig_step, orig_plan = c._gimbal_tick, c._follow_step, c._plan_next

    def gimbal_tick(w, t):
        orig_tick(w, t)
        if w.phase != "fire":
            rogue_on(w.index)

    def follow_step(obs):
        orig_step(obs)
        if not c._stopped:
            rogue_on(0)

    def plan_next(t):
        orig_plan(t)
        work = c.work[0]
        if not rejected and work.queue:  # the first planned weed: pretend its aim failed
            rejected["world"] = work.queue[0].world_m
            work.queue[0].aim_ok = False

    c._gimbal_tick, c._follow_step, c._plan_next = gimbal_tick, follow_step, plan_next

    def link_down(sc, now):  # the first step will go unanswered
        if now < 0.05:
            return False
        s.hardware.platform.stop_acknowledging()
        return True

    def link_up(sc, now):
        if s.events.faults["actuator"] and now > s.controller.safe_entries[-1][0] + 0.3:
            s.hardware.platform.resume()
            return True
        return False

    script = run(s, [link_down, link_up], check_replay=False)
    assert set(reasons) == {
        "platform moving",
        "gimbal not settled on the commanded angles",
        "aim point not a planned target inside the coverage area",
        "link to the microcontroller lost",
    }
    rep = lasing_report(s.hardware, script.probe, PLANTS, TOL_M)
    assert rep["off_target"] == [] and rep["moved_while_on"] == []
    assert c.book.abandoned == [rejected["world"]]
    durations = [d for v in rep["per_weed"].values() for d in v]
    assert len(durations) == len(c.book.treated) == 17
    assert all(d >= DWELL_S - 1e-9 for d in durations)


def test_gimbal_knocked_off_its_target_mid_dwell(tmp_path):
    s = session(tmp_path)
    seen = {}

    def knock(sc, now):
        t_on = first_on(sc)
        if t_on is None or now < t_on + 0.3:
            return False
        g = s.hardware.gimbals[0]
        a, b = g.angles_rad()
        g.command(a + math.radians(5.0), b)  # a knock the controller did not command
        seen["t"] = now
        return True

    script = run(s, [knock])
    _, b = s.hardware.lasers[0].intervals[0]
    assert b <= seen["t"] + TICK_S + 1e-9
    assert s.controller.counts["interrupted"] == 1
    assert_recovered(s, script, interrupted=1)
