"""Zhang 2025 corn pipeline: trigger, stitching, plant mask, stems and spacing on synthetic rows.

Scenes are rendered through the rig camera (0.5 m up, 1 mm/px) over ground-fixed soil texture;
the camera moves by changing ``cam.x_m`` (equinox.tree_at), so every stem position and every
stitching shift is known exactly.

Tolerances (1 px = 1 mm at the ground):
* shift between frames: 1 px. SIFT on the half-resolution copy localises a key point to about
  0.1 half-res px = 0.2 px, and the median over ~50 RANSAC inliers is better still; measured
  worst case 0.1 px. 1 px leaves room for other textures and noise seeds.
* stem: 3 mm. The stem is a junction *pixel* of the skeleton (<= 0.7 px quantisation); Zhang-Suen
  peels its two sub-iterations asymmetrically (an even-width limb's skeleton sits up to 1 px off
  its axis); the noisy mask boundary makes the leaves slightly unequal (~0.5 px); the chained
  strip adds the accumulated shift error (measured <= 0.15 mm over the sequence). Measured worst
  case 1.1 mm (mean 0.5 mm) in the field and the machine frame.
* spacing: 3 mm, the difference of two stems (measured worst case 1.0 mm).
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import equinox as eqx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wdopt import rigs
from wdopt.models import camera as cm
from wdopt.vision import (
    DistanceTrigger,
    GroundMapper,
    Zhang2025Options,
    Zhang2025Pipeline,
    ops,
    pixel_ground_grid,
    synthetic,
)
from wdopt.vision._zhang2025_stems import NEIGHBOUR_KERNEL, junctions, thin
from wdopt.vision._zhang2025_stitch import Features, ratio_matches, translation
from wdopt.vision.zhang2025 import (
    camera_coordinates,
    image_coordinates,
    nadir_ground_from_pixels,
    plant_distance_m,
)

RIG = Path(__file__).resolve().parents[2] / "rigs" / "zhang2025_corn.toml"
STEM_TOL_M = 3e-3
SPACING_TOL_M = 3e-3
SHIFT_TOL_PX = 1.0
# Varying steps: the machine speeds up and slows down between triggers (0.26-0.31 m, 35-46 %
# overlap of the 0.48 m footprint).
STEPS_M = (0.29, 0.26, 0.31, 0.28, 0.30, 0.27)


@pytest.fixture(scope="module")
def cam() -> cm.PinholeCamera:
    cam = rigs.load(RIG).camera
    assert cam is not None
    return cam


@pytest.fixture(scope="module")
def pipe(cam: cm.PinholeCamera) -> Zhang2025Pipeline:
    cv2.setNumThreads(1)
    return Zhang2025Pipeline(cam)


def corn_row() -> list[synthetic.GroundPlant]:
    """Lobed 'corn' on the row at 0.2-0.3 m spacing, small disc weeds beside and between."""
    rng = np.random.default_rng(7)
    xs = 0.5 + np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 0.3, 8))])
    crops = [synthetic.GroundPlant(float(x), float(rng.uniform(-0.01, 0.01)), 0.06, lobes=4,
                                   rotation_rad=float(rng.uniform(0, math.pi)))
             for x in xs]  # fmt: skip
    # Weeds: 9 mm discs (~250 px, above the 200 px area threshold) that the 10 mm erosion drops.
    weeds = [synthetic.GroundPlant(float(x), float(y), 0.009, cls="weed")
             for x, y in zip(rng.uniform(0.4, 2.5, 12), rng.choice([-1, 1], 12)
                             * rng.uniform(0.09, 0.2, 12), strict=True)]  # fmt: skip
    return crops + weeds


def render_at(cam: cm.PinholeCamera, travel_m: float, plants, *, seed: int, texture: float = 25.0):
    moved = eqx.tree_at(lambda c: c.x_m, cam, float(np.asarray(cam.x_m)) + travel_m)
    ground = pixel_ground_grid(moved)
    img, _ = synthetic.render(moved, plants, seed=seed, texture=texture, texture_seed=11,
                              ground=ground)  # fmt: skip
    return img


@pytest.fixture(scope="module")
def sequence(cam: cm.PinholeCamera):
    plants = corn_row()
    travels = np.concatenate([[0.0], np.cumsum(STEPS_M)])
    frames = [render_at(cam, float(t), plants, seed=k) for k, t in enumerate(travels)]
    return plants, travels, frames


@pytest.fixture(scope="module")
def run(pipe: Zhang2025Pipeline, sequence):
    _, travels, frames = sequence
    pipe.reset()
    return [pipe.process(f, odometry_m=float(t)) for f, t in zip(frames, travels, strict=True)]


# --- 1. trigger ---------------------------------------------------------------------------------


def test_trigger_overlap_at_varying_speed():
    trig = DistanceTrigger(0.48, overlap=0.4)
    dt = 0.01  # 100 Hz odometry
    d, t, caps = 0.0, 0.0, []
    while d < 6.0:
        speed = 0.3 + 0.25 * (0.5 + 0.5 * math.sin(t))  # 0.30-0.55 m/s (paper's test range)
        d += speed * dt
        t += dt
        dec = trig.update(d)
        if dec.capture:
            caps.append(dec)
    assert caps[0].status == "first"
    steps = np.diff([c.distance_m for c in caps])
    # Nearest-reading capture: within half a reading interval (<= 2.75 mm) of the 0.288 m step.
    assert np.all(np.abs(steps - 0.288) <= 0.5 * 0.55 * dt + 1e-9)
    overlaps = np.array([c.overlap for c in caps[1:]])
    assert np.all(np.abs(overlaps - 0.4) < 0.006)
    assert trig.faults == 0


def test_trigger_bad_readings_report_and_do_not_trigger():
    trig = DistanceTrigger(0.48, overlap=0.5)  # step 0.24 m
    assert trig.update(0.0).status == "first"
    assert trig.update(0.10).status == "wait"
    for bad in (math.nan, math.inf):
        dec = trig.update(bad)
        assert (dec.capture, dec.status) == (False, "bad_reading") and "not finite" in dec.message
    dec = trig.update(0.05)  # went back: reported, reference kept at 0.10
    assert (dec.capture, dec.status) == (False, "backwards") and "back" in dec.message
    dec = trig.update(0.12)
    assert dec.status == "wait" and dec.step_m == pytest.approx(0.02)
    # A single spike is held, not trusted; the next normal reading carries on from 0.12.
    dec = trig.update(50.0)
    assert (dec.capture, dec.status) == (False, "jump")
    dec = trig.update(0.14)
    assert dec.status == "wait" and dec.step_m == pytest.approx(0.02)
    dec = trig.update(0.235)  # within half the 0.095 m interval of the 0.24 m target
    assert dec.capture and dec.overlap == pytest.approx(1 - 0.235 / 0.48)
    # A confirmed long step (readings lost): capture at once, the outputs show the lost overlap.
    assert trig.update(2.0).status == "jump"
    dec = trig.update(2.01)
    assert dec.capture and dec.overlap < 0.0
    assert trig.faults == 5


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.one_of(st.floats(1e-4, 0.02), st.sampled_from([math.nan, -0.05])),
        min_size=5,
        max_size=400,
    ),
    st.floats(0.0, 0.9),
)
def test_trigger_spacing_is_within_half_a_reading_of_the_step(increments, overlap):
    # Invariant: captures only on good readings, consecutive captures step_m - s/2 .. step_m + s
    # apart for reading intervals s <= 0.02 m, whatever the speed profile and the glitches.
    trig = DistanceTrigger(0.48, overlap=overlap)
    d, caps = 0.0, [trig.update(0.0).distance_m]
    for inc in increments:
        if math.isnan(inc) or inc < 0:
            dec = trig.update(inc if math.isnan(inc) else d + inc)  # NaN, or a reading back
            assert not dec.capture and dec.status in ("bad_reading", "backwards")
            continue
        d += inc
        dec = trig.update(d)
        assert dec.status in ("capture", "wait")
        if dec.capture:
            caps.append(d)
    steps = np.diff(caps)
    assert np.all(steps >= trig.step_m - 0.01 - 1e-12) and np.all(steps < trig.step_m + 0.02)


def test_trigger_ticks_and_bad_arguments():
    trig = DistanceTrigger(0.48, overlap=0.4, metres_per_tick=0.001)
    assert trig.update_ticks(1000).status == "first"
    assert not trig.update_ticks(1100).capture
    dec = trig.update_ticks(1286)  # 0.286 m, next reading would be past the 0.288 m target
    assert dec.capture and dec.distance_m == pytest.approx(1.286)
    with pytest.raises(ValueError, match="overlap"):
        DistanceTrigger(0.48, overlap=1.0)
    with pytest.raises(ValueError, match="footprint_length_m"):
        DistanceTrigger(-1.0)
    with pytest.raises(ValueError, match="metres_per_tick"):
        DistanceTrigger(0.48).update_ticks(3)


def test_pipeline_trigger_uses_the_camera_footprint(pipe: Zhang2025Pipeline):
    trig = pipe.trigger()
    assert trig.footprint_length_m == pytest.approx(0.48)  # 480 px at 1 mm/px
    assert trig.step_m == pytest.approx(0.6 * 0.48)


# --- 2. stitching ---------------------------------------------------------------------------------


def test_stitched_shift_and_travel_match_truth(run, sequence):
    _, travels, _ = sequence
    assert run[0].outputs["stitch_status"] == "first"
    for k, res in enumerate(run[1:], start=1):
        out = res.outputs
        assert out["stitch_status"] == "ok" and out["stitch_fallback"] is None
        assert out["stitch_inliers"] >= 20
        step = travels[k] - travels[k - 1]
        # Forward travel moves the ground down the image: the new frame's centre lies
        # step * f / h pixels above (smaller v) in the previous frame.
        du, dv = out["stitch_shift_px"]
        assert abs(du) < SHIFT_TOL_PX and abs(dv + step * 1000.0) < SHIFT_TOL_PX
        assert out["stitch_step_m"][0] == pytest.approx(step, abs=SHIFT_TOL_PX * 1e-3)
        tx, ty = out["travel_m"]
        assert abs(tx - travels[k]) < 1.5e-3 and abs(ty) < 1.5e-3


def test_homography_chain_of_the_paper_also_registers(cam, sequence):
    _, travels, frames = sequence
    p = Zhang2025Pipeline(cam, Zhang2025Options(motion_model="homography"))
    res = [p.process(f, odometry_m=float(t)) for f, t in zip(frames[:4], travels[:4], strict=True)]
    for k in range(1, 4):
        du, dv = res[k].outputs["stitch_shift_px"]
        assert res[k].outputs["stitch_status"] == "ok"
        assert abs(du) < 2.0 and abs(dv + 1000.0 * (travels[k] - travels[k - 1])) < 2.0


def test_strip_memory_is_bounded(pipe: Zhang2025Pipeline, run, sequence):
    _, travels, _ = sequence
    strip = pipe._setup.strip
    assert strip.canvas.shape == (1000 + 480, 640 + 2 * 50, 3)  # 1.0 m strip + one frame slack
    img, (_, v0) = pipe.strip_image()
    assert img.shape[0] <= 1000
    # The strip starts at the newest frame's forward edge: 0.24 m ahead of its centre.
    fwd = pipe.mosaic_to_field(np.array([[319.5, v0 - 0.5]]))[0, 0]
    assert fwd == pytest.approx(0.6 + travels[-1] + 0.24, abs=2e-3)
    # Every stem held lies inside the strip.
    back_x = fwd - 1.0
    for p in run[-1].plants:
        assert back_x - 1e-3 <= p.extra["field_x_m"] <= fwd


def test_strip_warp_of_an_integer_translation_is_exact(cam):
    p = Zhang2025Pipeline(cam)
    strip = p._setup.strip
    frame = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    strip.place(frame, np.eye(3))
    strip.place(frame, translation(0.0, -200.0))  # 0.2 m further on
    r0, _ = strip.rows_of(-200.0, 279.0)
    c0, _ = strip.cols_of(0.0, 639.0)
    np.testing.assert_array_equal(strip.canvas[r0 : r0 + 480, c0 : c0 + 640], frame)
    np.testing.assert_array_equal(strip.canvas[r0 + 480 : r0 + 680, c0 : c0 + 640], frame[280:])


def test_ratio_matches_equal_a_numpy_brute_force(sequence):
    _, _, frames = sequence
    sift = cv2.SIFT.create(nfeatures=300)
    feats = []
    for f in frames[:2]:
        kp, desc = sift.detectAndCompute(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), None)
        feats.append(Features(np.asarray(cv2.KeyPoint.convert(kp), float), desc))
    new, prev = feats[1], feats[0]
    assert new.descriptors is not None and prev.descriptors is not None
    got_new, got_prev = ratio_matches(cv2.BFMatcher(cv2.NORM_L2), new, prev, 0.75)
    d = np.linalg.norm(
        new.descriptors[:, None, :].astype(float) - prev.descriptors[None, :, :].astype(float),
        axis=-1,
    )  # eq. (1)
    order = np.argsort(d, axis=1)
    rows = np.arange(len(d))
    d1, d2 = d[rows, order[:, 0]], d[rows, order[:, 1]]
    keep = d1 < 0.75 * d2  # eq. (2)
    ref_new, ref_prev = new.points_px[keep], prev.points_px[order[keep, 0]]
    assert len(got_new) == len(ref_new) > 20
    np.testing.assert_allclose(got_new, ref_new)
    np.testing.assert_allclose(got_prev, ref_prev)


def test_blank_frames_fail_matching_with_a_status(cam):
    # No texture and no plants: uniform soil with sensor noise. SIFT finds nothing reliable.
    frames = [render_at(cam, 0.288 * k, [], seed=k, texture=0.0) for k in range(3)]
    p = Zhang2025Pipeline(cam)
    res = [p.process(f, odometry_m=0.288 * k) for k, f in enumerate(frames)]
    for r in res[1:]:
        assert r.status == "no_plants"
        assert r.outputs["stitch_status"] in ("too_few_keypoints", "too_few_matches",
                                              "too_few_inliers", "not_translation")  # fmt: skip
        assert r.outputs["stitch_fallback"] == "odometry"
        assert r.outputs["stitch_step_m"][0] == pytest.approx(0.288, abs=1e-9)
    assert res[2].outputs["travel_m"][0] == pytest.approx(0.576, abs=1e-9)
    # Without odometry the trigger's nominal step places the frame.
    p.reset()
    res = [p.process(f) for f in frames[:2]]
    assert res[1].outputs["stitch_fallback"] == "nominal"
    assert res[1].outputs["stitch_step_m"][0] == pytest.approx(0.6 * 0.48, abs=1e-9)


def test_a_homography_that_is_not_a_ground_translation_is_rejected(cam, sequence):
    # A frame turned by 8 degrees about its centre still matches (SIFT is rotation invariant), but
    # a machine on flat ground cannot do that between two frames: the sanity check refuses it.
    _, travels, frames = sequence
    turned = cv2.warpAffine(frames[1], cv2.getRotationMatrix2D((319.5, 239.5), 8.0, 1.0),
                            (640, 480), borderMode=cv2.BORDER_REFLECT)  # fmt: skip
    p = Zhang2025Pipeline(cam)
    p.process(frames[0], odometry_m=0.0)
    r = p.process(turned, odometry_m=float(travels[1]))
    assert r.outputs["stitch_status"] == "not_translation"
    assert r.outputs["stitch_inliers"] >= 20 and "linear part deviates" in r.outputs["notes"][0]
    assert r.outputs["stitch_fallback"] == "odometry"
    assert r.outputs["stitch_step_m"][0] == pytest.approx(travels[1], abs=1e-9)


def test_vision_that_disagrees_with_odometry_is_rejected(cam, sequence):
    _, _, frames = sequence
    p = Zhang2025Pipeline(cam)
    p.process(frames[0], odometry_m=0.0)
    r = p.process(frames[1], odometry_m=0.40)  # true step 0.29 m: 0.11 m apart
    assert r.outputs["stitch_status"] == "odometry_disagrees"
    assert r.outputs["stitch_fallback"] == "odometry"
    assert "apart" in r.outputs["notes"][0]
    # A backwards or NaN reading is noted and ignored; vision alone then places the frame.
    r = p.process(frames[2], odometry_m=math.nan)
    assert r.outputs["stitch_status"] == "ok" and "not finite" in r.outputs["notes"][0]


# --- 3.-5. plants, stems, metres ------------------------------------------------------------------


def test_stems_and_spacing_match_truth(run, sequence):
    plants, travels, _ = sequence
    crops = [p for p in plants if p.cls == "crop"]
    truth = np.array([[p.x_m, p.y_m] for p in crops])
    seen: dict[int, np.ndarray] = {}
    for k, res in enumerate(run):
        assert res.status == "ok"
        for p in res.plants:
            fxy = np.array([p.extra["field_x_m"], p.extra["field_y_m"]])
            i = int(np.argmin(np.linalg.norm(truth - fxy, axis=1)))
            assert np.linalg.norm(truth[i] - fxy) < STEM_TOL_M, (k, i, fxy, truth[i])
            # Machine frame at the newest frame = field minus the travel (true travel).
            mxy = np.array([p.x_m, p.y_m])
            assert np.linalg.norm(mxy - (truth[i] - [travels[k], 0.0])) < STEM_TOL_M
            assert p.extra["stem_from_junction"] == 1.0 and p.cls == "crop"
            seen[i] = fxy
        xs = [p.x_m for p in res.plants]
        assert xs == sorted(xs)
        # Eq. (17) between consecutive held stems vs the true spacing of those plants.
        idx = [int(np.argmin(np.linalg.norm(truth - [p.extra["field_x_m"], p.extra["field_y_m"]],
                                            axis=1))) for p in res.plants]  # fmt: skip
        true_sp = plant_distance_m(truth[idx[:-1]], truth[idx[1:]])
        np.testing.assert_allclose(res.outputs["plant_spacing_m"], true_sp, atol=SPACING_TOL_M)
    # Every crop whose whole leaf span passed under the camera was found (the first frame's
    # back edge is at x = 0.36 m, the last frame's forward edge at 0.84 m + the travel).
    fwd = 0.84 + travels[-1]
    whole = [i for i, p in enumerate(crops) if 0.36 + 0.06 < p.x_m < fwd - 0.06]
    assert sorted(seen) == whole
    # No weed was reported.
    assert sum(r.outputs["weeds_dropped"] for r in run) > 0


def test_no_plants_on_bare_textured_soil(cam):
    p = Zhang2025Pipeline(cam)
    res = [p.process(render_at(cam, 0.288 * k, [], seed=k), odometry_m=0.288 * k)
           for k in range(2)]  # fmt: skip
    assert [r.status for r in res] == ["no_plants", "no_plants"]
    assert res[1].outputs["stitch_status"] == "ok"
    assert res[1].outputs["plant_spacing_m"] == []


@pytest.mark.parametrize(
    ("frame", "words"),
    [
        (np.zeros((480, 640, 3), np.float32), "uint8"),
        (np.zeros((480, 640), np.uint8), "HxWx3"),
        (np.zeros((480, 640, 3), np.uint8), "black"),
        (np.full((480, 640, 3), 255, np.uint8), "saturated"),
        (np.full((4, 4, 3), 9, np.uint8), "too small"),
        (np.zeros((0, 640, 3), np.uint8), "too small"),
        (None, "numpy image"),
        ([[1, 2, 3]], "numpy image"),
    ],
)
def test_bad_frames_are_reported_not_raised(pipe: Zhang2025Pipeline, frame, words):
    res = pipe.process(frame)
    assert res.status == "bad_frame" and words in res.message
    assert res.outputs["stitch_status"] == "skipped"


def test_bad_frame_leaves_the_strip_alone(cam, sequence):
    _, travels, frames = sequence
    p = Zhang2025Pipeline(cam)
    p.process(frames[0], odometry_m=0.0)
    assert p.process(np.zeros((480, 640, 3), np.uint8)).status == "bad_frame"
    r = p.process(frames[1], odometry_m=float(travels[1]))
    assert r.outputs["stitch_status"] == "ok" and r.outputs["frame_index"] == 1


def test_frame_of_another_size_rebuilds_with_a_warning(cam, sequence):
    _, _, frames = sequence
    p = Zhang2025Pipeline(cam)
    p.process(frames[0])
    small = cv2.resize(frames[1], (320, 240), interpolation=cv2.INTER_AREA)
    with pytest.warns(UserWarning, match="scaling the camera model by 0.5"):
        r = p.process(small)
    assert r.outputs["stitch_status"] == "first" and "restarted" in r.outputs["notes"][0]
    assert r.status == "ok" and p.camera.fx_px == pytest.approx(250.0)
    # The plant under the camera at 0.6 + 0.29 m: x_m = 0.5 + first spacing ... within 2 px.
    assert any(abs(pl.y_m) < 0.02 for pl in r.plants)


def test_lens_distortion_is_undistorted_before_stitching(cam):
    dcam = eqx.tree_at(lambda c: (c.k1, c.k2), cam, (-0.12, 0.03))
    plants = [synthetic.GroundPlant(0.62, 0.01, 0.06, lobes=4, rotation_rad=0.3)]
    frames = [render_at(dcam, 0.2 * k, plants, seed=k) for k in range(2)]
    p = Zhang2025Pipeline(dcam)
    res = [p.process(f, odometry_m=0.2 * k) for k, f in enumerate(frames)]
    assert res[1].outputs["stitch_status"] == "ok"
    assert res[1].outputs["stitch_step_m"][0] == pytest.approx(0.2, abs=1.5e-3)
    st = res[1].plants[0]
    assert abs(st.extra["field_x_m"] - 0.62) < STEM_TOL_M
    assert abs(st.extra["field_y_m"] - 0.01) < STEM_TOL_M


# --- steps against numpy references ---------------------------------------------------------------


def exg_numpy(bgr: np.ndarray) -> np.ndarray:
    f = bgr.astype(np.float64)
    b, g, r = f[..., 0], f[..., 1], f[..., 2]
    total = np.maximum(b + g + r, 1.0)
    return 255.0 * (2 * g - r - b) / total


def morph_numpy(mask: np.ndarray, kernel: np.ndarray, op: str) -> np.ndarray:
    """Binary erosion ('min') or dilation ('max') by shifts; outside the image is neutral."""
    k = kernel.shape[0] // 2
    pad = np.pad(mask > 0, k, constant_values=(op == "min"))
    out = np.ones_like(mask, bool) if op == "min" else np.zeros_like(mask, bool)
    h, w = mask.shape
    for dy, dx in zip(*np.nonzero(kernel), strict=True):
        sh = pad[dy : dy + h, dx : dx + w]
        out = out & sh if op == "min" else out | sh
    return out


def test_plant_mask_equals_numpy_exg_threshold_and_morphology(pipe: Zhang2025Pipeline, sequence):
    frame = sequence[2][1]
    mask, t = pipe._setup.masker(frame)
    idx = exg_numpy(frame)
    assert np.abs(idx - ops.colour_index(frame, "exg")).max() < 1e-3
    assert t == pytest.approx(max(ops.threshold_value(ops.colour_index(frame, "exg"), "otsu"),
                                  20.0))  # fmt: skip
    ref = (idx > t).astype(np.uint8)
    disc = ops.disk(2)
    opened = morph_numpy(morph_numpy(ref, disc, "min").astype(np.uint8), disc, "max")
    closed = morph_numpy(morph_numpy(opened.astype(np.uint8), disc, "max").astype(np.uint8),
                         disc, "min")  # fmt: skip
    # Pixels within float32 rounding of the threshold may differ; none should in practice.
    assert np.mean((mask > 0) != closed) < 1e-4


def zhang_suen_numpy(region: np.ndarray) -> np.ndarray:
    """Zhang & Suen (1984): delete p where 2 <= N(p) <= 6, one 0->1 transition (B(p) = 2 in the
    paper's count of both directions, eqs. 7-8), and the two sub-iterations' conditions."""
    img = (region > 0).astype(np.uint8)
    while True:
        changed = False
        for step in (0, 1):
            p = np.pad(img, 1)
            n = [p[:-2, 1:-1], p[:-2, 2:], p[1:-1, 2:], p[2:, 2:], p[2:, 1:-1], p[2:, :-2],
                 p[1:-1, :-2], p[:-2, :-2]]  # fmt: skip  # P2..P9 clockwise from the top
            big_n = sum(x.astype(int) for x in n)
            a = sum(((n[i] == 0) & (n[(i + 1) % 8] == 1)).astype(int) for i in range(8))
            p2, p4, p6, p8 = n[0], n[2], n[4], n[6]
            if step == 0:
                c = (p2 * p4 * p6 == 0) & (p4 * p6 * p8 == 0)
            else:
                c = (p2 * p4 * p8 == 0) & (p2 * p6 * p8 == 0)
            delete = (img == 1) & (big_n >= 2) & (big_n <= 6) & (a == 1) & c
            if delete.any():
                img[delete] = 0
                changed = True
        if not changed:
            return img


def plant_region(cam, rotation: float, lobes: int = 4) -> np.ndarray:
    _, labels = synthetic.render(cam, [synthetic.GroundPlant(0.6, 0.0, 0.06, lobes=lobes,
                                                               rotation_rad=rotation)])  # fmt: skip
    return ((labels[160:320, 240:400] > 0) * 255).astype(np.uint8)


@pytest.mark.parametrize(("rotation", "lobes"), [(0.0, 4), (0.4, 4), (1.1, 3), (0.2, 5)])
def test_thinning_equals_numpy_zhang_suen_and_is_one_pixel_wide(cam, rotation, lobes):
    region = plant_region(cam, rotation, lobes)
    skel = thin(region)
    ref = zhang_suen_numpy(region)
    np.testing.assert_array_equal(skel > 0, ref > 0)
    s = skel > 0
    # One pixel wide: no 2x2 block of skeleton pixels, except the one Zhang-Suen is known to leave
    # where an even number of limbs meets (here the plant centre, region pixel (79.5, 79.5)).
    blocks = np.argwhere(s[:-1, :-1] & s[1:, :-1] & s[:-1, 1:] & s[1:, 1:]) + 0.5
    assert np.all(np.hypot(blocks[:, 0] - 79.5, blocks[:, 1] - 79.5) <= 1.5)
    assert np.all(region[s] > 0)  # inside the plant
    n, _ = cv2.connectedComponents(s.astype(np.uint8), connectivity=8)
    assert n == 2  # one connected skeleton (plus background)


def test_junctions_equal_a_direct_neighbour_count(cam):
    skel = thin(plant_region(cam, 0.4)) > 0
    h, w = skel.shape
    ref = []
    dx = (-1, 0, 1, 1, 1, 0, -1, -1)  # eq. (9)
    dy = (1, 1, 1, 0, -1, -1, -1, 0)
    for y in range(h):
        for x in range(w):
            if skel[y, x]:
                n = sum(skel[y + b, x + a] for a, b in zip(dx, dy, strict=True)
                        if 0 <= x + a < w and 0 <= y + b < h)  # fmt: skip
                if n >= 3:  # eq. (10)
                    ref.append((x, y))
    got = junctions(skel.astype(np.uint8) * 255)
    assert sorted(map(tuple, got.tolist())) == sorted(ref) and len(ref) > 0
    assert NEIGHBOUR_KERNEL.sum() == 8


def test_centroid_and_stem_of_a_region(pipe: Zhang2025Pipeline, cam):
    region = plant_region(cam, 0.4)
    found, weeds, _ = pipe._setup.finder(region)
    assert len(found) == 1 and weeds == 0
    f = found[0]
    vs, us = np.nonzero(region)
    assert f.centroid_u == pytest.approx(us.mean()) and f.centroid_v == pytest.approx(vs.mean())
    assert f.area_px == len(us)
    # Eq. (13): the stem is the junction nearest the centroid; here the plant centre is at the
    # principal point, pixel (319.5, 239.5) -> region (79.5, 79.5).
    skel = thin(region)
    j = junctions(skel)
    d = np.hypot(j[:, 0] - f.centroid_u, j[:, 1] - f.centroid_v)
    assert (f.stem_u, f.stem_v) == tuple(j[np.argmin(d)].astype(float))
    assert math.hypot(f.stem_u - 79.5, f.stem_v - 79.5) < 2.0


def test_erosion_drops_weeds_and_a_junctionless_blob_falls_back_to_its_centroid(pipe):
    mask = np.zeros((200, 300), np.uint8)
    cv2.circle(mask, (50, 50), 9, 255, -1)  # weed: vanishes under the 10 px erosion
    cv2.ellipse(mask, (200, 100), (60, 14), 20, 0, 360, 255, -1)  # one wide leaf: no junction
    found, weeds, _ = pipe._setup.finder(mask)
    assert weeds == 1 and len(found) == 1
    f = found[0]
    if not f.has_junction:
        assert (f.stem_u, f.stem_v) == (f.centroid_u, f.centroid_v)
    assert math.hypot(f.centroid_u - 200, f.centroid_v - 100) < 0.5


def test_eqs_14_to_17_are_the_nadir_camera_model(cam):
    rng = np.random.default_rng(3)
    px = rng.uniform([0, 0], [639, 479], (50, 2))
    eq = nadir_ground_from_pixels(cam, px)
    mapper = GroundMapper(cam)
    np.testing.assert_allclose(eq, mapper(px), atol=1e-12)
    # Eq. (17): the 3-D distance of eq. (16) points = the ground distance (Z = d for both).
    xyz = camera_coordinates(image_coordinates(px, fx_px=500.0, fy_px=500.0, cx_px=319.5,
                                               cy_px=239.5), 0.5)  # fmt: skip
    np.testing.assert_allclose(plant_distance_m(xyz[:-1], xyz[1:]),
                               plant_distance_m(eq[:-1], eq[1:]), atol=1e-12)  # fmt: skip
    # A tilted camera is not the special case: eqs. (14)-(16) with d = h miss by centimetres.
    tilted = eqx.tree_at(lambda c: c.tilt_rad, cam, 0.3)
    off = np.abs(nadir_ground_from_pixels(tilted, px) - GroundMapper(tilted)(px)).max()
    assert off > 0.05


def test_ground_homography_equals_the_camera_model(pipe: Zhang2025Pipeline, cam):
    g = pipe._setup.ground_from_image
    px = np.random.default_rng(4).uniform(-300, 900, (20, 2))
    q = px @ g[:2, :2].T + g[:2, 2]
    q = q / (px @ g[2, :2] + g[2, 2])[:, None]
    np.testing.assert_allclose(q, GroundMapper(cam)(px), atol=1e-9)


def test_options_are_validated():
    with pytest.raises(ValueError, match="sift_scale"):
        Zhang2025Options(sift_scale=0.0)
    with pytest.raises(ValueError, match="motion_model"):
        Zhang2025Options(motion_model="affine")  # type: ignore[arg-type]


def test_reused_stems_equal_recomputed_ones(cam, run, sequence):
    # Plants in the overlap of two frames are found again unchanged: their stem is kept (no
    # second thinning). Recomputing every time gives the same stems.
    _, travels, frames = sequence
    p = Zhang2025Pipeline(cam, Zhang2025Options(reuse_stem_within_m=0.0))
    for k, (f, t) in enumerate(zip(frames, travels, strict=True)):
        r = p.process(f, odometry_m=float(t))
        assert r.outputs["stems_reused"] == 0
        a = np.array([[q.extra["field_x_m"], q.extra["field_y_m"]] for q in r.plants])
        b = np.array([[q.extra["field_x_m"], q.extra["field_y_m"]] for q in run[k].plants])
        assert a.shape == b.shape and np.abs(a - b).max() <= 1.5e-3
    assert sum(r.outputs["stems_reused"] for r in run) > 0
