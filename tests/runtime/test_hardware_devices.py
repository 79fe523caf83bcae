"""Hardware devices end to end: a real pseudo-terminal pair against the emulated microcontroller.

Periods are shortened as in test_serial_link.py (heartbeat 40 ms, watchdog 200 ms: the defaults'
5 missed heartbeats) so the file runs in a few seconds. The emulated device is made with the
rig's ``safe_setpoints``, as a real one would be flashed with them.
"""

import contextlib
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from wdopt.rigs import load
from wdopt.runtime.clock import MonotonicClock, VirtualClock
from wdopt.runtime.hardware import (
    LINK_LOST,
    PHASE_FREE,
    HardwareDevices,
    SerialBus,
    hardware_devices_for,
    safe_setpoints,
)
from wdopt.runtime.interlock import Verdict
from wdopt.runtime.serial import (
    Booted,
    EmulatedDevice,
    Faults,
    SafeEntered,
    SeqRejected,
    SerialLink,
    StateReport,
    encode,
)
from wdopt.runtime.sim import devices_for, quantise_angles

RIGS = Path(__file__).resolve().parents[2] / "rigs"
HB = 0.04
WATCHDOG = 0.2
RPM = 2 * math.pi / 60


@pytest.fixture(scope="module")
def rigs():
    return {
        n: load(RIGS / f"{n}.toml")
        for n in ("li2015_intrarow", "xiong2017_laser", "zhang2025_corn")
    }


@contextlib.contextmanager
def machine(rig, **emulator) -> Iterator[tuple[EmulatedDevice, HardwareDevices]]:
    """The rig's hardware devices over a pty to an emulated microcontroller."""
    with EmulatedDevice(
        safe_setpoints(rig), watchdog_s=WATCHDOG, faults=Faults(seed=3), **emulator
    ) as dev:
        link = SerialLink(
            dev.port, clock=MonotonicClock(), ack_timeout_s=0.03, retries=3, heartbeat_period_s=HB
        )
        devs = hardware_devices_for(rig, link)
        try:
            yield dev, devs
        finally:
            devs.close()


def pump(
    devs: HardwareDevices, until: Callable[[list], bool] = lambda ev: False, timeout_s=1.0
) -> list:
    """Poll the devices every millisecond until ``until(events)`` or the timeout; the events."""
    events: list = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        events += devs.poll()
        if until(events):
            break
        time.sleep(0.001)
    return events


def armed(devs: HardwareDevices) -> None:
    # On a loaded machine (pytest -n 2) a stalled test process can let the emulated watchdog trip
    # right after the ARM: arm again, as a host does, up to three times.
    for _ in range(3):
        devs.arm()
        pump(devs, lambda _: devs.bus.link.device_mode == "RUN" and devs.link_ok(), 2.0)
        if devs.bus.link.device_mode == "RUN" and devs.link_ok():
            break
    assert devs.bus.link.device_mode == "RUN" and devs.link_ok()


def confirmed(devs: HardwareDevices, *names: str, timeout_s=1.0) -> None:
    b = devs.bus
    pump(devs, lambda _: all(b.is_confirmed(n) for n in names), timeout_s)
    assert all(b.is_confirmed(n) for n in names), {n: b.fault(n) for n in names}


# -- rig data --------------------------------------------------------------------------------
def test_safe_setpoints_are_the_channels_and_the_sim_devices_safe_states(rigs):
    for rig in rigs.values():
        devs = hardware_devices_for(rig, "loop://", VirtualClock())
        safe = safe_setpoints(rig)
        assert devs.bus.safe_setpoints() == safe
        sim = devices_for(rig, VirtualClock())
        assert len(devs.actuators()) == len(sim.actuators())
        for i, g in enumerate(sim.gimbals):
            assert (safe[f"gimbal{i}_alpha"], safe[f"gimbal{i}_theta"]) == g.safe_angles
        devs.close()
    li, zhang = safe_setpoints(rigs["li2015_intrarow"]), safe_setpoints(rigs["zhang2025_corn"])
    assert li == {
        f"disc{i}_{k}": v for i in range(3) for k, v in [("phase", 0.0), ("lift", 1.0)]
    } | {"hitch": 0.0}
    assert zhang == {"tine_spin": pytest.approx(30 * RPM), "tine_phase": PHASE_FREE}
    xiong = safe_setpoints(rigs["xiong2017_laser"])
    assert xiong["laser0"] == xiong["laser1"] == xiong["platform_step"] == 0.0


def test_clipping_and_quantisation_equal_the_sim_devices(rigs):
    c = VirtualClock()
    for rig in rigs.values():
        hw, sim = hardware_devices_for(rig, "loop://", c), devices_for(rig, c)
        for a, t in [(0.1234567, -0.0501), (2.0, -3.0), (0.00077, 1e-9), (-1.5707, 0.3)]:
            for h, s in zip(hw.gimbals, sim.gimbals, strict=True):
                ha, sa = h.command(a, t), s.command(a, t)
                assert (ha.value, ha.clipped) == (sa.value, sa.clipped)
        for x in [0.1, -0.3, 1.0, 0.2499]:
            if hw.hitch is not None:
                ha, sa = hw.hitch.command(x), sim.hitch.command(x)
                assert (ha.value, ha.clipped) == (sa.value, sa.clipped)
        for w in [1.0, 3.5, 10.0]:
            if hw.tines is not None:
                ha, sa = hw.tines.command(w, 1.0), sim.tines.command(w, 1.0)
                assert (ha.value, ha.clipped) == (sa.value, sa.clipped)
        for p in [7.0, -1.0, 3.0]:
            if hw.discs is not None:
                ha, sa = hw.discs.command_phase(1, p), sim.discs.command_phase(1, p)
                assert (ha.value, ha.clipped) == (sa.value, sa.clipped)
        if hw.discs is not None:
            assert hw.discs.command_phase(5, 1.0).refused == sim.discs.command_phase(5, 1.0).refused
        if hw.hitch is not None:
            assert hw.hitch.command(math.nan).refused == "non-finite command"
        hw.close()


# -- commands reach the microcontroller ------------------------------------------------------
def test_discs_and_hitch_reach_the_setpoints_and_the_estimate_follows(rigs):
    rig = rigs["li2015_intrarow"]
    with machine(rig) as (dev, devs):
        assert not devs.discs.command_phase(0, 1.0).acknowledged  # the device starts safe
        armed(devs)
        assert devs.discs.is_lifted(0)  # disc_safe = "lift"
        assert devs.discs.command_phase(0, 7.0).value == pytest.approx(7.0 - 2 * math.pi)
        assert devs.discs.lift(0, False).acknowledged
        ack = devs.hitch.command(0.3)
        assert ack.acknowledged and ack.clipped and ack.value == 0.25
        confirmed(devs, "disc0_phase", "disc0_lift", "hitch")
        t_ack = time.monotonic()
        sp = dev.snapshot().setpoints
        assert sp["disc0_phase"] == pytest.approx(7.0 - 2 * math.pi)
        assert sp["disc0_lift"] == 0.0 and sp["hitch"] == 0.25 and sp["disc1_lift"] == 1.0
        assert devs.discs.is_lifted(0)  # the twin's 100 ms actuation latency
        pump(devs, timeout_s=0.3)
        elapsed = time.monotonic() - t_ack
        assert not devs.discs.is_lifted(0) and devs.discs.is_lifted(1)
        # 50 mm/s after the 100 ms latency: the estimate is open loop, from the ACK's arrival
        x = devs.hitch.position_m()
        assert 0.05 * (elapsed - 0.1 - 0.01) <= x <= 0.05 * (elapsed - 0.1 + 0.01)
        assert devs.bus.stats.sent == 4  # 1 refused while safe + 3
        devs.hitch.command(0.25)  # the device holds it: not sent again
        assert devs.bus.stats.skipped == 1 and devs.bus.stats.sent == 4


def test_tine_spin_and_phase_reach_the_setpoints(rigs):
    with machine(rigs["zhang2025_corn"]) as (dev, devs):
        armed(devs)
        t = devs.tines
        ack = t.command(10.0, phase_rad=7.0)
        assert ack.acknowledged and ack.clipped and ack.value == pytest.approx(40 * RPM)
        confirmed(devs, "tine_spin", "tine_phase")
        sp = dev.snapshot().setpoints
        assert sp["tine_spin"] == pytest.approx(40 * RPM)
        assert sp["tine_phase"] == pytest.approx(7.0 - 2 * math.pi)
        pump(devs, timeout_s=0.2)
        w = t.spin_rad_per_s()
        assert 30 * RPM < w <= 30 * RPM + 2.0 * 0.25  # ramps at 2 rad/s^2 from the safe spin
        t.command(3.5)  # no phase: the loop is freed
        confirmed(devs, "tine_spin", "tine_phase")
        assert dev.snapshot().setpoints["tine_phase"] == PHASE_FREE
        assert t.safe().value == pytest.approx(30 * RPM)


def test_gimbal_settles_after_the_move_and_the_laser_fires_then(rigs):
    rig = rigs["xiong2017_laser"]
    with machine(rig, platform_speed_m_per_s=0.137) as (dev, devs):
        armed(devs)
        pump(devs, lambda _: devs.platform.is_stopped())  # the first encoder readings
        g, laser = devs.gimbals[0], devs.lasers[0]
        ack = g.command(0.2, 0.1)
        t0 = time.monotonic()
        e = g.estimate
        assert ack.acknowledged
        assert (
            ack.value == quantise_angles((0.2, 0.1), step_rad=e.step, angle_max_rad=e.angle_max)[0]
        )
        assert (
            not g.is_settled()
            and laser.on().refused == "gimbal not settled on the commanded angles"
        )
        pump(devs, lambda _: g.is_settled())
        took = time.monotonic() - t0
        assert took >= 0.2 / e.speed + rig.runtime.gimbal_settle_s
        sp = dev.snapshot().setpoints
        assert (sp["gimbal0_alpha"], sp["gimbal0_theta"]) == ack.value == g.target_rad()
        assert g.angles_rad() == ack.value and g.aim_in_reach()
        assert devs.platform.is_stopped()
        assert laser.on().acknowledged and laser.is_on()  # sent, in flight
        confirmed(devs, "laser0")
        assert dev.snapshot().setpoints["laser0"] == 1.0
        laser.off()
        confirmed(devs, "laser0")
        assert not laser.is_on() and dev.snapshot().setpoints["laser0"] == 0.0


def test_platform_steps_and_reports_motion_through_the_encoder(rigs):
    with machine(rigs["xiong2017_laser"], platform_speed_m_per_s=0.137) as (dev, devs):
        armed(devs)
        p = devs.platform
        pump(devs, lambda _: p.is_stopped())
        assert p.is_stopped() and p.position_m() == 0.0
        # 0.1 m at 0.137 m/s: 0.73 s of motion, long enough on a loaded machine for the second
        # step to reach the device while the first moves it (a 20 mm step was over too soon).
        assert p.step(0.1).acknowledged
        assert not p.is_stopped() and p.step(0.02).refused == "platform moving"
        devs.bus.send("platform_step", 0.02)  # past the host's check: the device refuses it too
        pump(devs, lambda _: devs.bus.fault("platform_step") == "NAK busy")
        assert devs.bus.fault("platform_step") == "NAK busy"
        pump(devs, lambda _: dev.snapshot().platform_moving)
        assert not p.is_stopped()
        pump(devs, lambda _: p.is_stopped(), timeout_s=3.0)
        assert p.is_stopped() and p.position_m() == pytest.approx(0.1, abs=1e-5)
        r = devs.odometry.read()
        assert r.ok and r.distance_m == pytest.approx(0.1, abs=1e-5) and r.speed_m_per_s == 0.0
        assert dev.snapshot().setpoints["platform_step"] == 0.1
        ack = p.step(0.01)  # sent; its Ack is the verdict so far: the refused one
        assert not ack.acknowledged and ack.value == 0.01
        pump(devs, lambda _: p.is_stopped() and not devs.bus.fault("platform_step"))
        assert p.position_m() == pytest.approx(0.11, abs=1e-5)
        assert devs.bus.fault("platform_step") == "" and p.step(0.01).acknowledged
        assert p.step(-1.0).refused == "step length must be finite and > 0"


# -- faults ----------------------------------------------------------------------------------
def test_an_unacknowledged_command_is_reported_on_its_channel(rigs):
    with machine(rigs["li2015_intrarow"]) as (dev, devs):
        armed(devs)
        dev.set_faults(drop_next_rx=4, only_kind="CMD")  # the first try and its 3 resends
        assert devs.hitch.command(0.05).acknowledged  # the verdict so far: nothing wrong yet
        pump(devs, lambda _: devs.bus.fault("hitch") == "unacknowledged")
        assert devs.bus.fault("hitch") == "unacknowledged" and not devs.link_ok()
        pump(devs, lambda _: devs.link_ok(), timeout_s=1.0)
        assert devs.link_ok()
        assert not devs.hitch.command(0.05).acknowledged  # resent: the last one never came back
        assert devs.discs.command_phase(0, 1.0).acknowledged  # another channel is fine
        confirmed(devs, "hitch", "disc0_phase")
        assert devs.hitch.command(0.05).acknowledged and dev.snapshot().setpoints["hitch"] == 0.05
        assert devs.bus.stats.unacknowledged == 1


def test_a_laser_on_whose_ack_is_lost_counts_as_on_until_the_state_says(rigs):
    with machine(rigs["xiong2017_laser"], platform_speed_m_per_s=0.137) as (dev, devs):
        armed(devs)
        g, laser = devs.gimbals[0], devs.lasers[0]
        g.command(0.1, 0.0)
        pump(devs, lambda _: g.is_settled() and devs.platform.is_stopped())
        dev.set_faults(drop_next_tx=4, only_kind="ACK")  # the line arrives, every ACK is lost
        assert laser.on().acknowledged
        pump(devs, lambda _: devs.bus.fault("laser0") == "unacknowledged")
        assert dev.snapshot().setpoints["laser0"] == 1.0  # the device did switch it on
        assert laser.is_on() and devs.bus.acked("laser0") == 0.0  # never believed off
        devs.bus.request_state()
        events = pump(devs, lambda _: devs.bus.fault("laser0") == "")
        assert devs.bus.fault("laser0") == "" and devs.bus.acked("laser0") == 1.0
        assert devs.bus.stats.state_reports >= 2  # 7 set-points do not fit one 128-byte line
        assert sum(len(e.values) for e in events if isinstance(e, StateReport)) == 7
        assert laser.is_on()
        laser.off()
        confirmed(devs, "laser0")
        assert not laser.is_on() and dev.snapshot().setpoints["laser0"] == 0.0


def test_host_stops_polling_and_the_device_goes_to_its_safe_setpoints(rigs):
    rig = rigs["xiong2017_laser"]
    with machine(rig, platform_speed_m_per_s=0.137) as (dev, devs):
        armed(devs)
        g, laser = devs.gimbals[1], devs.lasers[1]
        g.command(-0.2, 0.05)
        pump(devs, lambda _: g.is_settled())
        assert laser.on().acknowledged
        confirmed(devs, "laser1")
        time.sleep(WATCHDOG + 3 * HB)  # the host hangs
        snap = dev.snapshot()
        assert snap.mode == "SAFE" and snap.setpoints == safe_setpoints(rig)
        events = pump(devs, lambda ev: any(isinstance(e, SafeEntered) for e in ev))
        assert SafeEntered("watchdog") in events and devs.bus.stats.safe_entered == 1
        assert not laser.is_on() and g.target_rad() == (0.0, 0.0) and not g.is_settled()
        assert not g.command(-0.2, 0.05).acknowledged  # safe until armed
        assert not laser.on().acknowledged
        armed(devs)
        assert g.command(-0.2, 0.05).acknowledged  # the NAK safe of the last one is cleared
        pump(devs, lambda _: g.is_settled())
        assert g.is_settled() and dev.snapshot().setpoints["gimbal1_alpha"] == g.target_rad()[0]


def test_the_laser_is_never_sent_on_while_the_link_is_not_up(rigs):
    with machine(rigs["xiong2017_laser"], platform_speed_m_per_s=0.137) as (dev, devs):
        armed(devs)
        g, laser = devs.gimbals[0], devs.lasers[0]
        g.command(0.1, 0.0)
        pump(devs, lambda _: g.is_settled() and devs.platform.is_stopped())
        dev.set_faults(corrupt_next_tx=1, only_kind="HB")  # degraded: the line still works
        pump(devs, lambda _: not devs.link_ok())
        assert devs.bus.link.state == "degraded"
        ack = laser.on()
        assert not ack.acknowledged and ack.refused == LINK_LOST
        laser.interlock = lambda: Verdict(True)
        assert laser.on().refused == LINK_LOST  # even past a permissive interlock
        dev.cut()
        pump(devs, lambda _: devs.bus.link.state == "down")
        assert laser.on().refused == LINK_LOST and not devs.bus.is_pending("laser0")
        dev.restore()
        pump(devs, lambda _: devs.link_ok())
        pump(devs, timeout_s=0.1)
        snap = dev.snapshot()
        assert ("laser0", 1.0) not in snap.recent and snap.setpoints["laser0"] == 0.0
        assert laser.refused == 3 and not laser.is_on()
        armed(devs)  # the watchdog fired during the cut
        assert laser.on().acknowledged  # the check above can see a laser-on
        confirmed(devs, "laser0")
        assert ("laser0", 1.0) in dev.snapshot().recent


def test_odometry_streams_from_the_device_and_goes_stale_when_cut(rigs):
    with machine(rigs["li2015_intrarow"], speed_m_per_s=lambda t: 0.5) as (dev, devs):
        pump(devs, timeout_s=0.25)
        r = devs.odometry.read()
        device_m = dev.snapshot().distance_m  # the device's count now, a little after the line
        assert r.ok and r.speed_m_per_s == 0.5 and r.distance_m > 0.5 * 0.2
        assert device_m - 0.5 * 0.05 <= r.distance_m <= device_m
        assert devs.bus.stats.odometry >= 15  # every 10 ms
        dev.cut()
        pump(devs, timeout_s=0.15)
        r = devs.odometry.read()
        assert not r.ok and "old" in r.fault


def test_a_rebooted_device_is_resynchronised_and_rearmed_on_request(rigs):
    with machine(rigs["li2015_intrarow"], speed_m_per_s=lambda t: 0.5) as (dev, devs):
        link = devs.bus.link
        armed(devs)
        devs.hitch.command(0.1)
        confirmed(devs, "hitch")
        pump(devs, lambda _: link.boot_epoch == 1 and devs.odometry.read().distance_m > 0.15)
        before = devs.odometry.read().distance_m
        assert link.boot_epoch == 1 and before > 0.15
        dev.set_faults(drop_next_tx=1, only_kind="BOOT")  # lost: the next heartbeat's epoch does
        dev.reboot()
        events = pump(devs, lambda ev: any(isinstance(e, Booted) for e in ev))
        assert Booted(2, reboot=True) in events and link.boot_epoch == 2
        n = devs.bus.odometry_count
        pump(devs, lambda _: devs.bus.odometry_count > n)
        # the device's count restarted; the host's distance continues from where it was
        assert dev.snapshot().distance_m < before <= devs.odometry.read().distance_m
        assert link.device_mode == "SAFE" and devs.bus.acked("hitch") == 0.0
        rejected = link.stats.seq_rejected
        pump(devs, lambda _: devs.link_ok())
        pump(devs, timeout_s=3 * HB)
        assert devs.link_ok() and link.stats.seq_rejected == rejected  # new seqs are taken
        assert not devs.hitch.command(0.1).acknowledged  # safe until the controller re-arms
        pump(devs, timeout_s=2 * HB)
        assert dev.snapshot().mode == "SAFE"
        armed(devs)
        devs.hitch.command(0.1)
        confirmed(devs, "hitch")
        assert dev.snapshot().setpoints["hitch"] == 0.1
        dev.inject(encode(0, "BOOT", ("1",)))  # a replayed BOOT of the older boot
        events = pump(devs, lambda ev: any(isinstance(e, SeqRejected) for e in ev))
        assert any(isinstance(e, SeqRejected) and e.why == "epoch" for e in events)
        assert link.boot_epoch == 2 and link.device_mode == "RUN"


def test_the_bus_rejects_a_clock_other_than_the_links():
    link = SerialLink("loop://", clock=MonotonicClock())
    with pytest.raises(ValueError, match="must be the link's clock"):
        SerialBus(link, VirtualClock())
    link.close()
