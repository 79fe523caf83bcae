"""The inter-plant tine controller in closed loop (Zhang 2025 rig, simulated motor and camera).

The issue's scenario: plants at +-20 % around the rig's 0.25 m spacing at 0.45 m/s, one row;
every stem must pass the tines no closer than the clearance the controller planned for it. The
truth is the simulated motor's integrated phase (``turns_rad`` every tick) with the true stem
positions through the blade model's tine tip positions.

Tolerance: the planned clearance is computed from the stem the vision found (at 2 mm/px, within
1.5 mm of the true one in these runs) and the phase commanded; the motor follows the command to
well under 0.01 rad (1 mm at the 0.12 m tip radius). A stem 1.5 mm off moves its clearance by at
most 1.5 mm, so ``TOL_M`` = 3 mm.

Frames are rendered at half the camera's size (``tines_support.SCALE``, 2 mm/px) to keep the
vision of a 100-plant row at about a second; the run at the camera's full size is marked slow.
"""

from __future__ import annotations

import math

import equinox as eqx
import numpy as np
import pytest
import tines_support as ts

from wdopt.rigs._rig import Control
from wdopt.runtime.replay import replay
from wdopt.runtime.sources import FolderSource, SimCamera, record_frames

TOL_M = 3e-3


def check_clearances(s, probe, layout, *, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Every crop passed under a phase plan, no closer than planned (within TOL_M); returns the
    true and the planned clearances."""
    passes = [p for p in ts.passes_by_crop(s, layout) if p is not None]
    truth = ts.true_clearances(probe, layout)
    planned = np.array([p["clearance_m"] if p["planned"] else math.nan for p in passes])
    assert all(p["planned"] for p in passes), label
    worst = int(np.argmin(truth - planned))
    assert np.all(truth >= planned - TOL_M), (label, worst, truth[worst], planned[worst])
    return truth, planned


def short_spacing_m() -> float:
    """Below this spacing one tine per plant needs more than the drive's top spin."""
    spin_max = float(RIG_DRIVE.spin_max_rad_per_s)
    return 2 * math.pi * ts.SPEED / (ts.RIG.blade.tine_count * spin_max)


RIG_DRIVE = ts.RIG.blade.drive


@pytest.fixture(scope="module")
def row24(tmp_path_factory):
    layout = ts.row(24)
    log = tmp_path_factory.mktemp("tines") / "run.jsonl"
    s, _ = ts.session(layout, log=log)
    frames = []
    src = s.runner.source
    orig = src.read

    def keep(t, d):
        f = orig(t, d)
        if f is not None:
            frames.append(f)
        return f

    src.read = keep
    probe = ts.drive(s, ts.duration_for(layout))
    return s, probe, layout, log, frames


def test_24_plants_pass_between_the_tines(row24):
    s, probe, layout, _, _ = row24
    truth, _ = check_clearances(s, probe, layout, label="24 plants")
    summ = s.controller.summary()
    assert summ["faults"] == {} and summ["late"] == 0 and summ["passed_unplanned"] == 0
    assert summ["passes"] == 24 and summ["stems_seen"] == 24
    assert truth.min() > 0.0  # no stem touched in this row
    # Only the plants whose spacing needs more than 40 rpm got a least-damage command.
    spacing = np.diff([c.x_m for c in layout.crops], prepend=np.nan)
    flagged = np.array([p["least_damage"] for p in ts.passes_by_crop(s, layout)])
    short = short_spacing_m()
    assert np.all(spacing[flagged] < short + 2e-3)
    assert np.all(flagged[spacing < short - 2e-3])


def test_tines_stay_inside_the_drive_limits(row24):
    s, probe, _, _, _ = row24
    m = s.hardware.tines
    spins = [c.args[0] for c in m.commands if c.command == "command"]
    assert min(spins) >= m.spin_min and max(spins) <= m.spin_max
    assert not any(c.ack.clipped for c in m.commands)
    t, _, turns = (np.array(a) for a in zip(*probe.samples, strict=True))
    w = np.diff(turns) / np.diff(t)  # the motor's own spin, tick to tick
    assert np.abs(np.diff(w) / ts.TICK_S).max() <= m.accel * 1.05  # a sampled ramp, 5 %


def test_replay_of_the_log_gives_the_same_calls(row24):
    _, _, _, log, _ = row24
    report = replay(log)
    assert report.same, report.mismatches[:3]
    assert report.calls_logged > 1000 and report.observations > 1000


def test_runs_unchanged_on_recorded_frames(row24, tmp_path):
    s, _, layout, _, frames = row24
    record_frames(tmp_path / "frames", frames)
    s2, _ = ts.session(None, source=FolderSource(tmp_path / "frames"))
    ts.drive(s2, ts.duration_for(layout))
    a = [(c.t_s, c.command, c.args) for c in s.hardware.tines.commands]
    b = [(c.t_s, c.command, c.args) for c in s2.hardware.tines.commands]
    assert a == b  # PNG is lossless: the same detections, plans and commands
    assert s2.controller.summary()["passes"] == 24


def test_actuation_latency_is_planned_for():
    # The same row with 40 ms between a command and its effect: the tines are commanded that
    # far ahead (at the distance the axis will have), so the stems still pass as planned.
    rig = eqx.tree_at(lambda r: r.control, ts.RIG, Control(actuation_latency_s=0.04),
                      is_leaf=lambda x: x is None)  # fmt: skip
    layout = ts.row(12, seed=5)
    s, _ = ts.session(layout, rig=rig)
    probe = ts.drive(s, ts.duration_for(layout))
    assert s.hardware.tines.latency_s == 0.04
    check_clearances(s, probe, layout, label="latency 40 ms")


def test_100_plants_at_the_paper_speed(capsys):
    layout = ts.row(100)
    s, _ = ts.session(layout)
    probe = ts.drive(s, ts.duration_for(layout))
    truth, planned = check_clearances(s, probe, layout, label="100 plants")
    summ = s.controller.summary()
    assert summ["passes"] == 100 and summ["faults"] == {} and summ["late"] == 0
    spacing = np.diff([c.x_m for c in layout.crops], prepend=np.nan)
    n_short = int(np.sum(spacing < short_spacing_m()))
    assert abs(summ["least_damage"] - n_short) <= 1
    with capsys.disabled():
        print(
            f"\n100 plants: true clearance min {truth.min() * 1e3:.1f} mm, 5 % "
            f"{np.percentile(truth, 5) * 1e3:.1f} mm, median {np.median(truth) * 1e3:.1f} mm; "
            f"least-damage {summ['least_damage']} (spacing needs > 40 rpm: {n_short}); "
            f"true - planned min {(truth - planned).min() * 1e3:+.1f} mm, max "
            f"{(truth - planned).max() * 1e3:+.1f} mm"
        )
    assert truth.min() > 0.0


@pytest.mark.slow
def test_full_size_frames():
    # The vision at the camera's own 640x480 (1 mm/px): about four times the pixels of SCALE.
    layout = ts.row(30, seed=11)
    cam = SimCamera(ts.RIG.camera, layout, period_s=ts.TICK_S, scale=1.0, seed=1)
    s, _ = ts.session(None, source=cam, options={"frame_scale": 1.0})
    probe = ts.drive(s, ts.duration_for(layout))
    check_clearances(s, probe, layout, label="full size")
