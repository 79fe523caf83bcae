"""Every fault the tine controller detects: injected in a closed-loop run, the safe state seen in
the simulated motor's record in the tick that observes it (plus the actuation latency), then the
tines re-acquire phase and the stems after the recovery pass as planned again.

Each run: a short row (the first crops reach the tines at about 2 s), the fault at ``T_F`` = 2.5 s.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tines_support as ts

from wdopt.runtime.sim import SimOdometry, devices_for

T_F = 2.5
RUN_S = 8.0
TOL_M = 3e-3
SAFE_SPIN = float(ts.RIG.runtime.tine_safe_spin_rad_per_s)


class Watch:
    """Keeps the controller's recovery and stem events (the run log has them too)."""

    def __init__(self, s: Any) -> None:
        self.records: list[tuple[str, float, dict[str, Any]]] = []
        write = s.events.write

        def keep(kind: str, *, t_s: float, **fields: Any) -> None:
            if kind in ("recovered", "stems_dropped", "late", "tracking", "fault"):
                self.records.append((kind, t_s, fields))
            write(kind, t_s=t_s, **fields)

        s.events.write = keep

    def first(self, kind: str) -> float:
        return min(t for k, t, _ in self.records if k == kind)


def run(*, layout_seed: int = 7, actions=(), devices=None, clock=None, timer=ts.never_late,
        camera_faults=()):  # fmt: skip
    layout = ts.row(12, seed=layout_seed)
    cam = None
    if devices is not None:
        from wdopt.runtime.session import open_session
        from wdopt.runtime.sources import SimCamera

        cam = SimCamera(ts.RIG.camera, layout, period_s=ts.TICK_S, scale=ts.SCALE, seed=1)
        s = open_session(ts.RIG, source=cam, devices=devices, clock=clock, timer=timer,
                         options={"frame_scale": ts.SCALE},
                         frame_shape=ts.frame_shape(ts.SCALE))  # fmt: skip
    else:
        s, cam = ts.session(layout, timer=timer)
    for kind, a, b in camera_faults:
        cam.fail(kind, from_s=a, until_s=b)
    watch = Watch(s)
    probe = ts.drive(s, RUN_S, [(t, f(s)) for t, f in actions])
    return s, probe, layout, watch


def check_safe_then_recovered(s, probe, layout, watch, kind: str, *, observed_by: float):
    """The fault was observed by ``observed_by``; a safe command went in that tick (or earlier, for
    another fault it caused) and was in force after the latency; no phase command until the
    recovery; phase commands after it; the stems planned after the recovery passed no closer
    than planned. Returns (observed, recovered) times."""
    seen = [t for k, t, f in watch.records if k == "fault" and f["fault"] == kind and t >= T_F]
    assert seen, [r for r in watch.records if r[0] == "fault"]
    t_obs = seen[0]
    assert t_obs <= observed_by + 1e-9, (t_obs, observed_by)
    m = s.hardware.tines
    safe = [c for c in m.commands if c.command == "safe" and T_F - 1e-9 <= c.t_s <= t_obs + 1e-9]
    assert safe, "no safe command by the tick that observed the fault"
    t_safe = safe[0].t_s
    if kind != "actuator":
        assert ts.effective_at(s, t_obs + m.latency_s) == "safe"
    t_rec = min(t for k, t, f in watch.records if k == "recovered" and t >= t_obs)
    between = [c.command for c in m.commands if t_safe < c.t_s < t_rec]
    assert set(between) <= {"safe"}, between
    after = [c for c in m.commands if c.command == "command" and c.t_s >= t_rec]
    assert after and after[0].t_s <= t_rec + 3 * ts.TICK_S  # re-acquired within three ticks
    # The crops whose whole pass came after the recovery (and a second to settle) as planned.
    passes = ts.passes_by_crop(s, layout, passed_only=True)
    truth = ts.true_clearances(probe, layout)
    window = 0.22 + 0.05
    d_rec = np.interp(t_rec + 1.0, *zip(*[(t, d) for t, d, _ in probe.samples], strict=True))
    later = [i for i, c in enumerate(layout.crops) if c.x_m - window > d_rec and passes[i]]
    assert later, "no crop passed after the recovery: lengthen the run"
    for i in later:
        p = passes[i]
        assert p["planned"] and truth[i] >= p["clearance_m"] - TOL_M, (i, p, truth[i])
    return t_obs, t_rec


def odometry_fault(kind: str, until_s: float):
    def act(s):
        return lambda: s.hardware.odometry.fail(kind, from_s=T_F, until_s=until_s)

    return [(T_F - ts.TICK_S, act)]


@pytest.mark.parametrize(("kind", "until_s", "observed_by"), [
    ("stall", T_F + 1.0, T_F + float(ts.RIG.runtime.odometry_stall_s) + ts.TICK_S),
    # Shorter than the monitor's 5 agreeing readings: the jumped distance is never trusted.
    ("jump", T_F + 0.03, T_F + ts.TICK_S),
    ("backwards", T_F + 0.2, T_F + 2 * ts.TICK_S),
    ("nan", T_F + 0.2, T_F + ts.TICK_S),
])  # fmt: skip
def test_odometry_faults(kind, until_s, observed_by):
    s, probe, layout, watch = run(actions=odometry_fault(kind, until_s))
    t_obs, _ = check_safe_then_recovered(s, probe, layout, watch, "odometry",
                                         observed_by=observed_by)  # fmt: skip
    if kind != "stall":  # a stall shows only after stall_s; the others in the tick they start
        assert t_obs == pytest.approx(T_F)
    assert s.controller.summary()["stems_dropped"] == 0  # the distance came back where it was


# The camera is read every tick; frames are taken at the trigger's distance steps (0.288 m,
# 0.64 s): the first one inside the fault window is at most one step after it opens.
FRAME_STEP_S = 0.6 * 0.48 / ts.SPEED


@pytest.mark.parametrize("kind", ["missing", "corrupt", "black", "late", "duplicate"])
def test_frame_faults(kind):
    until = T_F + FRAME_STEP_S + 0.05
    s, probe, layout, watch = run(camera_faults=[(kind, T_F, until)])
    by = T_F + FRAME_STEP_S + ts.TICK_S
    _, t_rec = check_safe_then_recovered(s, probe, layout, watch, "frame", observed_by=by)
    # After a bad frame a good one is asked for every tick: the recovery comes with the first
    # frame captured after the window (plus the tick the detections need).
    assert t_rec <= until + 2 * ts.TICK_S
    assert s.controller.summary()["faults"]["frame"] >= 1


def test_actuator_that_stops_acknowledging():
    def stop(s):
        return s.hardware.tines.stop_acknowledging

    def resume(s):
        return s.hardware.tines.resume

    s, probe, layout, watch = run(actions=[(T_F, stop), (T_F + 0.3, resume)])
    t_obs, t_rec = check_safe_then_recovered(s, probe, layout, watch, "actuator",
                                             observed_by=T_F + ts.TICK_S)  # fmt: skip
    m = s.hardware.tines
    tries = [c for c in m.commands if c.command == "safe" and t_obs <= c.t_s <= t_rec + 1e-9]
    assert not any(c.ack.acknowledged for c in tries[:-1])  # re-sent while it did not answer
    assert tries[-1].ack.acknowledged and tries[-1].t_s >= T_F + 0.3
    assert ts.effective_at(s, tries[-1].t_s + m.latency_s) == "safe"


class OverrunTimer:
    """A tick timer that makes the tick at ``at_s`` take 50 ms (the deadline is 10 ms)."""

    def __init__(self, at_s: float) -> None:
        self.at_s, self.clock, self.calls = at_s, None, 0

    def __call__(self) -> float:
        if self.clock is not None and abs(self.clock.now_s() - self.at_s) < 1e-9:
            self.calls += 1
            return 0.05 * self.calls
        return 0.0


def test_tick_over_its_deadline():
    from wdopt.runtime.clock import VirtualClock

    clock = VirtualClock()
    timer = OverrunTimer(T_F)
    timer.clock = clock
    devices = devices_for(ts.RIG, clock, 1)
    s, probe, layout, watch = run(devices=devices, clock=clock, timer=timer)
    t_obs, t_rec = check_safe_then_recovered(s, probe, layout, watch, "deadline",
                                             observed_by=T_F + ts.TICK_S)  # fmt: skip
    assert t_rec == pytest.approx(t_obs + ts.TICK_S)  # safe for the one tick


def test_nan_from_the_model():
    saved: dict[str, Any] = {}

    def poison(s):
        def on():
            law = s.controller.law
            good = saved["plan"] = law._plan_fn
            law._plan_fn = lambda x: jax.tree.map(lambda a: a * jnp.nan, good(x))

        return on

    def cure(s):
        def off():
            s.controller.law._plan_fn = saved["plan"]

        return off

    s, probe, layout, watch = run(actions=[(T_F, poison), (T_F + 0.8, cure)])
    # The next plan after the poisoning comes at the latest with the next frame's stems.
    by = T_F + FRAME_STEP_S + 2 * ts.TICK_S
    _, t_rec = check_safe_then_recovered(s, probe, layout, watch, "model", observed_by=by)
    assert T_F + 0.8 <= t_rec <= T_F + 0.8 + 3 * ts.TICK_S  # a plan is tried every tick


def test_speed_outside_the_planned_range():
    from wdopt.runtime.clock import VirtualClock

    clock = VirtualClock()
    devices = devices_for(ts.RIG, clock, 1)
    v = ts.SPEED

    def profile(t: float) -> float:  # the tractor slows to 0.15 m/s for a second
        return 0.15 if T_F <= t < T_F + 1.0 else v

    devices.odometry = SimOdometry(clock, profile, seed=1)
    s, probe, layout, watch = run(devices=devices, clock=clock)
    # The speed is the slope of the last second's distance: it leaves the range (0.24 m/s) after
    # 0.7 s.
    check_safe_then_recovered(s, probe, layout, watch, "speed", observed_by=T_F + 0.8)


class ShiftedOdometry:
    """Odometry whose reading jumps by 0.3 m at ``at_s`` and keeps the offset (an encoder that
    lost counts): the distance's origin moves."""

    def __init__(self, inner: SimOdometry, at_s: float, shift_m: float = 0.3) -> None:
        self.inner, self.at_s, self.shift_m = inner, at_s, shift_m

    def read(self):
        r = self.inner.read()
        if r.t_s < self.at_s:
            return r
        return type(r)(r.t_s, r.distance_m + self.shift_m, r.speed_m_per_s, r.ok, r.fault)

    def true_distance_m(self) -> float:
        return self.inner.true_distance_m()

    def fail(self, *a, **k) -> None:
        self.inner.fail(*a, **k)


def test_odometry_origin_moved_drops_the_stems():
    from wdopt.runtime.clock import VirtualClock

    clock = VirtualClock()
    devices = devices_for(ts.RIG, clock, 1)
    devices.odometry = ShiftedOdometry(devices.odometry, T_F)
    s, _, layout, watch = run(devices=devices, clock=clock)
    summ = s.controller.summary()
    assert summ["stems_dropped"] >= 1 and summ["faults"]["odometry"] >= 1
    t_drop = watch.first("stems_dropped")
    assert T_F < t_drop < T_F + 0.2
    # Stems seen after the restart are in the new origin: true x + 0.3 m, and pass as planned.
    later = [p for p in s.controller.passes if p["x_m"] > 0.3 + ts.SPEED * t_drop + 0.9]
    assert later and all(p["planned"] for p in later)
    truth_x = np.array([c.x_m for c in layout.crops])
    for p in later:
        assert np.min(np.abs(truth_x + 0.3 - p["x_m"])) < 0.005
    assert math.isfinite(summ["clearance_min_m"])
