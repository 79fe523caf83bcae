"""Virtual and monotonic clocks: time only moves forward, and only when told (virtual)."""

import itertools
import math

import pytest

from wdopt.runtime.clock import Clock, MonotonicClock, VirtualClock


def test_virtual_clock_moves_only_when_told():
    c = VirtualClock(2.0)
    assert c.now_s() == 2.0 and c.now_s() == 2.0
    assert c.advance(0.5) == 2.5
    assert c.advance(0.0) == 2.5
    assert c.run_until(10.0) == 10.0
    assert c.run_until(10.0) == 10.0
    assert c.now_s() == 10.0


@pytest.mark.parametrize("dt", [-1e-9, -1.0, math.nan, math.inf])
def test_virtual_clock_rejects_a_step_backwards_or_not_finite(dt):
    c = VirtualClock(1.0)
    with pytest.raises(ValueError, match="never goes backwards"):
        c.advance(dt)
    assert c.now_s() == 1.0


def test_virtual_clock_run_until_the_past_is_rejected():
    c = VirtualClock(5.0)
    with pytest.raises(ValueError, match=r"t_s must be finite and >= now \(5.0 s\)"):
        c.run_until(4.999)
    with pytest.raises(ValueError):
        VirtualClock(math.nan)


def test_monotonic_clock_never_decreases_and_both_are_clocks():
    m = MonotonicClock()
    samples = [m.now_s() for _ in range(100)]
    assert all(b >= a for a, b in itertools.pairwise(samples))
    assert isinstance(m, Clock) and isinstance(VirtualClock(), Clock)
