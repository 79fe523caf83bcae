"""Simulated devices: limits hold, records are exact, faults inject, virtual time is cheap.

Everything runs on a VirtualClock; the tests advance it and read the devices.
"""

import math
import time
from pathlib import Path

import numpy as np
import pytest

from wdopt.rigs import load
from wdopt.runtime import devices as proto
from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.interlock import Verdict
from wdopt.runtime.sim import (
    SimDiscs,
    SimGimbal,
    SimHitch,
    SimLaser,
    SimOdometry,
    SimPlatform,
    SimTineMotor,
    devices_for,
)

RIGS = Path(__file__).resolve().parents[2] / "rigs"
RPM = 2 * math.pi / 60


@pytest.fixture(scope="module")
def rigs():
    return {
        n: load(RIGS / f"{n}.toml")
        for n in ("li2015_intrarow", "xiong2017_laser", "zhang2025_corn")
    }


def _tines(clock, **kw):
    args = dict(
        spin_min_rad_per_s=30 * RPM,
        spin_max_rad_per_s=40 * RPM,
        accel_rad_per_s2=2.0,
        safe_spin_rad_per_s=30 * RPM,
        latency_s=0.1,
    )
    return SimTineMotor(clock, **(args | kw))


# -- tine motor ----
def test_tine_spin_step_respects_acceleration_and_latency():
    c = VirtualClock()
    m = _tines(c)
    w0, w1 = 30 * RPM, 40 * RPM
    ack = m.command(w1)
    assert ack.acknowledged and not ack.clipped and ack.value == w1
    dt, spins = 1e-3, []
    for _ in range(1500):
        c.advance(dt)
        spins.append(m.spin_rad_per_s())
    spins = np.array(spins)
    t = dt * np.arange(1, 1501)
    assert np.all(spins[t < 0.1 - 1e-9] == w0)  # latency: nothing before 0.1 s
    assert np.all(np.abs(np.diff(spins)) <= 2.0 * dt + 1e-12)  # acceleration limit
    t_reach = 0.1 + (w1 - w0) / 2.0
    assert np.all(spins[t < t_reach - 2e-3] < w1)
    assert np.all(spins[t > t_reach + 2e-3] == w1)


def test_tine_phase_integrates_actual_spin():
    c = VirtualClock()
    m = _tines(c, latency_s=0.0)
    m.command(40 * RPM)
    dt, spins, turns = 1e-3, [m.spin_rad_per_s()], [m.turns_rad()]
    for _ in range(2000):
        c.advance(dt)
        spins.append(m.spin_rad_per_s())
        turns.append(m.turns_rad())
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (np.array(spins[1:]) + spins[:-1]) * dt)])
    np.testing.assert_allclose(turns, integral, atol=1e-9)
    assert m.phase_rad() == pytest.approx(turns[-1] % (2 * math.pi))


def test_tine_command_is_clipped_to_the_range_and_safe_returns_to_safe_spin():
    c = VirtualClock()
    m = _tines(c, latency_s=0.0)
    hi = m.command(100.0)
    lo = m.command(0.1)
    assert hi.clipped and hi.value == 40 * RPM and lo.clipped and lo.value == 30 * RPM
    m.command(40 * RPM)
    c.advance(2.0)
    assert m.spin_rad_per_s() == 40 * RPM
    assert m.safe().acknowledged
    c.advance(2.0)
    assert m.spin_rad_per_s() == 30 * RPM
    assert not m.command(math.nan).acknowledged


def test_tine_phase_command_is_followed_within_the_limits():
    c = VirtualClock()
    m = _tines(c, latency_s=0.0)
    w = 35 * RPM
    m.command(w, phase_rad=1.0)
    for _ in range(8000):  # 8 s at 1 ms: the spin never leaves the range or its acceleration
        w_before = m.spin_rad_per_s()
        c.advance(1e-3)
        assert 30 * RPM <= m.spin_rad_per_s() <= 40 * RPM
        assert abs(m.spin_rad_per_s() - w_before) <= 2.0e-3 + 1e-12
    want = (1.0 + w * c.now_s()) % (2 * math.pi)
    err = (m.phase_rad() - want + math.pi) % (2 * math.pi) - math.pi
    assert abs(err) < 1e-6 and m.spin_rad_per_s() == w


# -- gimbal ----
def test_gimbal_angles_on_the_step_lattice_and_settle_after_delta_over_speed():
    c = VirtualClock()
    step, speed = math.radians(0.088), math.radians(330.0)
    g = SimGimbal(c, step_rad=step, speed_rad_per_s=speed, settle_s=0.02, latency_s=0.01)
    ack = g.command(0.3, -0.1234)
    q = ack.value
    assert ack.acknowledged and q is not None
    for a in q:
        assert a / step == pytest.approx(round(a / step), abs=1e-9)
    assert abs(q[0] - 0.3) <= step / 2 and abs(q[1] + 0.1234) <= step / 2
    t_settle = 0.01 + max(abs(q[0]), abs(q[1])) / speed + 0.02
    while c.now_s() < t_settle - 1e-3:
        for a in g.angles_rad():
            assert a / step == pytest.approx(round(a / step), abs=1e-9)
        assert not g.is_settled()
        c.advance(5e-4)
    c.run_until(t_settle + 1e-9)
    assert g.is_settled() and g.angles_rad() == pytest.approx(q, abs=1e-12)


def test_gimbal_clips_to_its_range_and_goes_safe():
    c = VirtualClock()
    g = SimGimbal(c, step_rad=0.01, speed_rad_per_s=1.0, angle_max_rad=0.5)
    ack = g.command(2.0, 0.0)
    assert ack.clipped and ack.value[0] <= 0.5
    c.advance(1.0)
    g.safe()
    c.advance(1.0)
    assert g.is_settled() and g.angles_rad() == (0.0, 0.0)


# -- discs, hitch ----
def test_discs_move_the_short_way_at_the_spin_limit():
    c = VirtualClock()
    d = SimDiscs(c, units=3, spin_max_rad_per_s=2.0, latency_s=0.1)
    assert d.command_phase(1, -0.5).value == pytest.approx(2 * math.pi - 0.5)
    assert not d.command_phase(3, 0.0).acknowledged
    c.run_until(0.1 + 0.5 / 2.0 - 1e-3)
    assert d.phase_rad(1) > 2 * math.pi - 0.5 and d.phase_rad(0) == 0.0
    c.run_until(0.1 + 0.5 / 2.0 + 1e-9)
    assert d.phase_rad(1) == pytest.approx(2 * math.pi - 0.5)


def test_hitch_speed_limit_and_travel_range():
    c = VirtualClock()
    h = SimHitch(c, speed_max_m_per_s=0.05, travel_min_m=-0.25, travel_max_m=0.25)
    ack = h.command(0.4)
    assert ack.clipped and ack.value == 0.25
    c.advance(1.0)
    assert h.position_m() == pytest.approx(0.05)
    c.advance(10.0)
    assert h.position_m() == 0.25


# -- laser, platform ----
def test_laser_is_refused_and_counted_unless_the_interlock_allows():
    c = VirtualClock()
    allow = {"ok": False}
    laser = SimLaser(c, interlock=lambda: Verdict(allow["ok"], "" if allow["ok"] else "no"))
    assert laser.on().refused == "no" and not laser.is_on() and laser.refused == 1
    allow["ok"] = True
    c.run_until(1.0)
    assert laser.on().acknowledged and laser.is_on()
    c.run_until(1.64)
    laser.off()
    c.run_until(3.0)
    laser.on()
    c.run_until(3.5)
    laser.safe()
    assert laser.intervals == [(1.0, 1.64), (3.0, 3.5)] and not laser.is_on()
    assert laser.on_time_s() == pytest.approx(1.14)
    assert laser.refusals == [(0.0, "no")]


def test_platform_step_takes_its_time_and_refuses_while_moving():
    c = VirtualClock()
    p = SimPlatform(c, step_m=0.214, step_time_s=1.56)
    assert p.is_stopped() and p.step().acknowledged
    c.advance(0.78)
    assert not p.is_stopped() and p.position_m() == pytest.approx(0.107)
    assert p.step().refused == "platform moving"
    c.advance(0.78 + 1e-9)
    assert p.is_stopped() and p.position_m() == pytest.approx(0.214)
    p.step(0.1)
    c.advance(0.3)
    p.safe()
    x = p.position_m()
    c.advance(5.0)
    assert p.is_stopped() and p.position_m() == x


# -- records and acknowledgements ----
def test_records_are_exact():
    c = VirtualClock()
    h = SimHitch(c, speed_max_m_per_s=0.05, travel_min_m=-0.25, travel_max_m=0.25, latency_s=0.1)
    c.run_until(0.25)
    h.command(0.1)
    c.run_until(0.5)
    h.stop_acknowledging()
    h.command(-0.1)
    h.resume()
    h.safe()
    rec = [(r.t_s, r.command, r.args, r.ack.acknowledged) for r in h.commands]
    assert rec == [
        (0.25, "command", (0.1,), True),
        (0.5, "command", (-0.1,), False),
        (0.5, "safe", (), True),
    ]


def _actuators(c):
    return [
        (_tines(c, latency_s=0.0), lambda a: a.command(40 * RPM), lambda a: a.spin_rad_per_s()),
        (
            SimDiscs(c, units=2, spin_max_rad_per_s=5.0),
            lambda a: a.command_phase(0, 1.0),
            lambda a: a.phase_rad(0),
        ),
        (
            SimHitch(c, speed_max_m_per_s=0.1, travel_min_m=-1, travel_max_m=1),
            lambda a: a.command(0.5),
            lambda a: a.position_m(),
        ),
        (
            SimGimbal(c, step_rad=0.01, speed_rad_per_s=1.0),
            lambda a: a.command(0.5, 0.2),
            lambda a: a.angles_rad(),
        ),
        (SimLaser(c, interlock=lambda: Verdict(True)), lambda a: a.on(), lambda a: a.is_on()),
        (SimPlatform(c, step_m=0.2, step_time_s=1.0), lambda a: a.step(), lambda a: a.position_m()),
    ]


@pytest.mark.parametrize("i", range(6))
def test_an_actuator_that_stops_acknowledging_keeps_its_state(i):
    c = VirtualClock()
    dev, cmd, state = _actuators(c)[i]
    assert isinstance(dev, proto.Actuator)
    dev.stop_acknowledging()
    before = state(dev)
    assert not cmd(dev).acknowledged and not dev.safe().acknowledged
    c.advance(3.0)
    assert state(dev) == before
    dev.resume()
    assert cmd(dev).acknowledged
    c.advance(3.0)
    assert state(dev) != before


def test_simulated_devices_satisfy_the_protocols():
    c = VirtualClock()
    tines, discs, hitch, gimbal, laser, platform = (a for a, _, _ in _actuators(c))
    assert isinstance(tines, proto.TineMotor) and isinstance(discs, proto.DiscBlades)
    assert isinstance(hitch, proto.HitchShift) and isinstance(gimbal, proto.Gimbal2)
    assert isinstance(laser, proto.Laser) and isinstance(platform, proto.Platform)
    assert isinstance(SimOdometry.constant(c, 1.0), proto.Odometry)


# -- rigs ----
def test_devices_for_follows_the_rig_data(rigs):
    c = VirtualClock()
    li = devices_for(rigs["li2015_intrarow"], c)
    assert li.discs is not None and li.discs.units == 3 and li.hitch is not None
    assert li.tines is None and li.gimbals == () and li.lasers == () and li.platform is None
    assert li.discs.latency_s == pytest.approx(0.1)
    xi = devices_for(rigs["xiong2017_laser"], c)
    assert len(xi.gimbals) == 2 and len(xi.lasers) == 2 and xi.platform is not None
    assert xi.tines is None and xi.discs is None and xi.hitch is None
    assert xi.gimbals[0].step == pytest.approx(math.radians(0.088))
    assert xi.gimbals[0].speed == pytest.approx(math.radians(330.0))
    assert xi.platform.step_m == pytest.approx(0.214) and xi.platform.step_time_s == 1.56
    zh = devices_for(rigs["zhang2025_corn"], c)
    assert zh.tines is not None and zh.discs is None and zh.gimbals == () and zh.platform is None
    assert (zh.tines.spin_min, zh.tines.spin_max) == pytest.approx((30 * RPM, 40 * RPM))
    assert zh.tines.safe_spin == zh.tines.spin_min


def test_a_rig_laser_fires_only_settled_in_reach_and_stopped(rigs):
    c = VirtualClock()
    d = devices_for(rigs["xiong2017_laser"], c)
    g, laser, p = d.gimbals[0], d.lasers[0], d.platform
    g.command(0.2, 0.1)  # left gimbal: alpha 0.2 rad -> y = 0.15 + 0.32 tan 0.2 = 0.215 m, inside
    assert laser.on().refused and laser.refused == 1  # moving to the target
    c.advance(0.1)
    assert g.is_settled() and laser.on().acknowledged
    laser.off()
    p.step()
    assert laser.on().refused == "platform moving"
    c.advance(2.0)
    g.command(0.9, 0.0)  # y = 0.15 + 0.32 tan 0.9 = 0.55 m: outside the 0..0.3 m area
    c.advance(1.0)
    assert g.is_settled() and "coverage" in laser.on().refused
    c.advance(1.0)
    assert d.odometry.read().distance_m == pytest.approx(0.214, abs=1e-3)


def _zhang_minute(rig, seed):
    c = VirtualClock()
    d = devices_for(rig, c, seed=seed)
    spin = d.tines.spin_min
    for k in range(6000):  # 100 Hz ticks for 60 s
        c.advance(0.01)
        r = d.odometry.read()
        if k % 50 == 0:  # every 0.5 s: a new spin within the range
            spin = d.tines.spin_min + (d.tines.spin_max - d.tines.spin_min) * ((k // 50) % 3) / 2
            d.tines.command(spin, phase_rad=r.distance_m)
        d.tines.spin_rad_per_s()
    return r, d.tines.turns_rad(), [(x.t_s, x.args) for x in d.tines.commands]


def _xiong_minute(rig):
    c = VirtualClock()
    d = devices_for(rig, c)
    while c.now_s() < 60.0:
        for g, laser in zip(d.gimbals, d.lasers, strict=True):
            g.command(0.1, 0.05)
            while not g.is_settled():
                c.advance(0.002)
            laser.on()
            c.advance(0.64)
            laser.off()
            g.command(0.2, -0.05)
        d.platform.step()
        while not d.platform.is_stopped():
            c.advance(0.01)
    return d.odometry.read(), [list(las.intervals) for las in d.lasers]


def test_a_simulated_minute_is_fast_and_deterministic(rigs):
    t0 = time.perf_counter()
    a = _zhang_minute(rigs["zhang2025_corn"], seed=1)
    wall_zhang = time.perf_counter() - t0
    assert wall_zhang < 1.0, f"a simulated minute of the tine motor took {wall_zhang:.3f} s"
    assert a == _zhang_minute(rigs["zhang2025_corn"], seed=1)
    assert a[0].distance_m == pytest.approx(0.45 * 60.0, rel=0.01)
    assert a[0] != _zhang_minute(rigs["zhang2025_corn"], seed=2)[0]
    t0 = time.perf_counter()
    x = _xiong_minute(rigs["xiong2017_laser"])
    wall_xiong = time.perf_counter() - t0
    assert wall_xiong < 1.0, f"a simulated minute of the laser rig took {wall_xiong:.3f} s"
    assert x == _xiong_minute(rigs["xiong2017_laser"])
    assert all(b - a == pytest.approx(0.64) for ivs in x[1] for a, b in ivs)
    print(f"simulated minute: zhang {wall_zhang * 1e3:.0f} ms, xiong {wall_xiong * 1e3:.0f} ms")
