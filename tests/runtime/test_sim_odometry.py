"""Simulated odometry: speed times time in encoder ticks, seeded jitter, injected faults."""

import math

import pytest

from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.sim import SimOdometry


def test_odometry_distance_is_speed_times_time_in_encoder_ticks():
    c = VirtualClock()
    o = SimOdometry.constant(c, 0.45, tick_m=1e-3)
    c.run_until(10.0037)
    r = o.read()
    assert r.ok and r.t_s == 10.0037 and r.speed_m_per_s == 0.45
    assert r.distance_m == pytest.approx(math.floor(0.45 * 10.0037 / 1e-3) * 1e-3, abs=1e-12)


def _odometry_trace(seed, read_every_s):
    c = VirtualClock()
    o = SimOdometry(c, lambda t: 0.4 + 0.1 * math.sin(t), seed=seed, jitter_rel=0.05)
    while c.now_s() < 20.0:
        c.advance(read_every_s)
        o.read()
    return o.true_distance_m(), o.read()


def test_odometry_is_deterministic_for_a_seed_and_independent_of_read_rate():
    a = _odometry_trace(3, 0.01)
    assert a == _odometry_trace(3, 0.01)
    b = _odometry_trace(3, 0.5)  # same grid samples, summed in other chunks
    assert b[0] == pytest.approx(a[0], abs=1e-9)
    assert _odometry_trace(4, 0.01)[0] != pytest.approx(a[0], abs=1e-6)


@pytest.mark.parametrize("kind", ["stall", "jump", "backwards", "nan"])
def test_odometry_faults(kind):
    c = VirtualClock()
    o = SimOdometry.constant(c, 0.5, tick_m=1e-6)
    o.fail(kind, from_s=2.0, until_s=4.0, jump_m=0.3)
    c.run_until(1.0)
    assert o.read().distance_m == pytest.approx(0.5)
    c.run_until(3.0)
    r = o.read()
    expect = {"stall": (1.0, 0.0), "jump": (1.8, 0.5), "backwards": (0.5, -0.5)}
    if kind == "nan":
        assert not r.ok and math.isnan(r.distance_m) and r.fault
    else:
        assert r.ok and (r.distance_m, r.speed_m_per_s) == pytest.approx(expect[kind], abs=1e-6)
    c.run_until(5.0)
    r = o.read()
    assert r.ok and r.distance_m == pytest.approx(2.5, abs=1e-6)
    with pytest.raises(ValueError, match="kind must be one of"):
        o.fail("melt", from_s=6.0)
