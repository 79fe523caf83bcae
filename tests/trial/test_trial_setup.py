"""The trial's options, field generator and simulated machine (options.py, field.py, machine.py)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import equinox as eqx
import numpy as np
import pytest

from wdopt import rigs
from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.sim import SimOdometry
from wdopt.runtime.sources._sim import _ground_derivatives
from wdopt.trial import TrialOptions, trial_field
from wdopt.trial.machine import speed_profile, trial_camera, trial_devices
from wdopt.trial.result import summarise, wilson_95
from wdopt.vision.frame import pixel_ground_grid, scaled_camera

RIGS = Path(__file__).resolve().parents[2] / "rigs"
LI = rigs.load(RIGS / "li2015_intrarow.toml")
ZHANG = rigs.load(RIGS / "zhang2025_corn.toml")
XIONG = rigs.load(RIGS / "xiong2017_laser.toml")


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"gap_rate": 1.0}, "gap_rate"), ({"length_m": 0.0}, "length_m"),
     ({"weed_radius_m": (0.01, 0.005)}, "weed_radius_m"), ({"speed_m_per_s": math.nan}, "speed"),
     ({"spacing_m": 0.25, "spacing_spread_m": 0.1}, "spacing_spread_m"),
     ({"in_row_weed_fraction": 1.5}, "in_row"), ({"frame_scale": 0.0}, "frame_scale"),
     ({"texture": "x"}, "texture"), ({"tine_working_width_m": -0.01}, "tine_working")],
)  # fmt: skip
def test_bad_options_name_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        TrialOptions(**kw)


def test_the_field_is_reproducible_and_follows_the_options():
    o = TrialOptions(length_m=6.0, weeds_per_m2=60.0, in_row_weed_fraction=0.8, gap_rate=0.2,
                     stem_radius_spread_rel=0.2)  # fmt: skip
    a, b = trial_field(ZHANG, o, 4), trial_field(ZHANG, o, 4)
    assert a == b and a != trial_field(ZHANG, o, 5)
    full = trial_field(ZHANG, o.replace(gap_rate=0.0), 4)
    assert len(a.layout.crops) < 0.9 * len(full.layout.crops)  # 20 % gaps
    weeds = [w for w in a.layout.weeds]
    inside = np.mean([a.in_band(w.y_m) is not None for w in weeds])
    # 80 % in the 0.24 m band (the rest between the rows); the Poisson draw's spread is ~4 %.
    assert 0.7 < inside < 0.9, inside
    area = (a.x_range_m[1] - a.x_range_m[0]) * 0.65
    assert abs(len(weeds) / area - 60.0) < 4 * math.sqrt(60.0 / area), len(weeds) / area
    stems = np.array(a.stem_radius_m)
    assert len(stems) == len(a.layout.crops) and 0.1 < stems.std() / stems.mean() < 0.3
    for w in weeds:  # no weed on a crop's canopy
        assert min(math.hypot(w.x_m - c.x_m, w.y_m - c.y_m) - c.radius_m - w.radius_m
                   for c in a.layout.crops) > 0.0099  # fmt: skip


def test_the_bands_are_the_tools():
    z = trial_field(ZHANG, TrialOptions(length_m=2.0), 0)
    assert z.bands_m[0] == pytest.approx((-0.12, 0.12))  # control width 240 mm (paper)
    li = trial_field(LI, TrialOptions(length_m=1.0, weeds_per_m2=10.0), 0)
    assert li.bands_m[1] == pytest.approx((-0.05, 0.25))  # 150 mm disc, axis 100 mm beside
    tray = trial_field(XIONG, TrialOptions(), 0)
    assert len(tray.layout.weeds) == 36 and tray.bands_m == ()


def test_speed_profile_has_the_asked_spread():
    o = TrialOptions(speed_jitter_rel=0.05, speed_jitter_period_s=2.0)
    t = np.linspace(0.0, 600.0, 60001)
    v = speed_profile(0.45, o, 3)(t)
    assert v.mean() == pytest.approx(0.45, rel=0.01)
    assert v.std() / 0.45 == pytest.approx(0.05, rel=0.1)


def test_odometry_slip_and_true_latency():
    o = TrialOptions(odometry_scale_rel=0.02, latency_s=0.07, speed_jitter_rel=0.0)
    clock = VirtualClock()
    hw = trial_devices(ZHANG, o, 2, clock)
    clock.run_until(10.0)
    true, read = hw.odometry.true_distance_m(), hw.odometry.read().distance_m
    assert hw.tines.latency_s == 0.07
    assert isinstance(hw.odometry, SimOdometry) and hw.odometry.scale != 1.0
    assert read == pytest.approx(hw.odometry.scale * true, abs=1e-3)
    with pytest.raises(ValueError, match="scale_rel"):
        SimOdometry(clock, lambda _t: 0.4, scale_rel=-1.0)


@pytest.mark.parametrize("rig", [LI, ZHANG], ids=["li", "zhang"])
def test_first_order_bounce_is_within_a_fortieth_of_a_pixel(rig):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cam = scaled_camera(rig.camera, 320, 240)
    g0, gh, gt = _ground_derivatives(cam)
    px = np.hypot(*np.moveaxis(np.diff(g0, axis=1), -1, 0))  # ground metres per pixel along u
    for dh, dt, tol in ((0.005, math.radians(0.3), 0.025), (0.01, math.radians(1.0), 0.2)):
        c = eqx.tree_at(lambda c: (c.mount_height_m, c.tilt_rad), cam,
                        (cam.mount_height_m + dh, cam.tilt_rad + dt))  # fmt: skip
        err = np.hypot(*np.moveaxis(pixel_ground_grid(c) - (g0 + dh * gh + dt * gt), -1, 0))
        assert np.nanmax(err[:, :-1] / px) < tol


def test_a_bounced_frame_shows_the_field_where_the_bounced_camera_sees_it():
    o = TrialOptions(length_m=1.0, height_vibration_m=0.02, tilt_vibration_rad=0.0)
    f = trial_field(ZHANG, o.replace(weeds_per_m2=0.0), 1)
    cam = trial_camera(ZHANG, f, o, 1, period_s=0.01)
    still = trial_camera(ZHANG, f, o.replace(height_vibration_m=0.0), 1, period_s=0.01)
    d = f.layout.crops[0].x_m - 0.1
    a, b = cam.read(0.0, d), still.read(0.0, d)
    h = cam.captures[-1].height_offset_m
    assert h != 0.0 and abs(h) <= 0.06 and still.captures[-1].height_offset_m == 0.0
    green = lambda img: np.argwhere(img[..., 1].astype(int) - img[..., 2] > 50)  # noqa: E731
    ga, gb = green(a.image), green(b.image)
    # A higher camera sees the plant smaller: its pixel extent scales by H / (H + dh).
    ratio = np.ptp(ga[:, 0]) / np.ptp(gb[:, 0])
    height = float(ZHANG.camera.mount_height_m)
    assert ratio == pytest.approx(height / (height + h), abs=0.03)


def test_summary_statistics():
    assert wilson_95(0, 10)[0] == 0.0 and wilson_95(10, 10)[1] == 1.0
    lo, hi = wilson_95(50, 100)
    assert lo == pytest.approx(0.404, abs=1e-3) and hi == pytest.approx(0.596, abs=1e-3)
    from wdopt.trial.result import TrialRun

    runs = [TrialRun("r", "tines", s, 0.45, {"weed_control_rate": x},
                     {"weeds": 10, "weeds_removed": int(10 * x)}, 10.0, 4.5, 1.0, 5)
            for s, x in enumerate((0.5, 0.7))]  # fmt: skip
    (row,) = summarise(runs)
    st = row["outcome"]["weed_control_rate"]
    assert st["mean"] == pytest.approx(0.6) and st["sd"] == pytest.approx(math.sqrt(0.02))
    assert st["ci95"][1] - 0.6 == pytest.approx(12.706 * math.sqrt(0.02) / math.sqrt(2))
    assert row["pooled"]["weed_control_rate"]["rate"] == pytest.approx(0.6)
    assert row["real_time_factor_median"] == pytest.approx(10.0)
