"""Tests of the evaluation against labelled masks: separation scores and the carrotweed run.

(The scores of the Xiong 2017 separation on a synthetic field are in test_xiong2017.py, beside the
field generator they use.)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wdopt import rigs
from wdopt.models import camera as cm
from wdopt.vision import SeparationScores, evaluate_carrotweed, score_separation

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"


@pytest.fixture(scope="module")
def cam() -> cm.PinholeCamera:
    camera = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml").camera
    assert camera is not None
    return camera


def test_score_separation_counts():
    lab = np.zeros((20, 20), np.uint8)
    lab[2:6, 2:6] = 1  # weed, 16 px
    lab[10:18, 10:18] = 2  # crop, 64 px
    weed = np.zeros_like(lab)
    crop = np.zeros_like(lab)
    weed[2:6, 2:4] = 255  # 8 px right
    weed[10:12, 10:18] = 255  # 16 px on the crop
    crop[12:18, 10:18] = 255  # 48 px right
    crop[0, 0] = 255  # 1 px on soil
    s = score_separation(
        lab, crop, weed, [(3, 3), (14, 11), (0, 19)], hit_radius_px=1, min_weed_area_px=4
    )
    assert (s.weed_tp, s.weed_pred, s.weed_true) == (8, 24, 16)
    assert (s.crop_tp, s.crop_pred, s.crop_true) == (48, 49, 64)
    assert (s.sep_weed_pred, s.sep_crop_pred) == (24, 48)
    assert (s.targets, s.target_on_weed, s.target_on_crop) == (3, 1, 1)
    assert (s.weed_objects, s.weed_objects_found) == (1, 1)
    pooled = (s + s).summary()
    assert pooled["weed_precision"] == pytest.approx(8 / 24)
    assert pooled["crop_recall"] == pytest.approx(48 / 64)
    assert math.isnan(SeparationScores().summary()["weed_precision"])


@pytest.mark.skipif(not (DATA / "carrotweed").is_dir(), reason="../shared/data is absent")
def test_evaluate_carrotweed_runs_on_real_images(cam):
    total, per = evaluate_carrotweed(DATA / "carrotweed", cam, names=["IMG_3438", "IMG_3452"])
    assert set(per) == {"IMG_3438", "IMG_3452"}
    s = total.summary()
    assert all(math.isfinite(v) for v in s.values())
    # Measured 0.85 / 0.85 on these two: a floor that catches a broken pipeline, not a target.
    assert s["weed_precision"] > 0.6 and s["target_precision"] > 0.6
