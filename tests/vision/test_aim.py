"""Aim points: a weed's centroid against its innermost point clear of the crops."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from wdopt.vision.aim import centroid_aim_points, clear_aim_points


def _crescent() -> tuple[np.ndarray, np.ndarray]:
    """A crop disc (r 20 px) with a weed ring round its left half (r 22..34 px)."""
    crop = np.zeros((120, 120), np.uint8)
    cv2.circle(crop, (60, 60), 20, 255, -1)
    ring = np.zeros_like(crop)
    cv2.circle(ring, (60, 60), 34, 255, -1)
    cv2.circle(ring, (60, 60), 22, 0, -1)
    ring[:, 61:] = 0
    return ring, crop


def test_the_centroid_of_a_crescent_lands_on_the_crop_the_clear_aim_does_not():
    weed, crop = _crescent()
    ((u, v),) = centroid_aim_points(weed, 50)
    assert crop[round(v), round(u)] > 0  # the failure the clear aim exists for
    pts, dropped = clear_aim_points(weed, crop, min_area_px=50, clearance_px=4)
    assert dropped == 0 and pts.shape == (1, 2)
    u, v = pts[0].astype(int)
    assert weed[v, u] > 0
    assert np.hypot(u - 60, v - 60) >= 20 + 4  # at least the clearance from the crop's edge
    # The innermost weed pixel: the ring's mid radius, 28 px from the centre.
    assert abs(np.hypot(u - 60, v - 60) - 28) <= 1.5


def test_a_weed_closer_than_the_clearance_everywhere_is_dropped_and_small_ones_ignored():
    weed, crop = _crescent()
    pts, dropped = clear_aim_points(weed, crop, min_area_px=50, clearance_px=15)
    assert pts.shape == (0, 2) and dropped == 1
    speck = np.zeros_like(weed)
    speck[5:8, 5:8] = 1
    assert clear_aim_points(speck, crop, min_area_px=50, clearance_px=1)[0].shape == (0, 2)
    both = weed | speck
    assert clear_aim_points(both, np.zeros_like(crop), min_area_px=5, clearance_px=3)[0].shape == (
        2,
        2,
    )


def test_bad_inputs_are_named():
    weed, crop = _crescent()
    with pytest.raises(ValueError, match="one"):
        clear_aim_points(weed, crop[:-1], min_area_px=1, clearance_px=1)
    with pytest.raises(ValueError, match="clearance_px"):
        clear_aim_points(weed, crop, min_area_px=1, clearance_px=float("nan"))
