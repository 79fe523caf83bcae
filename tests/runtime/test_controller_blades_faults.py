"""The blade controller's faults and its cannot-act-in-time cases, closed loop (scale 0.5 frames).

Each run injects a group of faults at known clock times into the issue's field (three rows at the
paper's spacing, drifting, 2.0 km/h) and checks, from the simulated devices' own records: the fault
is logged in the tick it is observed, every affected tool is in its safe state one actuation
latency later (the discs lifted: rig ``disc_safe = "lift"``), the hitch holds through input faults,
the tools come back when the inputs do, and no stem is cut by a lowered disc (apart from while a
disc device does not acknowledge: it then does not move at all, which only the microcontroller's
watchdog can cover).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from _blades_world import (
    LATENCY_S,
    TICK_S,
    FakeTimer,
    make_field,
    passes,
    run_blades,
)

from wdopt.rigs import load
from wdopt.runtime.controller import SAFE_RETRY_TICKS
from wdopt.runtime.controllers._blades_law import O_CMD, OUT
from wdopt.runtime.log import read_log
from wdopt.runtime.sources import FolderSource, record_frames

pytestmark = pytest.mark.filterwarnings("ignore:image is 320x240 px:UserWarning")

RIG_PATH = Path(__file__).resolve().parents[2] / "rigs" / "li2015_intrarow.toml"
DISCS = ("disc0", "disc1", "disc2")


@pytest.fixture(scope="module")
def rig():
    return load(RIG_PATH)


@pytest.fixture(scope="module")
def field10():
    return make_field(n_per_row=10, seed=4)


def _log(path):
    return [r for r in read_log(path) if isinstance(r, dict)]


def _first_fault(log, kinds, tool, after_s):
    hits = [r["t_s"] for r in log if r.get("kind") == "fault" and r["fault"] in kinds
            and r["tool"] == tool and r["t_s"] >= after_s - 1e-9]  # fmt: skip
    assert hits, f"no {kinds} fault on {tool} after {after_s} s"
    return hits[0]


def _recovered_after(log, tool, after_s):
    return any(r.get("kind") == "recovered" and r["tool"] == tool and r["t_s"] >= after_s - 0.015
               for r in log)  # fmt: skip


def _lifted_within_a_tick(discs, j, t_s):
    """Disc j was up at some time between t + latency and t + latency + one tick (a command sent
    in the tick at t acts one latency later)."""
    a, b = t_s + LATENCY_S, t_s + LATENCY_S + TICK_S
    return any(start <= b + 1e-9 and end > a for start, end in discs.lifted_intervals[j])


def _lowered_between(discs, j, a_s, b_s):
    """Disc j was lowered again at some time in (a, b) after being lifted."""
    return any(a_s < end < b_s for _, end in discs.lifted_intervals[j])


def _check_input_fault(run, log, kinds, t_from, t_to, *, within_s):
    """Discs lifted within one tick + the latency of the fault's first report; recovery; the hitch
    not parked (it holds)."""
    discs, hitch = run.hw.discs, run.hw.hitch
    for j, tool in enumerate(DISCS):
        t_f = _first_fault(log, kinds, tool, t_from)
        assert t_f <= t_from + within_s, f"{kinds} on {tool} seen only at {t_f} s"
        assert _lifted_within_a_tick(discs, j, t_f), f"{tool} not lifted after {t_f} s"
        assert _recovered_after(log, tool, t_f)
        assert _lowered_between(discs, j, t_to, t_to + 3.0), f"{tool} not lowered again"
    parks = [c.t_s for c in hitch.commands if c.command == "safe" and t_from <= c.t_s <= t_to + 1]
    assert not parks, f"the hitch was parked at {parks} during an input fault"


def _no_stem_cut(rig, run, *, except_s=()):
    p = passes(rig, run)
    keep = np.array([not any(a <= t <= b for a, b in except_s) for t in p.t_s])
    cut = p.hit() & keep
    assert not cut.any(), [c for c, k in zip(p.crops, cut, strict=True) if k]
    assert len(p.crops) >= 9  # the faults happened among crops
    return p


def test_frame_faults_lift_the_discs_until_good_frames_return(rig, field10, tmp_path):
    layout, crops = field10
    faults = (("missing", 3.6, 3.85, {}), ("corrupt", 4.4, 4.55, {}), ("black", 5.2, 5.45, {}),
              ("late", 6.0, 6.25, {"late_s": 0.3}), ("duplicate", 6.8, 6.95, {}))  # fmt: skip
    path = tmp_path / "run.jsonl"
    run = run_blades(rig, layout, crops, log_path=path, camera_faults=faults, duration_s=8.5)
    log = _log(path)
    for _, a, b, _ in faults:
        _check_input_fault(run, log, ("frame",), a, b, within_s=0.1 + 1e-9)
    details = " ".join(r["detail"] for r in log if r.get("kind") == "fault")
    for word in ("missing", "corrupt", "black", "duplicate or out of order"):
        assert word in details
    assert run.summary["faults"]["frame"] >= 5 * len(DISCS)
    _no_stem_cut(rig, run)


def test_odometry_faults_lift_the_discs_and_restart_the_world(rig, field10, tmp_path):
    layout, crops = field10
    faults = (("stall", 3.6, 4.4), ("jump", 5.2, 5.4), ("backwards", 6.4, 6.7), ("nan", 7.6, 7.8))

    def inject(s, t):
        if t == 0.0:
            for kind, a, b in faults:
                s.hardware.odometry.fail(kind, from_s=a, until_s=b)

    path = tmp_path / "run.jsonl"
    run = run_blades(rig, layout, crops, log_path=path, each_tick=inject, duration_s=9.0)
    log = _log(path)
    # A stalled encoder reads speed 0 at once: the controller's speed check sees it in that tick,
    # the odometry check only after odometry_stall (0.5 s).
    _check_input_fault(run, log, ("speed",), 3.6, 4.4, within_s=TICK_S)
    assert _first_fault(log, ("odometry",), "disc0", 3.6) == pytest.approx(3.6 + 0.5, abs=0.02)
    for _, a, b in faults[1:]:
        _check_input_fault(run, log, ("odometry",), a, b, within_s=TICK_S)
    s = run.summary
    assert s["restarts"] >= 4  # every recovery may have a new origin: tracks dropped
    assert s["stale_detections"] >= 1  # frames captured before a recovery are not used
    _no_stem_cut(rig, run)


def test_an_actuator_that_stops_acknowledging(rig, field10, tmp_path):
    layout, crops = field10

    def inject(s, t):
        hw = s.hardware
        if abs(t - 3.6) < 1e-9:
            hw.discs.stop_acknowledging()
        if abs(t - 4.1) < 1e-9:
            hw.discs.resume()
        if abs(t - 5.0) < 1e-9:
            hw.hitch.stop_acknowledging()
        if abs(t - 5.5) < 1e-9:
            hw.hitch.resume()

    path = tmp_path / "run.jsonl"
    run = run_blades(rig, layout, crops, log_path=path, each_tick=inject, duration_s=7.0)
    log = _log(path)
    discs, hitch = run.hw.discs, run.hw.hitch
    retry_s = SAFE_RETRY_TICKS * TICK_S
    for j, tool in enumerate(DISCS):  # one disc not answering faults all three (one device)
        t_f = _first_fault(log, ("actuator",), tool, 3.6)
        assert t_f < 3.7
        sent = [c for c in discs.commands if c.command == "lift" and c.args == (j, True)]
        assert any(c.t_s == t_f and not c.ack.acknowledged for c in sent)  # safe sent at once
        retries = [c.t_s for c in sent if t_f < c.t_s < 4.1]
        gaps = [b - a for a, b in itertools.pairwise(retries)]
        assert len(retries) >= 3 and gaps == pytest.approx([retry_s] * len(gaps))
        # The safe state is acknowledged within one retry of resume(); then the disc re-plans
        # from the phase the device reports (and lifts for the crops it fell behind on).
        assert any(c.ack.acknowledged and 4.1 <= c.t_s <= 4.1 + retry_s for c in sent)
        assert _recovered_after(log, tool, 4.1)
    t_h = _first_fault(log, ("actuator",), "hitch", 5.0)
    parks = [c for c in hitch.commands if c.command == "safe" and c.t_s >= t_h]
    assert parks[0].t_s == t_h and not parks[0].ack.acknowledged
    assert any(c.ack.acknowledged and 5.5 <= c.t_s <= 5.5 + retry_s for c in parks)
    assert _recovered_after(log, "hitch", 5.5)
    assert not any(r.get("tool") == "hitch" and r.get("kind") == "fault" and r["t_s"] < 5.0
                   for r in log)  # fmt: skip
    _no_stem_cut(rig, run, except_s=((3.6, 4.1 + retry_s + LATENCY_S + 0.3),))


def test_deadline_overruns_and_model_nan(rig, field10, tmp_path):
    layout, crops = field10
    timer = FakeTimer(overrun=((3.595, 3.605), (5.195, 5.205)))

    def inject(s, t):
        c = s.controller
        if abs(t - 3.0) < 1e-9:
            law = c._law

            def nan_law(buf):  # the law's output for disc 1 and the hitch non-finite at times
                out = np.array(law(buf))
                now = s.clock.now_s()
                if 4.395 <= now < 4.495:
                    out[len(OUT) * 1 + O_CMD] = math.nan
                if 6.595 <= now < 6.695:
                    out[-2] = math.nan
                return out

            c._law = nan_law

    path = tmp_path / "run.jsonl"
    run = run_blades(rig, layout, crops, log_path=path, timer=timer, each_tick=inject,
                     duration_s=8.0)  # fmt: skip
    log = _log(path)
    discs, hitch = run.hw.discs, run.hw.hitch
    for a in (3.6, 5.2):  # reported in the next tick, for one tick
        _check_input_fault(run, log, ("deadline",), a, a + 2 * TICK_S, within_s=TICK_S + 1e-9)
    t_m = _first_fault(log, ("model",), "disc1", 4.4)
    assert t_m == pytest.approx(4.4)
    assert _lifted_within_a_tick(discs, 1, t_m)
    assert not any(r.get("kind") == "fault" and r["fault"] == "model" and r["tool"] != "disc1"
                   and r["t_s"] < 6.6 for r in log)  # fmt: skip
    assert _recovered_after(log, "disc1", 4.5) and _lowered_between(discs, 1, 4.5, 7.5)
    t_h = _first_fault(log, ("model",), "hitch", 6.6)
    assert t_h == pytest.approx(6.6)
    assert any(c.command == "safe" and c.t_s == t_h for c in hitch.commands)  # parked
    assert _recovered_after(log, "hitch", 6.7)
    assert any(c.command == "command" and c.t_s > 6.7 for c in hitch.commands)  # follows again
    assert run.summary["faults"]["deadline"] == 2 * len(DISCS)
    _no_stem_cut(rig, run)


def test_the_hold_safe_state_holds_the_crop_safe_phase(rig, field10, tmp_path):
    """A rig whose [runtime] disc_safe is "hold": the discs go to the crop-safe phase, not up."""
    hold = dataclasses.replace(rig, runtime=dataclasses.replace(rig.runtime, disc_safe="hold"))
    layout, crops = field10
    path = tmp_path / "run.jsonl"
    run = run_blades(hold, layout, crops, log_path=path, duration_s=4.5,
                     camera_faults=(("black", 3.6, 3.85, {}),))  # fmt: skip
    log = _log(path)
    discs = run.hw.discs
    safe_phase = run.session.controller.safe_phase_rad
    assert safe_phase == pytest.approx(math.pi)  # the model's best held phase: facing the row
    for j, tool in enumerate(DISCS):
        t_f = _first_fault(log, ("frame",), tool, 3.6)
        sent = [c for c in discs.commands if c.t_s == t_f and c.command == "command_phase"
                and c.args == (j, safe_phase)]  # fmt: skip
        assert sent and sent[0].ack.acknowledged
        assert not any(c.command == "lift" and c.t_s == t_f for c in discs.commands)
        assert _recovered_after(log, tool, 3.85)
        phase = [c.args[1] for c in discs.commands if c.command == "command_phase"
                 and c.args[0] == j and c.t_s <= t_f + TICK_S][-1]  # fmt: skip
        assert phase == safe_phase  # held there until the next good frame


def test_crops_too_close_lift_their_disc_alone_and_are_counted(rig, tmp_path):
    """A crop 0.3 m behind another (the design needs 0.378 m at 2 km/h): late, found as soon as
    both are tracked, its disc alone lifted while it passes and lowered after; nothing is cut."""
    _, crops = make_field(n_per_row=6, seed=5)
    before = max(c.x_m for c in crops if c.row == 1 and c.x_m < 3.0)
    extra = before + 0.3
    layout, crops = make_field(n_per_row=6, seed=5, extra=((1, extra),))
    path = tmp_path / "run.jsonl"
    run = run_blades(rig, layout, crops, km_per_h=2.0, log_path=path)
    s = run.summary
    assert s["late"] >= 1 and s["unprotected"] == 0
    late = [r for r in _log(path) if r.get("kind") == "fault" and r["fault"] == "late"]
    assert late and {r["tool"] for r in late} == {"disc1"}
    assert late[0]["distance_m"] < extra - 0.3  # decided before its window opens
    p = passes(rig, run)
    assert not p.hit().any()
    lifted_rows = {c.row for c, up in zip(p.crops, p.lifted.any(axis=1), strict=True) if up}
    assert lifted_rows == {1}
    spared = [c for c, up in zip(p.crops, p.lifted[:, p.abeam], strict=True) if up]
    assert any(abs(c.x_m - extra) < 1e-9 for c in spared)  # the late one, and the next if close
    assert all(before < c.x_m < extra + 0.2 for c in spared)
    t_extra = p.t_s[[abs(c.x_m - extra) < 1e-9 for c in p.crops]][0]
    assert _lowered_between(run.hw.discs, 1, t_extra, t_extra + 1.0)


def test_recorded_frames_run_the_controller_unchanged(rig, tmp_path):
    """Record a SimCamera run, replay the folder through a fresh controller: the same calls and
    every crop spared."""
    layout, crops = make_field(n_per_row=4, seed=11)
    first = run_blades(rig, layout, crops, km_per_h=2.0)
    record_frames(tmp_path / "frames", first.source.frames)
    again = run_blades(rig, layout, crops, km_per_h=2.0, source=FolderSource(tmp_path / "frames"))
    assert again.summary["plans"] == len(crops) == first.summary["plans"]
    a = [(c.t_s, c.command, c.args) for c in first.hw.discs.commands]
    b = [(c.t_s, c.command, c.args) for c in again.hw.discs.commands]
    assert a == b
    p = passes(rig, again)
    assert not p.lifted.any() and not p.hit().any()
