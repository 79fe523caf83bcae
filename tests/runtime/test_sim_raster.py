"""The simulated camera's polygon raster (sources/_raster.py) against its mask raster."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wdopt import rigs
from wdopt.runtime.field import FieldLayout
from wdopt.runtime.sources import SimCamera

RIGS = Path(__file__).resolve().parents[2] / "rigs"


@pytest.mark.parametrize(("name", "iou_min"), [("li2015_intrarow", 0.93), ("zhang2025_corn", 0.95)])
def test_polygon_raster_draws_the_mask_rasters_plants(name, iou_min):
    rig = rigs.load(RIGS / f"{name}.toml")
    layout = FieldLayout.from_rig(rig, seed=2, length_m=2.0, weeds_per_m2=60.0)
    d = layout.crops[0].x_m - 0.2
    out = {}
    for raster in ("mask", "polygon"):
        cam = SimCamera.from_rig(rig, layout, scale=0.5, raster=raster, seed=1)
        out[raster] = cam.render_at(d)
    (img_m, lab_m), (img_p, lab_p) = out["mask"], out["polygon"]
    plant = (lab_m > 0) | (lab_p > 0)
    assert plant.sum() > 500
    iou = np.mean(lab_m[plant] == lab_p[plant])  # same plant at the pixel
    assert iou >= iou_min, iou
    # The same plants are drawn, but for a few weeds of one or two pixels whose pixel centre
    # lies on the outline's edge (the outline's chords against the exact curve): 1 of 143 on
    # Li's field.
    drawn_m, drawn_p = set(np.unique(lab_m)), set(np.unique(lab_p))
    assert len(drawn_m ^ drawn_p) <= 0.03 * len(drawn_m), drawn_m ^ drawn_p
    soil = ~plant
    assert abs(float(img_m[soil].mean()) - float(img_p[soil].mean())) < 1.0  # same soil


def test_polygon_raster_follows_a_bounced_camera():
    rig = rigs.load(RIGS / "zhang2025_corn.toml")
    layout = FieldLayout.from_rig(rig, seed=2, length_m=1.0, weeds_per_m2=0.0)
    d = layout.crops[0].x_m - 0.05
    grid = SimCamera.from_rig(rig, layout, scale=0.5, height_vibration_m=0.03, seed=4,
                              period_s=0.01)  # fmt: skip
    poly = SimCamera.from_rig(rig, layout, scale=0.5, height_vibration_m=0.03, seed=4,
                              period_s=0.01, raster="polygon")  # fmt: skip
    a, b = grid.read(0.0, d), poly.read(0.0, d)
    assert grid.captures[-1].height_offset_m == poly.captures[-1].height_offset_m != 0.0
    ga = a.image[..., 1].astype(int) - a.image[..., 2] > 50
    gb = b.image[..., 1].astype(int) - b.image[..., 2] > 50
    assert ga.sum() > 200 and np.mean(ga == gb) > 0.99
    with pytest.raises(ValueError, match="raster"):
        SimCamera.from_rig(rig, layout, raster="splat")
