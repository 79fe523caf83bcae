"""Tests of the Xiong 2017 weed-centroid pipeline (sec. 2.3.2, Fig. 5) on synthetic frames of the
Xiong rig (downward camera 0.5 m up, fx = fy = 500 px: 1 mm/px on the ground).

Tolerances. The frames are rendered through the camera model the pipeline inverts (an affine map
at zero tilt), and the rendered plants are symmetric about their centres, so an isolated weed's
pixel centroid is off its centre only by boundary quantisation: <= 0.2 mm over 12 random fields
(84 weeds, 8-15 mm). We assert 0.5 mm (half a pixel). A weed touching a crop loses the part the
crop's dilation (1.5x the erosion radius) reaches, so its centroid moves away from the crop:
1.5-4.5 mm over those fields. We assert 5 mm: within the smallest weed's radius (8 mm), so the laser
still lands on the weed (the paper's laser error: 1.97 mm mean). Crops gain absorbed weed parts
and lose what touching weeds cover: <= 2.0 mm over those fields (3.1 mm over 24); we assert 3.5 mm.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from wdopt import rigs
from wdopt.models import camera as cm
from wdopt.vision import (
    HsvColourModel,
    ShapeRule,
    Xiong2017Options,
    Xiong2017Pipeline,
    fit_shape_rule,
    ops,
    pixel_ground_grid,
    score_separation,
    train_hsv_from_mask,
    train_hsv_from_points,
)
from wdopt.vision import synthetic as syn
from wdopt.vision._xiong2017_colour import HsvMasker, codes_to_unit, hsv_codes
from wdopt.vision._xiong2017_separate import Separator, find_objects
from wdopt.vision._xiong2017_shape import contour_descriptors, convex_pixel_count
from wdopt.vision.xiong2017 import mask_descriptors

ROOT = Path(__file__).resolve().parents[2]
ISOLATED_TOL_M = 0.0005
TOUCHING_TOL_M = 0.005
CROP_TOL_M = 0.0035
P = syn.GroundPlant


@pytest.fixture(scope="module")
def cam() -> cm.PinholeCamera:
    camera = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml").camera
    assert camera is not None
    return camera


@pytest.fixture(scope="module")
def grid(cam: cm.PinholeCamera) -> np.ndarray:
    return pixel_ground_grid(cam)


@pytest.fixture(scope="module")
def pipe(cam: cm.PinholeCamera) -> Xiong2017Pipeline:
    return Xiong2017Pipeline(cam)


def _reach(p: syn.GroundPlant, phi: float) -> float:
    """The synthetic plant's radius in direction phi (synthetic.plant_masks' lobe formula)."""
    if not p.lobes:
        return p.radius_m
    return p.radius_m * (0.45 + 0.55 * abs(math.cos(0.5 * p.lobes * (phi - p.rotation_rad))))


def _touching(crop: syn.GroundPlant, phi: float, r: float, rot: float) -> syn.GroundPlant:
    """A three-lobed weed of radius r whose outline overlaps the crop's by 2 mm along phi."""
    w = P(0.0, 0.0, r, 3, "weed", rot)
    d = _reach(crop, phi) + _reach(w, phi + math.pi) - 0.002
    return P(crop.x_m + d * math.cos(phi), crop.y_m + d * math.sin(phi), r, 3, "weed", rot)


def _field(seed: int) -> tuple[list, list, list]:
    """Three lobed crops (40-60 mm, 5-6 lobes), seven isolated weeds (8-15 mm, 70 % clover-like
    three-lobed, the rest 8 mm discs) and two weeds touching a crop: one at a lobe tip, one on a
    lobe's flank halfway to the gap."""
    rng = np.random.default_rng(seed)
    crops = [
        P(
            cx + rng.uniform(-0.02, 0.02),
            cy + rng.uniform(-0.02, 0.02),
            rng.uniform(0.04, 0.06),
            int(rng.integers(5, 7)),
            "crop",
            rng.uniform(0, 2 * math.pi),
        )
        for cx, cy in ((0.12, -0.16), (0.12, 0.14), (-0.11, 0.0))
    ]
    touching = []
    for c, offset in zip(crops[:2], (0.0, 0.5), strict=True):
        phi = c.rotation_rad + 2 * math.pi * int(rng.integers(c.lobes)) / c.lobes
        phi += offset * math.pi / c.lobes
        touching.append(_touching(c, phi, rng.uniform(0.008, 0.012), rng.uniform(0, 2 * math.pi)))
    weeds: list[syn.GroundPlant] = []
    while len(weeds) < 7:
        x, y, r = rng.uniform(-0.21, 0.21), rng.uniform(-0.29, 0.29), rng.uniform(0.008, 0.015)
        lobes = 3 if rng.random() < 0.7 else 0
        r = r if lobes else 0.008
        clear = all(math.hypot(x - c.x_m, y - c.y_m) > c.radius_m + r + 0.01 for c in crops)
        clear &= all(
            math.hypot(x - w.x_m, y - w.y_m) > w.radius_m + r + 0.01 for w in weeds + touching
        )
        if clear:
            weeds.append(P(x, y, r, lobes, "weed", rng.uniform(0, 2 * math.pi)))
    return crops, weeds, touching


def _nearest_m(plants: list, x: float, y: float) -> float:
    return min((math.hypot(p.x_m - x, p.y_m - y) for p in plants), default=math.inf)


# --- Step 1: HSV colour training --------------------------------------------------------------


def _matlab_rgb2hsv(bgr: np.ndarray) -> np.ndarray:
    """MATLAB rgb2hsv on a BGR uint8 image, float64, every channel in [0, 1]."""
    f = bgr.astype(np.float64) / 255.0
    b, g, r = f[..., 0], f[..., 1], f[..., 2]
    mx, mn = f.max(-1), f.min(-1)
    d = mx - mn
    safe = np.where(d > 0, d, 1.0)
    h = np.where(
        mx == r,
        ((g - b) / safe) % 6.0,
        np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0),
    )
    h = np.where(d > 0, h / 6.0, 0.0)
    s = np.where(mx > 0, d / np.where(mx > 0, mx, 1.0), 0.0)
    return np.stack([h, s, mx], axis=-1)


def _box_reference(hsv: np.ndarray, model: HsvColourModel) -> np.ndarray:
    """The paper's test in numpy: within +-tol of any sample on H (circular), S and V."""
    out = np.zeros(hsv.shape[:2], bool)
    tol = model.tolerance + 1e-9
    for h, s, v in model.samples:
        dh = np.abs((hsv[..., 0] - h + 0.5) % 1.0 - 0.5)
        out |= (dh <= tol) & (np.abs(hsv[..., 1] - s) <= tol) & (np.abs(hsv[..., 2] - v) <= tol)
    return out


# Samples on both sides of red (hue 0 = 1), a green and a dark one; eleven samples use two groups
# of the bit tables.
MODEL = HsvColourModel(
    (
        (0.02, 0.6, 0.5),
        (0.97, 0.4, 0.7),
        (0.3, 0.7, 0.6),
        (0.55, 0.2, 0.15),
        (0.08, 0.9, 0.9),
        (0.45, 0.5, 0.4),
        (0.75, 0.3, 0.3),
        (0.62, 0.8, 0.8),
        (0.9, 0.6, 0.4),
        (0.2, 0.3, 0.9),
        (0.99, 0.95, 0.1),
    )
)


def _random_bgr(seed: int = 0, shape: tuple[int, int] = (120, 160)) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(*shape, 3), dtype=np.uint8)


def test_hsv_box_test_matches_numpy_on_the_same_codes():
    bgr = _random_bgr()
    ours = HsvMasker(MODEL)(bgr) > 0
    ref = _box_reference(codes_to_unit(hsv_codes(bgr)), MODEL)
    np.testing.assert_array_equal(ours, ref)
    assert 0.05 < ref.mean() < 0.95


def test_hsv_box_test_matches_matlab_float_hsv_up_to_the_8_bit_quantisation():
    bgr = _random_bgr(1, (200, 200))
    ours = HsvMasker(MODEL)(bgr) > 0
    exact = _matlab_rgb2hsv(bgr)
    ref = _box_reference(exact, MODEL)
    differ = ours != ref
    assert differ.mean() < 0.01
    # Every disagreeing pixel lies within the code error (H 0.64/256, S 0.53/255) of a box face.
    tol = MODEL.tolerance
    near = np.zeros(bgr.shape[:2], bool)
    for h, s, _ in MODEL.samples:
        dh = np.abs((exact[..., 0] - h + 0.5) % 1.0 - 0.5)
        near |= np.abs(dh - tol) <= 0.65 / 256 + 1e-9
        near |= np.abs(np.abs(exact[..., 1] - s) - tol) <= 0.53 / 255 + 1e-9
    assert near[differ].all()


def test_hsv_hue_wraps_around_red():
    model = HsvColourModel(((0.98, 0.5, 0.5),), tolerance=0.1)
    hue = np.array([0.05, 0.075, 0.09, 0.12, 0.85, 0.87, 0.9])
    hsv = np.stack([hue * 360.0, np.full(7, 0.5), np.full(7, 0.5)], -1)  # OpenCV float HSV
    bgr = cv2.cvtColor(hsv[None].astype(np.float32), cv2.COLOR_HSV2BGR)
    bgr8 = np.clip(np.rint(bgr * 255.0), 0, 255).astype(np.uint8)
    inside = HsvMasker(model)(bgr8)[0] > 0
    np.testing.assert_array_equal(inside, [True, True, False, False, False, False, True])


def test_train_from_points_samples_the_clicked_pixels(cam, grid):
    plants = [P(0.05, 0.1, 0.05, 5, "crop"), P(-0.08, -0.1, 0.012, 3, "weed")]
    bgr, _ = syn.render(cam, plants, ground=grid, texture=12)
    uv = np.asarray(cm.ground_to_image(cam, np.array([[0.05, 0.1], [-0.08, -0.1]])))
    model = train_hsv_from_points(bgr, uv)
    exact = codes_to_unit(hsv_codes(bgr))
    for (u, v), sample in zip(np.rint(uv).astype(int), model.samples, strict=True):
        np.testing.assert_allclose(sample, exact[v, u], atol=1e-12)
    assert model.tolerance == 0.1
    smooth = train_hsv_from_points(bgr, uv, window_px=5)
    assert len(smooth.samples) == 2
    with pytest.raises(ValueError, match="outside the 640x480 px frame"):
        train_hsv_from_points(bgr, [(700.0, 10.0)])
    with pytest.raises(ValueError, match="at least one"):
        train_hsv_from_points(bgr, np.zeros((0, 2)))
    with pytest.raises(ValueError, match="window_px must be odd"):
        train_hsv_from_points(bgr, uv, window_px=2)


def test_train_from_mask_is_seeded_and_samples_plant_pixels(cam, grid):
    bgr, lab = syn.render(cam, [P(0.0, 0.0, 0.05, 5, "crop")], ground=grid)
    a = train_hsv_from_mask(bgr, lab > 0, k=5, seed=3)
    b = train_hsv_from_mask(bgr, lab > 0, k=5, seed=3)
    c = train_hsv_from_mask(bgr, lab > 0, k=5, seed=4)
    assert a == b and a != c and len(a.samples) == 5
    mask = HsvMasker(a)(bgr) > 0
    assert (mask & (lab > 0)).sum() / (lab > 0).sum() > 0.95  # the plant's colour is in the box
    assert (mask & (lab == 0)).sum() / (lab == 0).sum() < 0.01  # the soil's is not
    with pytest.raises(ValueError, match="no plant pixel"):
        train_hsv_from_mask(bgr, np.zeros(lab.shape, bool))
    with pytest.raises(ValueError, match="mask is"):
        train_hsv_from_mask(bgr, np.ones((4, 4), bool))


def test_colour_model_validates():
    with pytest.raises(ValueError, match="at least one sample"):
        HsvColourModel(())
    with pytest.raises(ValueError, match=r"sample 0 must be \(h, s, v\) in \[0, 1\]"):
        HsvColourModel(((1.2, 0.5, 0.5),))
    with pytest.raises(ValueError, match="tolerance must be in"):
        HsvColourModel(((0.2, 0.5, 0.5),), tolerance=0.0)


# --- Step 2: median filter and hole filling ---------------------------------------------------


def _median3_reference(mask: np.ndarray) -> np.ndarray:
    p = np.pad(mask > 0, 1, mode="edge").astype(np.uint8)
    h, w = mask.shape
    votes = sum(p[dy : dy + h, dx : dx + w] for dy in range(3) for dx in range(3))
    return votes >= 5


def _fill_reference(mask: np.ndarray) -> np.ndarray:
    """Holes = soil not 4-connected to the border (MATLAB imfill 'holes'), by repeated growth."""
    soil = mask == 0
    reach = np.zeros_like(soil)
    reach[0, :], reach[-1, :], reach[:, 0], reach[:, -1] = (
        soil[0],
        soil[-1],
        soil[:, 0],
        soil[:, -1],
    )
    while True:
        grown = reach.copy()
        grown[1:] |= reach[:-1]
        grown[:-1] |= reach[1:]
        grown[:, 1:] |= reach[:, :-1]
        grown[:, :-1] |= reach[:, 1:]
        grown &= soil
        if (grown == reach).all():
            return ~reach
        reach = grown


def test_clean_matches_numpy_median_and_imfill():
    rng = np.random.default_rng(5)
    raw = np.zeros((90, 110), np.uint8)
    for _ in range(6):
        cv2.circle(
            raw, tuple(int(c) for c in rng.integers(10, 90, 2)), int(rng.integers(5, 16)), 255, 3
        )
    raw[rng.random(raw.shape) < 0.05] ^= 255  # salt and pepper
    sep = Separator(*raw.shape)
    ours = sep.clean(raw, median_px=3, fill_holes=True) > 0
    np.testing.assert_array_equal(ours, _fill_reference(_median3_reference(raw)))
    np.testing.assert_array_equal(sep.clean(raw, median_px=1, fill_holes=False) > 0, raw > 0)


# --- Step 3: erosion, dilation, separation ----------------------------------------------------


def _exact_distance(mask: np.ndarray) -> np.ndarray:
    """Euclidean distance of every pixel to the nearest soil pixel (outside the image: plant)."""
    soil = np.argwhere(mask == 0).astype(float)
    pts = np.argwhere(np.ones(mask.shape, bool)).astype(float)
    if len(soil) == 0:
        return np.full(mask.shape, np.inf)
    d = np.sqrt(((pts[:, None, :] - soil[None, :, :]) ** 2).sum(-1)).min(1)
    return d.reshape(mask.shape)


def _shift_morphology(mask: np.ndarray, r: float, *, erode: bool) -> np.ndarray:
    """Erode (outside = plant) or dilate (outside = soil) by the disc {|q| <= r}, by shifts."""
    m = mask > 0
    k = math.floor(r)
    pad = np.pad(m, k, constant_values=erode)
    h, w = m.shape
    out = np.ones_like(m) if erode else np.zeros_like(m)
    for dy in range(-k, k + 1):
        for dx in range(-k, k + 1):
            if dx * dx + dy * dy <= r * r:
                view = pad[k + dy : k + dy + h, k + dx : k + dx + w]
                out = out & view if erode else out | view
    return out


def _blobs(seed: int, shape: tuple[int, int] = (64, 72)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    m = np.zeros(shape, np.uint8)
    for _ in range(5):
        centre = (int(rng.integers(0, shape[1])), int(rng.integers(0, shape[0])))
        axes = (int(rng.integers(4, 20)), int(rng.integers(4, 14)))
        cv2.ellipse(m, centre, axes, float(rng.uniform(0, 180)), 0, 360, 255, -1)
    return m


@pytest.mark.parametrize("r", [2.0, 3.5, 6.0, 9.0])
def test_erosion_is_a_disc_erosion_up_to_the_chamfer_error(r):
    mask = _blobs(int(r))
    exact = _exact_distance(mask)
    # A disc erosion keeps exactly the pixels farther than r from soil ...
    np.testing.assert_array_equal(_shift_morphology(mask, r, erode=True), exact > r)
    sep = Separator(*mask.shape)
    sep.clean(mask, median_px=1, fill_holes=False)
    sep.split(r, r, have_dt=False)
    ours = sep.core > 0
    # ... and ours does, but where the 5x5 chamfer distance (<= 2 % off) straddles r.
    differ = ours != (exact > r)
    assert np.all(np.abs(exact[differ] - r) <= 0.02 * r + 0.05)
    assert differ.mean() < 0.02


@pytest.mark.parametrize("radius", [3.0, 7.5, 12.0])
def test_dilation_is_a_disc_dilation_up_to_the_chamfer_error(radius):
    core = _blobs(20 + int(radius), (80, 96)) > 0
    core &= _shift_morphology(core.astype(np.uint8), 4.0, erode=True)  # a few small blobs
    sep = Separator(*core.shape)
    sep.core[:] = np.where(core, 255, 0)
    sep._dilate_core(radius)
    ours = sep._tmp > 0
    ref = _shift_morphology(core.astype(np.uint8), radius, erode=False)
    exact = _exact_distance(np.where(core, 0, 255).astype(np.uint8))  # distance to the core
    np.testing.assert_array_equal(ref, exact <= radius)
    differ = ours != ref
    assert np.all(np.abs(exact[differ] - radius) <= 0.02 * radius + 0.05)
    assert differ.mean() < 0.02


@pytest.mark.parametrize(("r", "ratio"), [(3.0, 1.5), (5.0, 2.0), (6.5, 1.3)])
def test_separation_matches_numpy_erode_dilate_multiply_subtract(r, ratio):
    mask = _blobs(10 + int(r), (80, 96))
    core = _shift_morphology(mask, r, erode=True)  # Fig. 5(d)
    grown = _shift_morphology(core.astype(np.uint8), ratio * r, erode=False)  # (e)
    crop_ref = grown & (mask > 0)  # (f) = (e) x (c)
    weed_ref = (mask > 0) & ~crop_ref  # (g) = (c) - (f)
    sep = Separator(*mask.shape)
    sep.clean(mask, median_px=1, fill_holes=False)
    sep.split(r, ratio * r, have_dt=False)
    crop, weed = sep.crop > 0, sep.weed > 0
    assert not (crop & weed).any()
    np.testing.assert_array_equal(crop | weed, mask > 0)
    # The chamfer distance moves the two disc boundaries by <= 2 % of their radii.
    assert (crop != crop_ref).mean() < 0.01 and (weed != weed_ref).mean() < 0.01


def test_dilation_box_union_equals_the_full_frame_distance_transform():
    mask = _blobs(7, (120, 150))
    sep = Separator(*mask.shape)
    sep.clean(mask, median_px=1, fill_holes=False)
    sep.split(4.0, 9.0, have_dt=False)
    inv = cv2.bitwise_not(sep.core)
    full = cv2.distanceTransform(inv, cv2.DIST_L2, 5) <= 9.0
    np.testing.assert_array_equal(sep.crop > 0, full & (mask > 0))


def test_auto_radius_is_the_largest_inscribed_radius_of_isolated_weed_sized_objects():
    m = np.zeros((200, 260), np.uint8)
    cv2.circle(m, (40, 40), 6, 255, -1)
    cv2.circle(m, (100, 50), 9, 255, -1)
    cv2.circle(m, (180, 120), 45, 255, -1)  # a crop: larger than weed_max_area
    cv2.circle(m, (0, 190), 14, 255, -1)  # weed-sized but cut by the frame edge: ignored
    cv2.circle(m, (230, 20), 1, 255, -1)  # below min_area: ignored
    sep = Separator(*m.shape)
    sep.clean(m, median_px=1, fill_holes=True)
    r = sep.auto_radius(min_area_px=40, weed_max_area_px=1000)
    assert r is not None
    dt = cv2.distanceTransform(m, cv2.DIST_L2, 5)
    assert r == pytest.approx(dt[50, 100])  # the 9 px disc's centre
    assert 9.0 <= r <= 10.5
    for radius, weeds in ((r, 0), (r - 0.5, 1)):
        sep.split(radius, radius, have_dt=True)
        core = find_objects(sep.core, 1)
        # The crop's core, the edge-cut disc's (its outside counts as plant), the 9 px disc's.
        assert len(core.areas_px) == 2 + weeds
    empty = Separator(*m.shape)
    empty.clean(np.where(m > 0, 0, 0).astype(np.uint8), median_px=1, fill_holes=True)
    assert empty.auto_radius(min_area_px=40, weed_max_area_px=1000) is None


@pytest.mark.parametrize("many", [False, True])
def test_find_objects_matches_connected_components(many):
    mask = _blobs(3, (100, 120))
    cv2.circle(mask, (60, 50), 30, 255, 3)  # a ring with a hole, and an object inside it
    cv2.circle(mask, (60, 50), 5, 255, -1)
    if many:  # more candidates than the per-object path takes: one labelling pass instead
        mask = np.vstack([mask, np.zeros((20, 120), np.uint8)])
        for k in range(20):
            cv2.circle(mask, (6 + 11 * (k % 10), 105 + 8 * (k // 10)), 2, 255, -1)
    objs = find_objects(mask, 10)
    b = ops.blobs(mask, min_area_px=10)
    assert len(b.areas_px) > 12 if many else len(b.areas_px) <= 12
    order = np.lexsort((b.centroids_px[:, 1], b.centroids_px[:, 0]))
    mine = np.lexsort((objs.centroids_px[:, 1], objs.centroids_px[:, 0]))
    np.testing.assert_array_equal(objs.areas_px[mine], b.areas_px[order])
    np.testing.assert_allclose(objs.centroids_px[mine], b.centroids_px[order], atol=1e-9)


# --- Step 4: shape descriptors and the rule ---------------------------------------------------


def _canvas() -> np.ndarray:
    return np.zeros((161, 161), np.uint8)


@pytest.mark.parametrize("r", [12, 20, 40, 70])
def test_disc_has_compactness_one_and_solidity_one(r):
    m = _canvas()
    cv2.circle(m, (80, 80), r, 255, -1)
    s, c = mask_descriptors(m)
    assert s == pytest.approx(1.0, abs=1e-12)
    assert 1.0 <= c <= 1.05


@pytest.mark.parametrize(("side", "angle"), [(10, 0.0), (40, 0.0), (50, 20.0), (80, 33.0)])
def test_square_has_compactness_four_over_pi(side, angle):
    m = _canvas()
    box = cv2.boxPoints(((80.0, 80.0), (side, side), angle))
    cv2.fillConvexPoly(m, np.rint(box).astype(np.int32), 255)
    s, c = mask_descriptors(m)
    assert c == pytest.approx(4.0 / math.pi, rel=0.01)
    assert s > 0.98


def test_solidity_of_an_l_shape_matches_a_brute_force_hull_count():
    m = _canvas()
    m[20:100, 20:40] = 255
    m[80:100, 20:120] = 255
    s, c = mask_descriptors(m)
    pts = np.argwhere(m > 0)[:, ::-1].astype(np.int32)
    hull = cv2.convexHull(pts).astype(np.float32)
    n_hull = sum(
        cv2.pointPolygonTest(hull, (float(x), float(y)), False) >= 0
        for y in range(m.shape[0])
        for x in range(m.shape[1])
    )
    assert convex_pixel_count(pts) == n_hull
    assert s == pytest.approx((m > 0).sum() / n_hull, rel=1e-12)
    # Compactness of the L polygon through the boundary pixel centres (outer sides 99 and 79, a
    # diagonal step at the inner corner, as an 8-connected trace goes): 3.327. The 1 px polygon
    # simplification cuts that half-pixel step (3.287): within 2 %.
    poly_p = 2 * (99 + 79) - 2 + math.sqrt(2)
    poly_a = 99 * 19 + 19 * 60 + 0.5
    assert c == pytest.approx(poly_p**2 / (4 * math.pi * poly_a), rel=0.02)


def test_descriptors_of_a_line_stay_finite():
    contour = np.array([[[5, 5]], [[15, 5]]], np.int32)
    s, c = contour_descriptors(contour, 11.0)
    assert s == 1.0 and math.isfinite(c)


def _shape_set(cam, grid):
    """Dicot-like (discs, two lobes) and clover-like (three, four lobes) plants of similar size."""
    rng = np.random.default_rng(0)
    plants, is_weed = [], []
    for i in range(16):
        weed = i % 2 == 1
        lobes = int(rng.choice([3, 4])) if weed else int(rng.choice([0, 2]))
        plants.append(P(0.0, 0.0, rng.uniform(0.012, 0.03), lobes, "weed", rng.uniform(0, 6.3)))
        is_weed.append(weed)
    desc = []
    for p in plants:
        _, lab = syn.render(cam, [p], ground=grid)
        desc.append(mask_descriptors(lab > 0))
    s, c = np.array(desc).T
    return s, c, np.array(is_weed)


def test_default_rule_and_a_fitted_rule_separate_dicot_and_clover_shapes(cam, grid):
    s, c, weed = _shape_set(cam, grid)
    # The paper's ordering: clover more compact (in P^2/4piA terms) and less solid.
    assert c[weed].mean() > c[~weed].mean() and s[weed].mean() < s[~weed].mean()
    np.testing.assert_array_equal(ShapeRule().is_weed(s, c), weed)
    rule = fit_shape_rule(s, c, weed)
    np.testing.assert_array_equal(rule.is_weed(s, c), weed)
    assert rule.w_compactness > 0 > rule.w_solidity
    with pytest.raises(ValueError, match="both classes"):
        fit_shape_rule(s, c, np.ones_like(weed))
    with pytest.raises(ValueError, match="lengths differ"):
        fit_shape_rule(s, c[:-1], weed)


# --- The pipeline -----------------------------------------------------------------------------


def test_fields_weeds_found_crops_kept_touching_weeds_separated(pipe, cam, grid):
    found = {"tip": 0, "flank": 0}
    for seed in range(12):
        crops, weeds, touching = _field(seed)
        plants = crops + weeds + touching
        bgr, lab = syn.render(cam, plants, ground=grid, texture=12, seed=seed)
        result = pipe.process(bgr)
        assert result.status == "ok"
        pw = [p for p in result.plants if p.cls == "weed"]
        pc = [p for p in result.plants if p.cls == "crop"]
        for w in weeds:
            assert _nearest_m(pw, w.x_m, w.y_m) <= ISOLATED_TOL_M, (seed, w)
        for c in crops:
            assert _nearest_m(pc, c.x_m, c.y_m) <= CROP_TOL_M, (seed, c)
        assert len(pc) == len(crops)
        # No weed reported on a crop or on soil: every weed centroid lies on a true weed.
        for p in pw:
            label = lab[round(p.v_px), round(p.u_px)]
            assert label > 0 and plants[label - 1].cls == "weed", (seed, p)
        for kind, t in zip(("tip", "flank"), touching, strict=True):
            found[kind] += _nearest_m(pw, t.x_m, t.y_m) <= TOUCHING_TOL_M
    # The paper restores crops "excluding small touching parts": a weed touching a lobe tip is
    # found (11 of 12 here), one on a lobe's flank less often (5 of 12; 2 more leave a piece
    # 5-8 mm off centre): the dilation reaches past its centre. A clover touching with its gap
    # around a lobe tip is absorbed whole (see the next test).
    assert found["tip"] >= 10 and found["flank"] >= 4, found


def test_two_weeds_touching_one_crop_come_out_as_two_weeds(pipe, cam, grid):
    crop = P(0.0, 0.0, 0.05, 5, "crop", 0.0)
    # Clovers touching two lobe tips with a leaf tip of their own (rotation 1.0 rad).
    tips = [_touching(crop, phi, 0.01, 1.0) for phi in (0.0, 4 * math.pi / 5)]
    bgr, lab = syn.render(cam, [crop, *tips], ground=grid, texture=12)
    assert len(ops.blobs(((lab > 0) * 255).astype(np.uint8)).areas_px) == 1  # one blob
    result = pipe.process(bgr)
    pw = [p for p in result.plants if p.cls == "weed"]
    pc = [p for p in result.plants if p.cls == "crop"]
    assert len(pw) == 2 and len(pc) == 1
    for t in tips:
        assert _nearest_m(pw, t.x_m, t.y_m) <= TOUCHING_TOL_M
    assert _nearest_m(pc, 0.0, 0.0) <= CROP_TOL_M
    # No isolated weed to size the erosion on: the fallback radius, 8 mm = 8 px.
    assert result.outputs["erosion_radius_px"] == pytest.approx(8.0, rel=1e-6)
    # The method's limit: the same clovers turned to hold the lobe tip in their gap make a
    # junction thicker than the erosion, so the dilation takes them into the crop.
    gaps = [_touching(crop, phi, 0.01, 0.0) for phi in (0.0, 4 * math.pi / 5)]
    bgr, _ = syn.render(cam, [crop, *gaps], ground=grid, texture=12)
    assert pipe.process(bgr).outputs["n_weeds"] < 2


def test_plant_fields_map_through_the_camera_and_serialise(pipe, cam, grid):
    crops, weeds, touching = _field(0)
    bgr, _ = syn.render(cam, crops + weeds + touching, ground=grid, texture=12)
    result = pipe.process(bgr)
    uv = np.array([[p.u_px, p.v_px] for p in result.plants])
    xy = np.asarray(cm.image_to_ground(cam, uv))
    np.testing.assert_allclose([[p.x_m, p.y_m] for p in result.plants], xy, atol=1e-9)
    for p in result.plants:
        assert set(p.extra) == {"solidity", "compactness"}
        assert 0.0 < p.extra["solidity"] <= 1.0 and p.extra["compactness"] >= 0.9
    out = result.outputs
    assert out["n_weeds"] == sum(p.cls == "weed" for p in result.plants) and out["n_crops"] == 3
    assert out["erosion_auto"] and out["dilation_radius_px"] == pytest.approx(
        1.5 * out["erosion_radius_px"], rel=1e-3
    )
    json.dumps(result.to_json())
    assert result.mask is not None and result.mask.shape == (480, 640)


def test_hsv_trained_from_five_points_gives_the_same_weeds(cam, grid):
    crops, weeds, touching = _field(1)
    bgr, _ = syn.render(cam, crops + weeds + touching, ground=grid, texture=12, seed=1)
    # The paper's five clicks: the three crop centres and two weed centres.
    picks = [(c.x_m, c.y_m) for c in crops] + [(w.x_m, w.y_m) for w in weeds[:2]]
    uv = np.asarray(cm.ground_to_image(cam, np.array(picks)))
    opts = Xiong2017Options(hsv=train_hsv_from_points(bgr, uv))
    assert opts.uses_hsv
    result = Xiong2017Pipeline(cam, opts).process(bgr)
    pw = [p for p in result.plants if p.cls == "weed"]
    for w in weeds:
        assert _nearest_m(pw, w.x_m, w.y_m) <= ISOLATED_TOL_M
    assert sum(p.cls == "crop" for p in result.plants) == 3


def test_fixed_erosion_radius_and_the_shape_option(cam, grid):
    crop = P(0.1, 0.1, 0.05, 5, "crop", 0.0)
    clover = P(-0.1, -0.1, 0.02, 4, "weed", 0.2)
    leaf = P(-0.1, 0.15, 0.02, 2, "crop", 0.5)  # a dicot-like weed-sized plant: crop by shape
    tip = _touching(crop, 0.0, 0.01, 1.0)
    bgr, _ = syn.render(cam, [crop, clover, leaf, tip], ground=grid, texture=12)
    opts = Xiong2017Options(erosion_radius_m=0.006, isolated_by="shape")
    result = Xiong2017Pipeline(cam, opts).process(bgr)
    assert result.outputs["erosion_radius_px"] == pytest.approx(6.0, rel=1e-6)
    assert not result.outputs["erosion_auto"]
    by_class = {c: [p for p in result.plants if p.cls == c] for c in ("crop", "weed")}
    assert _nearest_m(by_class["weed"], clover.x_m, clover.y_m) <= ISOLATED_TOL_M
    assert _nearest_m(by_class["crop"], leaf.x_m, leaf.y_m) <= ISOLATED_TOL_M
    # The touching pair keeps its erosion/dilation classes.
    assert _nearest_m(by_class["weed"], tip.x_m, tip.y_m) <= TOUCHING_TOL_M
    assert _nearest_m(by_class["crop"], crop.x_m, crop.y_m) <= CROP_TOL_M
    _, masks = Xiong2017Pipeline(cam, opts).analyse(bgr)
    assert masks is not None and not (masks.crop & masks.weed).any()


@pytest.mark.parametrize(
    ("frame", "message"),
    [
        (np.zeros((480, 640, 3), np.float32), "uint8"),
        (np.zeros((480, 640), np.uint8), "HxWx3"),
        (np.zeros((480, 640, 3), np.uint8), "black"),
        (np.full((480, 640, 3), 255, np.uint8), "saturated"),
        (np.full((480, 640, 3), 90, np.uint8), "uniform"),
        (np.zeros((4, 4, 3), np.uint8), "too small"),
        (np.zeros((0, 0, 3), np.uint8), "too small"),
        (None, "numpy image"),
        ([[1, 2, 3]], "numpy image"),
    ],
)
def test_bad_frames_are_reported_not_raised(pipe, frame, message):
    result = pipe.process(frame)
    assert result.status == "bad_frame" and message in result.message
    result, masks = pipe.analyse(frame)
    assert result.status == "bad_frame" and masks is None


def test_bare_soil_has_no_plants(pipe, cam, grid):
    bgr, _ = syn.render(cam, [], ground=grid, texture=20, seed=3)
    result = pipe.process(bgr)
    assert result.status == "no_plants" and result.plants == ()
    assert result.outputs["n_weeds"] == 0


def test_another_frame_size_rebuilds_for_the_scaled_camera(cam):
    small = cm.PinholeCamera(
        fx_px=250.0,
        fy_px=250.0,
        cx_px=159.5,
        cy_px=119.5,
        mount_height_m=0.5,
        tilt_rad=0.0,
        image_width_px=320,
        image_height_px=240,
    )
    weed = P(0.05, -0.08, 0.012, 3, "weed", 0.0)
    bgr, _ = syn.render(small, [P(0.0, 0.1, 0.05, 5, "crop"), weed], texture=8)
    p = Xiong2017Pipeline(cam)
    with pytest.warns(UserWarning, match="scaling the camera model by 0.5"):
        result = p.process(bgr)
    assert p.metres_per_px == pytest.approx(0.002, rel=1e-9)
    pw = [q for q in result.plants if q.cls == "weed"]
    assert _nearest_m(pw, weed.x_m, weed.y_m) <= 2 * ISOLATED_TOL_M  # 2 mm pixels
    full, _ = syn.render(cam, [weed], texture=8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p.process(bgr)  # built once: no second warning
        assert p.process(full).outputs["n_weeds"] == 1  # back to the rig's size, still built
        assert p.process(bgr).outputs["n_weeds"] == 1
    assert p.metres_per_px == pytest.approx(0.002, rel=1e-9)


def test_small_and_strided_frames_never_raise(cam):
    p = Xiong2017Pipeline(cam)
    rng = np.random.default_rng(0)
    for h, w in ((8, 8), (9, 13), (30, 17)):
        frame = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        with pytest.warns(UserWarning, match="scaling"):
            assert p.process(frame).status in ("ok", "no_plants")
    big = rng.integers(0, 256, (480, 1280, 3), dtype=np.uint8)
    assert p.process(big[:, ::2]).status in ("ok", "no_plants")  # a strided view
    assert p.faults == 0
    p.process(None)
    assert p.faults == 1


def test_options_validate_with_the_field_and_value():
    with pytest.raises(ValueError, match="hsv must be a trained HsvColourModel"):
        Xiong2017Options(segmentation="hsv")
    with pytest.raises(ValueError, match="median_px must be an odd number of pixels >= 1, got 4"):
        Xiong2017Options(median_px=4)
    with pytest.raises(ValueError, match="erosion_radius_m must be > 0 m"):
        Xiong2017Options(erosion_radius_m=-0.01)
    with pytest.raises(ValueError, match="dilation_ratio must be >= 1"):
        Xiong2017Options(dilation_ratio=0.5)
    with pytest.raises(ValueError, match="index must be one of"):
        Xiong2017Options(index="ndvi")  # type: ignore[arg-type]
    assert not Xiong2017Options().uses_hsv


# --- Evaluation against label images ----------------------------------------------------------


def test_score_separation_on_a_synthetic_field(pipe, cam, grid):
    crops, weeds, touching = _field(2)
    plants = crops + weeds + touching
    bgr, lab = syn.render(cam, plants, ground=grid, texture=12, seed=2)
    classes = np.array([0] + [1 if p.cls == "weed" else 2 for p in plants], np.uint8)[lab]
    result, masks = pipe.analyse(bgr)
    assert masks is not None
    pts = [(p.u_px, p.v_px) for p in result.plants if p.cls == "weed"]
    s = score_separation(classes, masks.crop, masks.weed, pts).summary()
    assert s["target_precision"] == 1.0 and s["target_on_crop"] == 0.0
    assert s["crop_precision"] > 0.95 and s["crop_recall"] > 0.97
    assert s["weed_recall"] > 0.75 and s["weed_object_recall"] >= 8 / 9


def test_clear_aim_keeps_every_weed_target_off_the_crops(cam, grid):
    """aim="clear": each weed's point is a weed pixel at least the clearance from every crop
    pixel of the pipeline's own masks, and it puts no more targets on true crops than centroids."""
    clear = Xiong2017Pipeline(cam, Xiong2017Options(aim="clear", aim_clearance_m=0.004))
    centroid = Xiong2017Pipeline(cam)
    on_crop = {"clear": 0, "centroid": 0}
    for seed in range(4):
        crops, weeds, touching = _field(seed)
        bgr, lab = syn.render(cam, crops + weeds + touching, ground=grid, texture=12, seed=seed)
        res, masks = clear.analyse(bgr)
        assert masks is not None and "weeds_unreachable" in res.outputs
        ref, _ = centroid.analyse(bgr)
        n_ref = sum(p.cls == "weed" for p in ref.plants)
        pw = [p for p in res.plants if p.cls == "weed"]
        assert len(pw) + res.outputs["weeds_unreachable"] == n_ref
        dist = cv2.distanceTransform((masks.crop == 0).astype(np.uint8), cv2.DIST_L2, 5)
        for p in pw:
            u, v = round(p.u_px), round(p.v_px)
            assert masks.weed[v, u] > 0 and dist[v, u] >= 0.004 / clear.metres_per_px - 1e-6
        for name, r in (("clear", res), ("centroid", ref)):
            on_crop[name] += sum(
                lab[round(p.v_px), round(p.u_px)] == 2 for p in r.plants if p.cls == "weed"
            )
    assert on_crop["clear"] <= on_crop["centroid"]
    with pytest.raises(ValueError, match="aim"):
        Xiong2017Options(aim="middle")
