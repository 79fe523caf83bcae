"""Tests of the Li 2015 crop-positioning pipeline on synthetic frames of the Li rig.

Positions: the synthetic frames are rendered through the same camera model the pipeline inverts,
so what is left is the method's own error (the image centroid of a perspective-distorted plant,
eq. (4) trimming a crop's faint top and bottom lines, the median filter). Over 40 random fields
(120 crops, radius 0.06-0.1 m, 3-6 lobes, rows shifted by up to +-0.1 m) the nearest crop's error
is at most 1.9 mm in x (mean -0.9 mm: the image centroid lies nearer the camera than the ground
one) and 0.4 mm in y. The tests assert 5 mm, two pixels at the image bottom and a third of the
paper's +-15 mm (which includes set-up and lens errors a synthetic frame does not have). Offset:
5 mm once the regions follow the rows (second frame); 15 mm on a first frame whose regions are
still nominal and trim crops that lie up to 0.1 m off them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wdopt import rigs
from wdopt.models import camera as cm
from wdopt.models import li2015
from wdopt.vision import Li2015Options, Li2015Pipeline, ops, pixel_ground_grid
from wdopt.vision import synthetic as syn
from wdopt.vision.li2015 import RegionGeometry, find_runs, match_template, smooth

RIG_PATH = Path(__file__).resolve().parents[2] / "rigs" / "li2015_intrarow.toml"
DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
ROW_Y = (0.5, 0.0, -0.5)
POS_TOL_M = 0.005
OFFSET_TOL_M = 0.005
FIRST_FRAME_OFFSET_TOL_M = 0.015


@pytest.fixture(scope="module")
def rig() -> rigs.Rig:
    return rigs.load(RIG_PATH)


@pytest.fixture(scope="module")
def grid(rig: rigs.Rig) -> np.ndarray:
    return pixel_ground_grid(rig.camera)


@pytest.fixture(scope="module")
def pipe(rig: rigs.Rig) -> Li2015Pipeline:
    return Li2015Pipeline.from_rig(rig)


@pytest.fixture
def fresh(pipe: Li2015Pipeline) -> Li2015Pipeline:
    pipe.reset()
    return pipe


def field(offset: float, seed: int, *, first_x: tuple[float, float] = (0.28, 0.6),
          skip_rows: tuple[int, ...] = ()) -> list[syn.GroundPlant]:  # fmt: skip
    """Three rows of lobed crops 0.4-0.5 m apart, rows shifted laterally by ``offset``."""
    rng = np.random.default_rng(seed)
    plants = []
    for k, y in enumerate(ROW_Y):
        x = rng.uniform(*first_x)
        while x < 2.0:
            radius, lobes, turn = (
                rng.uniform(0.06, 0.1),
                int(rng.integers(3, 7)),
                rng.uniform(0, 6.3),
            )
            if k not in skip_rows:
                plants.append(syn.GroundPlant(x, y + offset, radius, lobes, rotation_rad=turn))
            x += rng.uniform(0.4, 0.5)
    return plants


def nearest_truth(plants: list[syn.GroundPlant], labels: np.ndarray, k: int, offset: float):
    """The row's nearest crop that is fully in view (its label does not reach the bottom line)."""
    ids = [
        i for i, p in enumerate(plants) if p.cls == "crop" and abs(p.y_m - ROW_Y[k] - offset) < 1e-9
    ]
    ids = [i for i in ids if np.any(labels == i + 1) and not np.any(labels[-1] == i + 1)]
    return min((plants[i] for i in ids), key=lambda p: p.x_m)


def check_rows(result, plants, labels, offset, tol=POS_TOL_M):
    assert result.status == "ok"
    for k in range(3):
        row = result.outputs["rows"][k]
        truth = nearest_truth(plants, labels, k, offset)
        assert row["found"] and row["row"] == k
        assert abs(row["x_m"] - truth.x_m) < tol, (k, row["x_m"], truth.x_m)
        assert abs(row["y_m"] - truth.y_m) < tol, (k, row["y_m"], truth.y_m)
        assert row["distance_to_blades_m"] == row["x_m"]


# --- step 1: plant mask ------------------------------------------------------------------------


# --- step 2: target regions --------------------------------------------------------------------


def li_camera() -> cm.PinholeCamera:
    return li2015.camera(focal_px=666.6667, tilt_rad=math.radians(20.8), mount_height_m=1.85,
                         width_px=640, height_px=480)  # fmt: skip


@pytest.mark.parametrize("offset", [0.0, 0.03, -0.075])
def test_region_bounds_are_li_eq_2_for_the_li_camera(offset):
    cam = li_camera()
    geo = RegionGeometry(cam, np.array(ROW_Y), 0.15, 0.005)
    reg = geo.regions(offset)
    z = li2015.axis_distance_m(1.85, math.radians(20.8))
    kw = dict(focal_px=666.6667, tilt_rad=math.radians(20.8), axis_distance_m=z, width_px=640,
              height_px=480)  # fmt: skip
    y_i = 479.0 - np.arange(480)  # Li's line index counts up from the bottom
    for k, y in enumerate(ROW_Y):
        # Li's x_w is to the image right: machine -y (camera centred, x_w = -y).
        x_left, x_right = -(y + offset + 0.15), -(y + offset - 0.15)
        u_l = np.asarray(li2015.boundary_x_image(x_left, y_i, **kw))
        u_r = np.asarray(li2015.boundary_x_image(x_right, y_i, **kw))
        np.testing.assert_allclose(reg.u_left[k], u_l, atol=1e-6)
        np.testing.assert_allclose(reg.u_right[k], u_r, atol=1e-6)
        np.testing.assert_array_equal(reg.lo[k], np.clip(np.ceil(u_l), 0, 640))
        np.testing.assert_array_equal(reg.hi[k], np.clip(np.floor(u_r) + 1, 0, 640))
        factor = li2015.width_factor(y_i, focal_px=666.6667, tilt_rad=math.radians(20.8),
                                     height_px=480)  # fmt: skip
        np.testing.assert_allclose(reg.factor[k], factor, rtol=1e-9)  # eq. (3)


def test_regions_of_a_distorted_rolled_camera_match_the_pixel_grid():
    cam = cm.PinholeCamera(fx_px=600.0, fy_px=604.0, cx_px=322.0, cy_px=236.0, mount_height_m=1.5,
                           tilt_rad=0.3, k1=-0.18, k2=0.04, p1=0.001, roll_rad=0.03, yaw_rad=-0.04,
                           x_m=0.2, y_m=0.03)  # fmt: skip
    geo = RegionGeometry(cam, np.array(ROW_Y), 0.15, 0.005)
    reg = geo.regions(0.02)
    gy = pixel_ground_grid(cam)[..., 1]
    for k, y in enumerate(ROW_Y):
        inside = (gy >= y + 0.02 - 0.15) & (gy <= y + 0.02 + 0.15)
        any_in = inside.any(axis=1)
        first = np.where(any_in, inside.argmax(axis=1), reg.lo[k])
        last = np.where(any_in, 640 - inside[:, ::-1].argmax(axis=1), reg.hi[k])
        np.testing.assert_array_equal(reg.lo[k][any_in], first[any_in])
        np.testing.assert_array_equal(reg.hi[k][any_in], last[any_in])
        assert np.all(reg.hi[k][~any_in] == reg.lo[k][~any_in])
        np.testing.assert_array_equal(reg.labels == k + 1, inside)
    assert geo.regions(0.021) is reg  # quantised to 5 mm and cached
    assert geo.regions(0.03) is not reg
    # The local search around each line's affine guess and the sorted search of all pixels agree.
    lines = np.linspace(-1.2, 1.2, 41)
    by_search = RegionGeometry(cam, np.array(ROW_Y), 0.15, 0.005, window_px_max=0)
    assert geo._window and not by_search._window
    for a, b in zip(geo.boundary_u(lines), by_search.boundary_u(lines), strict=True):
        np.testing.assert_array_equal(a, b)


def test_regions_need_image_lines_across_the_rows():
    cam = cm.PinholeCamera(fx_px=600.0, fy_px=600.0, cx_px=320.0, cy_px=240.0, mount_height_m=1.5,
                           tilt_rad=0.2, roll_rad=math.pi / 2)  # fmt: skip
    with pytest.raises(ValueError, match="do not cross the rows"):
        RegionGeometry(cam, np.array(ROW_Y), 0.15, 0.005)


# --- step 3: histograms, eqs. (3)-(5), runs -----------------------------------------------------


def reference_histograms(mask, cam, offset, hw=0.15, taps=9):
    """Li sec. 2.2.3 in Li's line order (i = 0 at the bottom), loops over lines."""
    g = pixel_ground_grid(cam)
    h, w = mask.shape
    out = []
    for y in ROW_Y:
        c = y + offset
        n = np.zeros(h)
        width = np.zeros(h)
        for i in range(h):
            v = h - 1 - i
            gy = g[v, :, 1]
            cols = np.flatnonzero((gy >= c - hw) & (gy <= c + hw))
            n[i] = np.count_nonzero(mask[v, cols])
            # W_i: where the boundary lines cross line v (ground y falls to the right).
            u_at = lambda yy, gy=gy: np.interp(-yy, -gy, np.arange(w))  # noqa: E731
            width[i] = u_at(c - hw) - u_at(c + hw)
        corrected = n * width[0] / width  # eq. (3)
        mean = corrected.sum() / h
        above = np.where(corrected > mean, corrected - mean, 0.0)  # eq. (4)
        smoothed = np.zeros(h)
        for i in range(h):  # eq. (5), zeros beyond the image
            smoothed[i] = sum(above[j] for j in range(i - taps // 2, i + taps // 2 + 1)
                              if 0 <= j < h) / taps  # fmt: skip
        out.append((n[::-1], corrected[::-1], above[::-1], smoothed[::-1]))  # back to v order
    return out


def test_histogram_steps_match_numpy_reference(fresh, rig, grid):
    plants = field(0.03, seed=3)
    img, _ = syn.render(rig.camera, plants, seed=3, ground=grid)
    mask = fresh.plant_mask(img).copy()
    counts, corrected, above, smoothed = fresh.histograms(mask, fresh.regions(0.03))
    ref = reference_histograms(mask, rig.camera, 0.03)
    for k in range(3):
        np.testing.assert_array_equal(counts[k], ref[k][0])
        np.testing.assert_allclose(corrected[k], ref[k][1], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(above[k], ref[k][2], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(smoothed[k], ref[k][3], rtol=1e-6, atol=1e-6)
        assert np.array_equal(smoothed[k] > 0, ref[k][3] > 1e-9)


def test_line_areas_turn_corrected_counts_into_ground_area(fresh, rig, grid):
    # A disc of known ground area (no lobes): eq. (3)-corrected counts times the per-line area.
    disc = syn.GroundPlant(0.9, 0.0, 0.08)
    img, _ = syn.render(rig.camera, [disc], seed=1, ground=grid, noise=0.0)
    regions = fresh.regions()
    corrected = fresh.histograms(fresh.plant_mask(img), regions).corrected
    area = float(np.sum(corrected[1] * regions.line_area_m2[1]))
    assert area == pytest.approx(math.pi * 0.08**2, rel=0.02)
    # A region full of plant: its ground band of width 2 x half width along the view.
    full = np.full((480, 640), 255, np.uint8)
    corrected = fresh.histograms(full, regions).corrected
    x_near, x_far = grid[-1, 320, 0], grid[0, 320, 0]
    area = float(np.sum(corrected[1] * regions.line_area_m2[1]))
    assert area == pytest.approx(0.3 * (x_far - x_near), rel=0.01)


def reference_runs(hist, line_area, min_area):
    runs = []
    start = None
    for v, value in enumerate([*hist.tolist(), 0.0]):
        if value > 0 and start is None:
            start = v
        elif value <= 0 and start is not None:
            area = float(np.sum(hist[start:v] * line_area[start:v]))
            if area >= min_area:
                runs.append((start, v, area))
            start = None
    return runs


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 2.0))
def test_runs_and_area_threshold_match_loop(seed, min_area):
    rng = np.random.default_rng(seed)
    hist = rng.uniform(0, 3, (3, 80)) * (rng.uniform(size=(3, 80)) < 0.4)
    hist = smooth(hist, 3)
    area = rng.uniform(0.5, 1.5, (3, 80))
    for k, runs in enumerate(find_runs(hist, area, min_area)):
        got = list(zip(runs.start.tolist(), runs.stop.tolist(), runs.area_m2.tolist(), strict=True))
        ref = reference_runs(hist[k], area[k], min_area)
        assert [g[:2] for g in got] == [r[:2] for r in ref]
        np.testing.assert_allclose([g[2] for g in got], [r[2] for r in ref], rtol=1e-12)


def test_smooth_leaves_zero_windows_exactly_zero():
    h = np.zeros((1, 40))
    h[0, 5] = 1e-3
    h[0, 30] = 7.0
    s = smooth(h, 9)
    assert np.count_nonzero(s) == 18 and s[0, 10] == 0.0 and s[0, 25] == 0.0


# --- step 4: median filter and centroid of the lowest crop --------------------------------------


def test_lowest_crop_centroid_matches_numpy_median_and_moments(fresh, rig, grid):
    plants = field(0.0, seed=5)
    img, _ = syn.render(rig.camera, plants, seed=5, ground=grid, noise=25.0)  # speckled mask
    res = fresh.process(img)
    mask = res.mask
    gy = grid[..., 1]
    for k, y in enumerate(ROW_Y):
        row = res.outputs["rows"][k]
        u0, v0, u1, v1 = row["box_px"]
        inside = (gy[v0:v1, u0:u1] >= y - 0.15) & (gy[v0:v1, u0:u1] <= y + 0.15)
        box = np.where(inside, mask[v0:v1, u0:u1] > 0, False)
        win = np.lib.stride_tricks.sliding_window_view(np.pad(box, 1, mode="edge"), (3, 3))
        filt = (np.median(win, axis=(-2, -1)) > 0.5) & inside
        vs, us = np.nonzero(filt)
        assert row["area_px"] == len(vs)
        assert row["u_px"] == pytest.approx(u0 + us.mean(), abs=1e-9)
        assert row["v_px"] == pytest.approx(v0 + vs.mean(), abs=1e-9)


# --- step 5: template match ---------------------------------------------------------------------


def paper_template_centre(x: list[float], d: float) -> float:
    """Li eqs. (8)-(10) literally, Li's x to the image right; the template centre's abscissa."""
    x1, x2, x3 = x
    m = [x2 >= x1 + d and x3 >= x1 + 2 * d, x1 >= x2 - d and x3 >= x2 + d,
         x1 >= x3 - 2 * d and x2 >= x3 - d]  # fmt: skip
    centres = [x1 + d, x2, x3 - d]
    picked = [c for c, ok in zip(centres, m, strict=True) if ok]
    assert picked, "one of M1..M3 is always 1"
    assert max(picked) - min(picked) < 1e-12
    return picked[0]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-0.12, 0.12), min_size=3, max_size=3))
def test_template_match_is_li_eqs_8_to_10(dev):
    d = 0.5
    x = [-(ROW_Y[k] + dev[k]) for k in range(3)]  # crops in Li's frame (x_w = -machine y)
    offset, used = match_template(np.array(dev))
    assert used == 3
    assert offset == pytest.approx(-paper_template_centre(x, d), abs=1e-12)
    # The matched template never puts a blade line right (machine -y) of its crop.
    assert all(ROW_Y[k] + offset >= ROW_Y[k] + dev[k] - 1e-12 for k in range(3))


def test_template_match_with_missing_rows():
    assert match_template(np.array([0.01, np.nan, 0.03])) == (pytest.approx(0.03), 2)
    off, used = match_template(np.full(3, np.nan))
    assert math.isnan(off) and used == 0


# --- the whole pipeline -------------------------------------------------------------------------


@pytest.mark.parametrize(("offset", "seed"), [(0.0, 11), (0.06, 12), (-0.09, 13)])
def test_nearest_crops_and_lateral_offset(fresh, rig, grid, offset, seed):
    plants = field(offset, seed)
    img, labels = syn.render(rig.camera, plants, seed=seed, ground=grid, texture=12.0)
    first = fresh.process(img)
    assert first.outputs["region_offset_m"] == 0.0
    assert abs(first.outputs["lateral_offset_m"] - offset) < FIRST_FRAME_OFFSET_TOL_M
    res = fresh.process(img)  # regions now follow the rows
    assert res.outputs["region_offset_m"] == pytest.approx(round(offset / 0.005) * 0.005, abs=0.006)
    check_rows(res, plants, labels, offset)
    assert res.outputs["offset_status"] == "matched" and res.outputs["offset_rows_used"] == 3
    assert abs(res.outputs["lateral_offset_m"] - offset) < OFFSET_TOL_M
    assert fresh.lateral_offset_m == res.outputs["lateral_offset_m"]
    # Every crop box is a plant; the lowest of each row is flagged and equals the row output.
    lowest = [p for p in res.plants if p.extra["lowest"] == 1.0]
    assert [(p.u_px, p.x_m) for p in lowest] == [(r["u_px"], r["x_m"]) for r in res.outputs["rows"]]
    assert len(res.plants) >= 9 and all(p.cls == "crop" for p in res.plants)
    truth = [p for p in plants if np.any(labels[:-1] == plants.index(p) + 1)]
    for p in res.plants:  # every box is one of the crops in view (cut ones: partly in view)
        assert (
            p.extra["cut"] == 1.0
            or min(math.hypot(p.x_m - t.x_m, p.y_m - t.y_m) for t in truth) < 0.03
        )
    json.dumps(res.to_json())
    fresh.reset()
    assert fresh.lateral_offset_m == 0.0


def test_lowest_crops_only(rig, grid):
    plants = field(0.02, seed=15)
    img, labels = syn.render(rig.camera, plants, seed=15, ground=grid)
    full = Li2015Pipeline.from_rig(rig)
    lean = Li2015Pipeline.from_rig(rig, Li2015Options(all_crops=False, return_mask=False))
    a, b = [full.process(img) for _ in range(2)][-1], [lean.process(img) for _ in range(2)][-1]
    assert a.outputs == b.outputs and b.mask is None
    assert [p for p in a.plants if p.extra["lowest"]] == list(b.plants) and len(b.plants) == 3
    check_rows(b, plants, labels, 0.02)


def test_inter_row_weeds_outside_the_regions_change_nothing(fresh, rig, grid):
    plants = field(0.02, seed=21)
    rng = np.random.default_rng(21)
    weeds = [
        syn.GroundPlant(rng.uniform(0.2, 1.9), y + rng.normal(0, 0.02), rng.uniform(0.03, 0.06), 4,
                        cls="weed")
        for y in (0.75, 0.25, -0.25, -0.75)
        for _ in range(6)
    ]  # fmt: skip
    clean, labels = syn.render(rig.camera, plants, seed=21, ground=grid)
    weedy, _ = syn.render(rig.camera, plants + weeds, seed=21, ground=grid)
    assert np.count_nonzero(ops.green_dominant_mask(weedy)) > np.count_nonzero(
        ops.green_dominant_mask(clean)) + 5000  # fmt: skip
    a = [fresh.process(clean) for _ in range(2)][-1]
    fresh.reset()
    b = [fresh.process(weedy) for _ in range(2)][-1]
    assert a.outputs == b.outputs
    assert [p.to_json() for p in a.plants] == [p.to_json() for p in b.plants]
    check_rows(b, plants, labels, 0.02)


def test_small_weeds_in_the_row_are_dropped_by_the_area_threshold(fresh, rig, grid):
    plants = field(0.0, seed=31, first_x=(0.35, 0.4))
    crops = list(plants)
    # Weeds (20 mm radius: 0.0013 m^2) in the gaps between the crops of each row.
    weeds = [syn.GroundPlant(p.x_m + 0.22, p.y_m + 0.03, 0.02, lobes=4, cls="weed") for p in crops]
    img, labels = syn.render(rig.camera, crops + weeds, seed=31, ground=grid)
    res = [fresh.process(img) for _ in range(2)][-1]
    check_rows(res, crops + weeds, labels, 0.0)
    for p in res.plants:  # only crops (one far crop is cut by the image top: its centroid moves)
        assert min(math.hypot(p.x_m - c.x_m, p.y_m - c.y_m) for c in crops) < (
            0.05 if p.extra["cut"] else POS_TOL_M
        )


def test_rows_without_crops_and_bare_soil(fresh, rig, grid):
    plants = field(0.04, seed=41, skip_rows=(2,))
    img, _ = syn.render(rig.camera, plants, seed=41, ground=grid)
    res = [fresh.process(img) for _ in range(2)][-1]
    rows = res.outputs["rows"]
    assert rows[0]["found"] and rows[1]["found"] and not rows[2]["found"]
    assert rows[2]["x_m"] is None and rows[2]["crops"] == 0
    assert res.outputs["offset_rows_used"] == 2 and res.outputs["offset_status"] == "matched"
    assert abs(res.outputs["lateral_offset_m"] - 0.04) < OFFSET_TOL_M
    soil, _ = syn.render(rig.camera, [], seed=42, ground=grid, texture=15.0)
    bare = fresh.process(soil)
    assert bare.status == "no_plants" and bare.plants == ()
    assert bare.outputs["offset_status"] == "kept: no crop"
    assert bare.outputs["lateral_offset_m"] == res.outputs["lateral_offset_m"]  # last one kept
    assert not any(r["found"] for r in bare.outputs["rows"])
    json.dumps(bare.to_json())


def test_offset_out_of_range_is_rejected(rig, grid):
    pipe = Li2015Pipeline.from_rig(rig, Li2015Options(max_offset_m=0.03))
    plants = field(0.06, seed=51)
    img, _ = syn.render(rig.camera, plants, seed=51, ground=grid)
    res = pipe.process(img)
    assert res.outputs["offset_status"] == "kept: out of range"
    assert res.outputs["lateral_offset_m"] == 0.0


def test_crop_cut_by_the_image_bottom_is_skipped(rig, grid):
    plants = field(0.0, seed=61, first_x=(0.62, 0.7))
    near = [syn.GroundPlant(0.2, y, 0.08, lobes=5) for y in ROW_Y]  # half below the image
    img, labels = syn.render(rig.camera, near + plants, seed=61, ground=grid)
    pipe = Li2015Pipeline.from_rig(rig)
    res = [pipe.process(img) for _ in range(2)][-1]
    check_rows(res, near + plants, labels, 0.0)
    assert all(r["skipped_cut"] for r in res.outputs["rows"])
    cut = [p for p in res.plants if p.extra["cut"] == 1.0]
    assert len(cut) == 3 and all(p.extra["lowest"] == 0.0 for p in cut)
    paper = Li2015Pipeline.from_rig(rig, Li2015Options.paper())
    res_p = [paper.process(img) for _ in range(2)][-1]
    for r in res_p.outputs["rows"]:  # the paper takes the cut crop: its centroid is pulled away
        assert 0.2 < r["x_m"] < 0.26 and r["v_px"] > 440


def test_paper_settings_otsu_find_the_same_crops(rig, grid):
    plants = field(-0.03, seed=71)
    img, labels = syn.render(rig.camera, plants, seed=71, ground=grid)
    pipe = Li2015Pipeline.from_rig(rig, Li2015Options.paper())
    res = [pipe.process(img) for _ in range(2)][-1]
    check_rows(res, plants, labels, -0.03)
    exg = Li2015Pipeline.from_rig(rig, Li2015Options(index="exg", threshold="otsu"))
    check_rows([exg.process(img) for _ in range(2)][-1], plants, labels, -0.03)


def test_frame_of_another_size_uses_the_scaled_camera(fresh, rig, grid):
    plants = field(0.05, seed=81)
    img, labels = syn.render(rig.camera, plants, seed=81, ground=grid)
    big = cv2.resize(img, (1280, 960), interpolation=cv2.INTER_LINEAR)
    with pytest.warns(UserWarning, match="scaling the camera model by 2"):
        res = [fresh.process(big) for _ in range(2)][-1]
    check_rows(res, plants, labels, 0.05)
    assert abs(res.outputs["lateral_offset_m"] - 0.05) < OFFSET_TOL_M
    assert res.mask is not None and res.mask.shape == (960, 1280)
    back = fresh.process(img)  # the rig size again: no warning, same answers
    check_rows(back, plants, labels, 0.05)


def test_bad_frames_never_raise(fresh):
    good = np.full((480, 640, 3), 90, np.uint8)
    good[0, 0] = 10
    bad = {
        "float": good.astype(np.float32),
        "2-D": good[..., 0],
        "black": np.zeros((480, 640, 3), np.uint8),
        "saturated": np.full((480, 640, 3), 255, np.uint8),
        "uniform": np.full((480, 640, 3), 77, np.uint8),
        "tiny": np.zeros((4, 4, 3), np.uint8) + np.arange(3, dtype=np.uint8),
        "empty": np.zeros((0, 0, 3), np.uint8),
        "four channels": np.zeros((480, 640, 4), np.uint8),
        "not an array": [[1, 2, 3]],
        "none": None,
    }
    for name, frame in bad.items():
        res = fresh.process(frame)
        assert res.status == "bad_frame" and res.message, name
    assert "black" in fresh.process(bad["black"]).message
    assert fresh.process(good).status == "no_plants"


def test_small_valid_frame_is_handled(fresh):
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
    with pytest.warns(UserWarning, match="scaling"):
        res = fresh.process(frame)
    assert res.status in ("ok", "no_plants")
    json.dumps(res.to_json())


def test_options_are_validated(rig):
    with pytest.raises(ValueError, match="index"):
        Li2015Options(index="ndvi")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="median_ksize"):
        Li2015Options(median_ksize=4)
    with pytest.raises(ValueError, match="offset_step_m"):
        Li2015Options(offset_step_m=0.0)
    with pytest.raises(ValueError, match="min_crop_area_m2"):
        Li2015Options(min_crop_area_m2=-1.0)
    with pytest.raises(ValueError, match="overlap"):
        Li2015Pipeline.from_rig(rig, Li2015Options(region_half_width_m=0.3))
    assert Li2015Options.paper().threshold == "otsu"


@pytest.mark.skipif(not (DATA / "carrotweed").is_dir(), reason="../shared/data is absent")
def test_real_carrotweed_frames_run(fresh):
    for path in sorted((DATA / "carrotweed" / "images").glob("*.png"))[:3]:
        img = cv2.resize(cv2.imread(str(path)), (640, 480), interpolation=cv2.INTER_AREA)
        res = fresh.process(img)
        assert res.status in ("ok", "no_plants")
        json.dumps(res.to_json())
