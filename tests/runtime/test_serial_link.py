"""The host link end to end through a real pseudo-terminal pair against the emulated device.

Periods are shortened for tests (heartbeat 40 ms, watchdog 200 ms: the same 5 missed heartbeats
as the defaults of 50 and 250 ms) so that the file runs in a few seconds of wall time.
"""

import os
import time
from collections.abc import Callable

import pytest

from wdopt.runtime.serial import (
    Acked,
    EmulatedDevice,
    Faults,
    LineRejected,
    LinkEvent,
    Nakked,
    SafeEntered,
    SeqRejected,
    SerialLink,
    StateReport,
    Unacknowledged,
    encode,
)

HB = 0.04
WATCHDOG = 0.2
SAFE = {"laser": 0.0, "disc0": 0.0, "shift": 0.0}


@pytest.fixture
def dev():
    with EmulatedDevice(dict(SAFE), watchdog_s=WATCHDOG, faults=Faults(seed=1)) as d:
        yield d


@pytest.fixture
def link(dev):
    with SerialLink(dev.port, ack_timeout_s=0.05, retries=3, heartbeat_period_s=HB) as lk:
        yield lk


def pump(
    link: SerialLink,
    until: Callable[[list[LinkEvent]], bool] = lambda ev: False,
    timeout_s: float = 1.0,
) -> list[LinkEvent]:
    """Poll the link every millisecond until ``until(events)`` or the timeout; the events."""
    events: list[LinkEvent] = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        events += link.poll()
        if until(events):
            break
        time.sleep(0.001)
    return events


def outcome(link: SerialLink, seq: int, timeout_s: float = 1.0) -> tuple[LinkEvent, list]:
    """The Acked, Nakked or Unacknowledged event of ``seq``, and every event seen meanwhile."""

    def done(ev):
        return any(isinstance(e, Acked | Nakked | Unacknowledged) and e.seq == seq for e in ev)

    events = pump(link, done, timeout_s)
    hit = [e for e in events if isinstance(e, Acked | Nakked | Unacknowledged) and e.seq == seq]
    assert hit, f"no outcome for seq {seq}: {events}"
    return hit[0], events


def armed(link: SerialLink) -> None:
    ev, _ = outcome(link, link.arm())
    assert isinstance(ev, Acked)
    assert link.device_mode == "RUN"


def test_commands_are_acked_and_applied(dev, link):
    ev, _ = outcome(link, link.command("laser", 1.0))
    assert isinstance(ev, Nakked) and ev.reason == "safe"  # the device starts safe
    armed(link)
    for name, value in [("laser", 1.0), ("disc0", 37.5), ("shift", -0.02)]:
        ev, _ = outcome(link, link.command(name, value))
        assert isinstance(ev, Acked) and ev.kind == "CMD" and ev.tries == 1
    assert dev.snapshot().setpoints == {"laser": 1.0, "disc0": 37.5, "shift": -0.02}
    ev, _ = outcome(link, link.command("nozzle", 1.0))
    assert isinstance(ev, Nakked) and ev.reason == "actuator"
    ev, _ = outcome(link, link.command("disc0", float("nan")))
    assert isinstance(ev, Nakked) and ev.reason == "value"
    ev, _ = outcome(link, link.request_state())
    assert isinstance(ev, Acked)
    pump(link, lambda _: link.last_state is not None)
    assert link.last_state == StateReport("RUN", {"laser": 1.0, "disc0": 37.5, "shift": -0.02})
    pump(link, lambda _: link.state == "up")
    assert link.state == "up"
    assert link.stats.corrupt == link.stats.seq_rejected == link.stats.unacknowledged == 0


def test_a_dropped_command_is_resent_and_acked(dev, link):
    armed(link)
    dev.set_faults(drop_next_rx=1, only_kind="CMD")
    ev, _ = outcome(link, link.command("disc0", 10.0))
    assert isinstance(ev, Acked) and ev.tries == 2
    assert link.stats.resent == 1
    assert dev.snapshot().setpoints["disc0"] == 10.0


def test_a_lost_ack_is_resent_and_the_command_applied_once(dev, link):
    armed(link)
    applied = dev.snapshot().applied
    dev.set_faults(drop_next_tx=1, only_kind="ACK")
    ev, _ = outcome(link, link.command("disc0", 11.0))
    assert isinstance(ev, Acked) and ev.tries == 2
    assert dev.snapshot().applied == applied + 1


def test_a_corrupted_line_is_counted_and_rejected(dev, link):
    armed(link)
    dev.set_faults(corrupt_next_tx=1, only_kind="ACK")
    ev, events = outcome(link, link.command("shift", 0.01))
    assert isinstance(ev, Acked) and ev.tries == 2  # the corrupt ACK was not taken
    rejected = [e for e in events if isinstance(e, LineRejected)]
    assert len(rejected) == 1 and link.stats.corrupt == 1
    assert rejected[0].error.code in ("bad_checksum", "truncated", "malformed", "non_ascii")
    assert link.state == "degraded"  # a fault in the last 5 periods
    pump(link, lambda _: link.state == "up", timeout_s=1.0)
    assert link.state == "up"


def test_replayed_out_of_order_and_duplicate_seqs_are_rejected(dev, link):
    armed(link)
    pump(link, timeout_s=3 * HB)
    # a replay of the device's first line, an ACK of seq 0
    dev.inject(encode(0, "ACK", ("0",)))
    events = pump(link, lambda ev: any(isinstance(e, SeqRejected) for e in ev))
    rej = [e for e in events if isinstance(e, SeqRejected)]
    assert rej and rej[0].seq == 0 and rej[0].why == "old"
    # out of order: one seq behind the last accepted
    last = rej[0].last_seq
    dev.inject(encode((last - 1) % 65536, "HB", ("RUN",)))
    events = pump(link, lambda ev: any(isinstance(e, SeqRejected) for e in ev))
    assert any(isinstance(e, SeqRejected) and e.why == "old" for e in events)
    # a duplicate sent by the device
    dev.set_faults(duplicate_next_tx=1, only_kind="ACK")
    ev, events = outcome(link, link.command("disc0", 3.0))
    assert isinstance(ev, Acked)
    events += pump(link, lambda ev: any(isinstance(e, SeqRejected) for e in ev), timeout_s=0.2)
    assert any(isinstance(e, SeqRejected) and e.why == "duplicate" for e in events)
    assert link.stats.seq_rejected == 3
    assert link.stats.stale_acks == 0  # the duplicate never reached the ACK logic


def test_heartbeat_stops_device_goes_safe_within_watchdog_plus_one_period(dev, link):
    armed(link)
    for name, value in [("laser", 1.0), ("disc0", 40.0)]:
        assert isinstance(outcome(link, link.command(name, value))[0], Acked)
    time.sleep(WATCHDOG + 3 * HB)  # the host hangs: no poll, no heartbeat
    snap = dev.snapshot()
    assert snap.mode == "SAFE"
    assert snap.setpoints == SAFE  # laser off, every actuator at its safe value
    assert snap.last_rx_s is not None and snap.safe_since_s is not None
    assert snap.safe_since_s - snap.last_rx_s <= WATCHDOG + HB
    # the host hears of it, and the device stays safe until armed
    events = pump(link, lambda ev: any(isinstance(e, SafeEntered) for e in ev))
    assert SafeEntered("watchdog") in events and link.device_mode == "SAFE"
    ev, _ = outcome(link, link.command("laser", 1.0))
    assert isinstance(ev, Nakked) and ev.reason == "safe"
    pump(link, timeout_s=3 * HB)
    assert dev.snapshot().mode == "SAFE"  # heartbeats alone do not leave the safe state
    armed(link)
    assert isinstance(outcome(link, link.command("laser", 1.0))[0], Acked)


def test_link_cut_and_restored_reports_down_then_up(dev, link):
    armed(link)
    pump(link, lambda _: link.state == "up")
    assert link.state == "up"
    dev.cut()
    t0 = time.monotonic()
    ev, _ = outcome(link, link.command("disc0", 5.0))
    assert isinstance(ev, Unacknowledged) and ev.tries == 4  # 1 + 3 retries
    pump(link, lambda _: link.state == "down")
    assert link.state == "down"
    assert time.monotonic() - t0 <= 5 * HB + 0.2
    assert link.stats.unacknowledged == 1
    dev.restore()
    pump(link, lambda _: link.state == "up")
    assert link.state == "up"
    assert link.device_mode == "SAFE"  # its watchdog fired while the line was cut
    assert dev.snapshot().setpoints == SAFE
    armed(link)
    assert isinstance(outcome(link, link.command("disc0", 5.0))[0], Acked)


def test_every_command_gets_exactly_one_outcome_under_random_faults():
    faults = Faults(drop_rx=0.1, drop_tx=0.1, corrupt_tx=0.1, duplicate_tx=0.1, seed=7)
    with (
        EmulatedDevice(dict(SAFE), watchdog_s=0.5, faults=faults) as dev,
        SerialLink(dev.port, ack_timeout_s=0.03, retries=5, heartbeat_period_s=HB) as link,
    ):
        while not isinstance(outcome(link, link.arm())[0], Acked):
            pass
        seqs = {link.command("disc0", float(i)): float(i) for i in range(20)}
        events = pump(link, lambda _: not link.pending, timeout_s=2.0)
        done = [e for e in events if isinstance(e, Acked | Nakked | Unacknowledged)]
        assert sorted(e.seq for e in done if e.seq in seqs) == sorted(seqs)  # one outcome each
        acked = [e.seq for e in done if isinstance(e, Acked) and e.seq in seqs]
        assert len(acked) >= 10
        # a refused command was refused for its seq: a newer one had been applied before it came
        assert all(e.reason == "seq" for e in done if isinstance(e, Nakked))
        assert link.stats.corrupt > 0 and link.stats.seq_rejected > 0
        snap = dev.snapshot()
        assert snap.mode == "RUN"
        assert snap.setpoints["disc0"] == seqs[max(acked)]  # never an older command after a newer


def test_device_never_applies_a_replayed_host_line(dev, link):
    armed(link)
    s1 = link.command("disc0", 1.0)
    assert isinstance(outcome(link, s1)[0], Acked)
    assert isinstance(outcome(link, link.command("disc0", 2.0))[0], Acked)
    applied, rejected = dev.snapshot().applied, dev.snapshot().seq_rejected
    forger = os.open(dev.port, os.O_WRONLY | os.O_NOCTTY)
    try:
        os.write(forger, encode(s1, "CMD", ("disc0", "9.0")))  # seq already answered
        os.write(forger, encode((s1 - 200) % 65536, "CMD", ("disc0", "9.0")))  # long gone
        os.write(forger, encode((s1 - 200) % 65536, "HB"))
        pump(link, lambda _: link.stats.stale_acks == 1)
        pump(link, lambda _: dev.snapshot().seq_rejected == rejected + 2)
    finally:
        os.close(forger)
    snap = dev.snapshot()
    assert link.stats.stale_acks == 1  # s1 was answered again, as the first time
    assert snap.seq_rejected == rejected + 2
    assert snap.applied == applied and snap.setpoints["disc0"] == 2.0


def test_a_late_ack_is_taken_after_a_resend(dev, link):
    armed(link)
    dev.set_faults(delay_tx_s=0.08)  # longer than the 50 ms ack timeout
    ev, _ = outcome(link, link.command("disc0", 4.0))
    assert isinstance(ev, Acked) and ev.tries >= 2 and ev.latency_s >= 0.08
    pump(link, lambda _: link.stats.stale_acks >= 1)
    assert link.stats.stale_acks >= 1  # the resend's ACK came for a seq no longer pending
    assert dev.snapshot().setpoints["disc0"] == 4.0 and link.stats.unacknowledged == 0
