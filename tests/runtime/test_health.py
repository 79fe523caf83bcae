"""The run loop's input checks: odometry plausibility (on the simulated encoder's own faults) and
frame checks, with recovery."""

import math

import numpy as np
import pytest

from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.devices import OdometryReading
from wdopt.runtime.frames import Frame
from wdopt.runtime.health import RECOVERY_READINGS, FrameMonitor, OdometryMonitor
from wdopt.runtime.sim import SimOdometry

TICK = 0.01
SPEED = 0.45


def _drive(kind: str | None, *, moving: bool = True, seconds: float = 3.0, **fail_kw):
    """Tick a monitor over a simulated encoder with one fault from 1.0 to 1.5 s; the verdicts."""
    clock = VirtualClock()
    odo = SimOdometry.constant(clock, SPEED, seed=3, jitter_rel=0.01)
    if kind is not None:
        odo.fail(kind, from_s=1.0, until_s=1.5, **fail_kw)
    mon = OdometryMonitor(jump_m=0.05, stall_s=0.3, moving=moving)
    out = []
    for _ in range(round(seconds / TICK)):
        out.append((clock.now_s(), mon.check(odo.read())))
        clock.advance(TICK)
    return out, mon


def _fault_span(verdicts):
    bad = [t for t, why in verdicts if why]
    return (min(bad), max(bad)) if bad else None


def test_plausible_odometry_is_trusted_throughout():
    verdicts, mon = _drive(None)
    assert all(why == "" for _, why in verdicts)
    assert mon.epoch == 0


@pytest.mark.parametrize(
    ("kind", "words", "epochs"),
    # A jump that persists is a new origin: trusted again after RECOVERY_READINGS agreeing
    # readings (epoch 1); its end is a jump back (epoch 2).
    [("nan", "odometry fault", 1), ("jump", "jump", 2), ("backwards", "backwards", 1)],
)
def test_each_odometry_fault_is_seen_in_its_first_tick_and_recovers(kind, words, epochs):
    verdicts, mon = _drive(kind, jump_m=0.5)
    first = next((t, why) for t, why in verdicts if why)
    assert first[0] == pytest.approx(1.0, abs=1e-9)
    assert words in first[1]
    _, hi = _fault_span(verdicts)
    # Trusted again a few readings after the fault ends (a jump's end is a jump back: also seen).
    assert 1.5 <= hi <= 1.5 + (RECOVERY_READINGS + 2) * TICK
    assert verdicts[-1][1] == ""
    assert mon.epoch == epochs


def test_a_stall_is_seen_after_the_stall_time_on_a_moving_machine():
    verdicts, _ = _drive("stall")
    lo, _ = _fault_span(verdicts)
    assert "stalled" in dict(verdicts)[lo]
    assert lo == pytest.approx(1.0 + 0.3, abs=1.5 * TICK)
    assert verdicts[-1][1] == ""


def test_a_stop_is_a_stall_only_on_a_machine_that_should_move():
    def run(moving):
        clock = VirtualClock()
        odo = SimOdometry(clock, lambda t: 0.0 if 1.0 <= t < 2.0 else SPEED)
        mon = OdometryMonitor(jump_m=0.05, stall_s=0.3, moving=moving)
        out = []
        for _ in range(300):
            out.append(mon.check(odo.read()))
            clock.advance(TICK)
        return out

    assert all(why == "" for why in run(False))  # a stop-and-go platform stopping
    assert any("stalled" in why for why in run(True))


def test_the_source_verdict_and_non_finite_values_are_faults():
    mon = OdometryMonitor(jump_m=0.05, stall_s=0.3, moving=False)
    assert "link" in mon.check(OdometryReading(0.0, 0.0, 0.0, ok=False, fault="link timeout"))
    mon = OdometryMonitor(jump_m=0.05, stall_s=0.3, moving=False)
    assert "non-finite" in mon.check(OdometryReading(0.0, math.inf, 0.0))


def _img(h=48, w=64, level=90, seed=0):
    rng = np.random.default_rng(seed)
    return np.clip(rng.normal(level, 10, size=(h, w, 3)), 0, 255).astype(np.uint8)


def test_frame_checks_name_what_is_wrong():
    mon = FrameMonitor(max_age_s=0.2, shape=(48, 64))
    assert mon.check(Frame(_img(), 1.0, 1, name="a.png"), 1.05) == ""
    assert "missing" in mon.check(Frame(None, 1.1, 2, fault="missing"), 1.1)
    assert "unreadable" in mon.check(Frame(None, 1.1, 2, fault="unreadable: b.png"), 1.1)
    assert "duplicate" in mon.check(Frame(_img(), 1.0, 1), 1.2)
    assert "corrupt" in mon.check(Frame(np.zeros((48, 64), np.uint8), 1.2, 3), 1.2)
    assert "corrupt" in mon.check(Frame(_img().astype(np.float32), 1.3, 4), 1.3)
    assert "corrupt" in mon.check(Frame(b"\x89PNG", 1.35, 5), 1.35)  # type: ignore[arg-type]
    assert "size 32x48" in mon.check(Frame(_img(48, 32), 1.4, 6), 1.4)
    assert "late (300 ms" in mon.check(Frame(_img(), 1.5, 7), 1.8)
    assert "black" in mon.check(Frame(np.zeros((48, 64, 3), np.uint8), 1.9, 8), 1.9)
    assert "black" in mon.check(Frame(np.full((48, 64, 3), 128, np.uint8), 2.0, 9), 2.0)
    assert mon.check(Frame(_img(seed=1), 2.1, 10), 2.1) == ""
