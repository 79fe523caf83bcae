"""Plant masks on the real field images (skipped when ../shared/data is absent)."""

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import pytest

from wdopt import rigs
from wdopt.vision import build_pipeline, ops

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
pytestmark = pytest.mark.skipif(not (DATA / "carrotweed").is_dir(), reason="no ../shared/data")


@pytest.fixture(scope="module")
def evalmod():
    spec = importlib.util.spec_from_file_location("eval_real", ROOT / "benchmarks" /
                                                  "eval_vision_real.py")  # fmt: skip
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_default_plant_mask_reaches_the_iou_target_on_carrotweed(evalmod):
    items = evalmod.load_dataset(DATA, "carrotweed")
    pipe = build_pipeline(rigs.load(ROOT / "rigs" / "li2015_intrarow.toml"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the photos are not the rig's frame size
        ious = [evalmod.iou(pipe.plant_mask(it["bgr"]) > 0, it["plant"]) for it in items]
    assert len(items) == 20
    assert np.mean(ious) >= 0.88  # issue 4 target; measured 0.881
    # the paper's Otsu over its eq. (1) index splits the plants on true RGB (measured 0.67)
    otsu = [evalmod.iou(ops.plant_mask(it["bgr"], threshold="otsu") > 0, it["plant"])
            for it in items]  # fmt: skip
    assert np.mean(otsu) < 0.75


def test_false_colour_cwfid_is_detected_and_thresholded_by_otsu(evalmod):
    items = evalmod.load_dataset(DATA, "cwfid")
    assert all(ops.is_false_colour(it["bgr"]) for it in items)
    auto = [evalmod.iou(ops.plant_mask(it["bgr"], threshold="auto") > 0, it["plant"])
            for it in items]  # fmt: skip
    fixed = [evalmod.iou(ops.plant_mask(it["bgr"], threshold="fixed") > 0, it["plant"])
             for it in items[:5]]  # fmt: skip
    assert np.mean(auto) >= 0.80  # measured 0.831
    assert np.mean(fixed) < 0.3  # M > 0 marks soil as plant on (R, NIR, R) composites
