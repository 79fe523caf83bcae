"""Shared image operations against direct numpy references."""

import numpy as np
import pytest

from wdopt.vision import ops


def rand_img(h=37, w=53, seed=0):
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    img[::3, :, 1] = img[::3, :, 2]  # G == R ties
    img[1::4, :, 1] = img[1::4, :, 0]  # G == B ties
    img[5, 5] = 0  # a black pixel: no division by zero
    return img


def chroma(img):
    f = img.astype(np.float64)
    s = np.maximum(f.sum(-1), 1.0)
    return f[..., 2] / s, f[..., 1] / s, f[..., 0] / s  # r, g, b


def test_green_dominant_mask_is_li_eq_1_positive_including_ties():
    img = rand_img()
    ref = np.where((img[..., 1] > img[..., 2]) & (img[..., 1] > img[..., 0]), 255, 0)
    np.testing.assert_array_equal(ops.green_dominant_mask(img), ref)
    out, work = np.empty(img.shape[:2], np.uint8), np.empty(img.size, np.uint8)
    assert ops.green_dominant_mask(img, out, work) is out
    np.testing.assert_array_equal(out, ref)
    # and exactly where Li's M (eq. 1) is positive
    np.testing.assert_array_equal(ops.colour_index(img, "mexg") > 0, ref > 0)


@pytest.mark.parametrize("index", ["mexg", "exg", "exgr"])
def test_colour_indices_match_numpy(index):
    img = rand_img(seed=1)
    r, g, b = chroma(img)
    ref = {
        "mexg": np.where((img[..., 1] >= img[..., 2]) & (img[..., 1] >= img[..., 0]),
                         255 * np.minimum(g - r, g - b), 0),
        "exg": 255 * (2 * g - r - b),
        "exgr": 255 * ((2 * g - r - b) - (1.4 * r - g)),
    }[index]  # fmt: skip
    np.testing.assert_allclose(ops.colour_index(img, index), ref, atol=1e-3)


def test_thresholds():
    idx = np.concatenate([np.zeros(600), np.full(250, 40.0), np.full(150, 90.0)]).astype(np.float32)
    idx = idx.reshape(25, 40)
    assert ops.threshold_value(idx, "fixed", 12.5) == 12.5
    t_all = ops.threshold_value(idx, "otsu")
    t_nz = ops.threshold_value(idx, "otsu-nonzero")
    assert 0.0 <= t_all < 40.0  # Otsu over all: separates the zeros from the rest
    assert 40.0 <= t_nz < 90.0  # over non-zero pixels: splits the plant modes
    img = np.zeros((10, 10, 3), np.uint8)
    img[..., 1] = 120
    img[:5, :, 0] = img[:5, :, 2] = 200  # magenta top half: not plant
    m = ops.plant_mask(img, index="exg", threshold="fixed", value=10.0)
    assert m.dtype == np.uint8 and m[:5].max() == 0 and m[5:].min() == 255
    with pytest.raises(ValueError, match="unknown threshold"):
        ops.threshold_value(idx, "median")
    with pytest.raises(ValueError, match="unknown colour index"):
        ops.colour_index(img, "ndvi")


def test_fill_holes_remove_small_blobs_and_centroid():
    m = np.zeros((40, 40), np.uint8)
    m[5:20, 5:20] = 255
    m[10:13, 10:13] = 0  # a hole
    m[30:32, 30:32] = 255  # a 4 px speck
    filled = ops.fill_holes(m)
    assert filled[11, 11] == 255 and filled[0, 0] == 0
    cleaned = ops.remove_small(filled, 10)
    assert cleaned[30, 30] == 0 and cleaned[6, 6] == 255
    b = ops.blobs(filled, min_area_px=10)
    assert b.areas_px.tolist() == [225]
    np.testing.assert_allclose(b.centroids_px[0], [12.0, 12.0])
    assert ops.mask_centroid(cleaned) == pytest.approx((12.0, 12.0))
    assert ops.mask_centroid(np.zeros((4, 4), np.uint8)) is None
    assert ops.disk(2).shape == (5, 5) and ops.disk(0).shape == (1, 1)


@pytest.mark.parametrize(
    "frame, message",
    [
        (np.zeros((10, 10), np.uint8), "expected an HxWx3 uint8"),
        (np.zeros((10, 10, 3), np.float32), "expected an HxWx3 uint8"),
        (np.zeros((4, 4, 3), np.uint8), "too small"),
        (np.zeros((20, 20, 3), np.uint8), "black frame"),
        (np.full((20, 20, 3), 255, np.uint8), "saturated frame"),
        (np.full((20, 20, 3), 7, np.uint8), "uniform frame"),
        ("not an image", "expected a numpy image"),
    ],
)
def test_check_frame_rejects_bad_frames(frame, message):
    with pytest.raises(ops.FrameError, match=message):
        ops.check_frame(frame)
