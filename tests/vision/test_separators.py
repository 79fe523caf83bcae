"""Crop/weed separators (wdopt.vision.separators): class masks of synthetic frames, the rig's
[vision] separator key, the learned entry through the pipelines (a stand-in segmenter that returns
the true classes) and its clear error when the learned package cannot be imported."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import cv2
import numpy as np
import pytest

from wdopt import rigs
from wdopt.vision import Xiong2017Options, build_pipeline, synthetic
from wdopt.vision import separators as sep

ROOT = Path(__file__).resolve().parents[2]
P = synthetic.GroundPlant
XIONG_PLANTS = [P(0.05, 0.1, 0.05, 5, "crop"), P(-0.08, -0.1, 0.012, 3, "weed"),
                P(-0.1, 0.12, 0.045, 6, "crop", 0.3), P(0.1, -0.05, 0.01, 0, "weed")]  # fmt: skip
ZHANG_PLANTS = [P(0.5, 0.0, 0.06, 4, "crop", 0.4), P(0.7, 0.05, 0.06, 4, "crop", 1.0),
                P(0.6, -0.2, 0.009, 0, "weed"), P(0.45, 0.2, 0.009, 0, "weed")]  # fmt: skip


def truth(labels: np.ndarray, plants: list[synthetic.GroundPlant]) -> np.ndarray:
    """The true class mask of a rendered frame."""
    lut = np.array([0] + [2 if p.cls == "crop" else 1 for p in plants], np.uint8)
    return lut[labels]


@pytest.fixture(scope="module")
def xiong():
    rig = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml")
    img, labels = synthetic.render(rig.camera, XIONG_PLANTS, seed=3)
    return rig, build_pipeline(rig), img, labels


@pytest.fixture(scope="module")
def zhang():
    rig = rigs.load(ROOT / "rigs" / "zhang2025_corn.toml")
    img, labels = synthetic.render(rig.camera, ZHANG_PLANTS, seed=3, texture=25.0)
    return rig, build_pipeline(rig), img, labels


def check_labels(mask: np.ndarray, labels: np.ndarray, plants) -> None:
    assert mask.dtype == np.uint8 and mask.shape == labels.shape
    for i, p in enumerate(plants):
        pixels = mask[labels == i + 1]
        want = sep.CROP if p.cls == "crop" else sep.WEED
        assert np.mean(pixels == want) > 0.97, (p, np.unique(pixels, return_counts=True))
    assert np.mean(mask[labels == 0] == sep.SOIL) > 0.999


@pytest.mark.parametrize("which", ["xiong", "zhang"])
def test_classical_class_masks_label_crops_weeds_and_soil(which, request):
    _, pipe, img, labels = request.getfixturevalue(which)
    name = {"xiong": "xiong2017", "zhang": "zhang2025"}[which]
    plants = XIONG_PLANTS if which == "xiong" else ZHANG_PLANTS
    check_labels(sep.class_mask(name, img, pipe), labels, plants)


def test_xiong_class_mask_is_the_pipelines_final_masks(xiong):
    _, pipe, img, _ = xiong
    _, masks = pipe.analyse(img)
    out = sep.class_mask("xiong2017", img, pipe)
    assert np.array_equal(out == 2, masks.crop > 0) and np.array_equal(out == 1, masks.weed > 0)


def test_unknown_and_unusable_separators_are_named():
    with pytest.raises(ValueError, match=r"one of \['xiong2017', 'zhang2025', 'learned'\]"):
        sep.class_mask("otsu", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match=r"\['zhang2025', 'learned'\], got 'xiong2017'"):
        sep.check_separator("xiong2017", pipeline="zhang2025")
    with pytest.raises(ValueError, match=r"li2015.*no crop/weed separator"):
        sep.check_separator("learned", pipeline="li2015")
    with pytest.raises(ValueError, match="separator must be None, 'xiong2017' or 'learned'"):
        Xiong2017Options(separator="zhang2025")


def rig_text(name: str, separator: str) -> str:
    text = (ROOT / "rigs" / name).read_text()
    return text.replace("[vision]\n", f'[vision]\nseparator = "{separator}"\n', 1)


def test_rig_separator_key_is_read_and_checked(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text(rig_text("xiong2017_laser.toml", "xiong2017"))
    rig = rigs.load(good)
    assert rig.vision.separator == "xiong2017"
    assert build_pipeline(rig).options.separator == "xiong2017"
    assert rigs.load(ROOT / "rigs" / "xiong2017_laser.toml").vision.separator is None
    bad = tmp_path / "bad.toml"
    bad.write_text(rig_text("xiong2017_laser.toml", "zhang2025"))
    with pytest.raises(ValueError, match=r"\[vision\] separator.*got 'zhang2025'"):
        build_pipeline(rigs.load(bad))
    wrong_type = tmp_path / "wrong.toml"
    wrong_type.write_text(rig_text("xiong2017_laser.toml", "x").replace('"x"', "3"))
    with pytest.raises(rigs.RigError, match="separator"):
        rigs.load(wrong_type)


def test_learned_without_its_package_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "wdopt.vision.learned.cache", None)  # import fails
    with pytest.raises(sep.SeparatorUnavailableError, match=r"wdopt\.vision\.learned\.cache"):
        sep.class_mask("learned", np.arange(192, dtype=np.uint8).reshape(8, 8, 3))
    path = tmp_path / "learned.toml"
    path.write_text(rig_text("xiong2017_laser.toml", "learned"))
    with pytest.raises(sep.SeparatorUnavailableError, match="classical separator"):
        build_pipeline(rigs.load(path))


class TruthSegmenter:
    """Stand-in LearnedSegmenter: the true classes of one frame (whatever frame it is given)."""

    def __init__(self, classes: np.ndarray) -> None:
        self.classes, self.calls = classes, 0

    def predict_classes(self, frame_bgr: np.ndarray) -> np.ndarray:
        self.calls += 1
        h, w = frame_bgr.shape[:2]
        return self.classes[:h, :w].copy()


def fake_learned(monkeypatch, segmenter: TruthSegmenter) -> None:
    cache = types.ModuleType("wdopt.vision.learned.cache")
    cache.default_segmenter = lambda: segmenter  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "wdopt.vision.learned.cache", cache)


def test_learned_separator_drives_the_xiong_pipeline(monkeypatch, xiong):
    rig, classical, img, labels = xiong
    classes = truth(labels, XIONG_PLANTS)
    classes[labels == 2] = sep.CROP  # relabel the first weed: the classes must come from the mask
    seg = TruthSegmenter(classes)
    fake_learned(monkeypatch, seg)
    pipe = build_pipeline(rig, separator="learned")
    res, masks = pipe.analyse(img)
    assert res.outputs["separator"] == "learned"
    assert sorted(p.cls for p in res.plants) == ["crop", "crop", "crop", "weed"]
    assert np.array_equal(masks.crop > 0, classes == 2)
    assert np.array_equal(sep.class_mask("learned", img, pipe), classes) and seg.calls == 2
    # The classical default is untouched by the learned option.
    assert [p.cls for p in classical.process(img).plants].count("weed") == 2


class GreenIsCrop:
    """Stand-in LearnedSegmenter for any window (Zhang runs it on the stitched strip): every green
    pixel (excess green > 60, median filtered) is a crop, weeds included."""

    def predict_classes(self, frame_bgr: np.ndarray) -> np.ndarray:
        b, g, r = (frame_bgr[..., i].astype(np.int16) for i in range(3))
        green = ((2 * g - r - b) > 60).astype(np.uint8)
        return cv2.medianBlur(green, 5) * np.uint8(sep.CROP)


def test_learned_separator_drives_the_zhang_pipeline(monkeypatch, zhang):
    rig, classical, img, labels = zhang
    fake_learned(monkeypatch, GreenIsCrop())
    pipe = build_pipeline(rig, separator="learned")
    res = pipe.process(img)
    # The two weeds the classical erosion drops are crops by this class mask: four stems.
    assert res.status == "ok" and len(res.plants) == 4, res.outputs
    classical.reset()
    assert len(classical.process(img).plants) == 2
    assert np.mean((pipe.plant_mask(img) > 0) == (labels > 0)) > 0.999


def test_learned_plant_mask_and_clear_aim_in_the_xiong_pipeline(monkeypatch, xiong):
    rig, _, img, labels = xiong
    classes = truth(labels, XIONG_PLANTS)
    fake_learned(monkeypatch, TruthSegmenter(classes))
    pipe = build_pipeline(rig, separator="learned", aim="clear")
    assert np.array_equal(pipe.plant_mask(img) > 0, classes > 0)  # the learned plant pixels
    res = pipe.process(img)
    assert "weeds_unreachable" in res.outputs
    for p in (p for p in res.plants if p.cls == "weed"):
        assert classes[round(p.v_px), round(p.u_px)] == sep.WEED


class GreenIsWeed(GreenIsCrop):
    """Every green pixel is a weed: the stem finder gets nothing, the weeds are counted."""

    def predict_classes(self, frame_bgr: np.ndarray) -> np.ndarray:
        return (super().predict_classes(frame_bgr) > 0).astype(np.uint8) * np.uint8(sep.WEED)


def test_learned_weeds_are_counted_as_dropped_by_zhang(monkeypatch, zhang):
    rig, _, img, _ = zhang
    fake_learned(monkeypatch, GreenIsWeed())
    res = build_pipeline(rig, separator="learned").process(img)
    assert res.plants == () and res.outputs["weeds_dropped"] == 4, res.outputs


def test_rig_aim_keys_reach_the_xiong_pipeline(tmp_path):
    text = (ROOT / "rigs" / "xiong2017_laser.toml").read_text()
    path = tmp_path / "aim.toml"
    path.write_text(
        text.replace(
            "[vision]\n", '[vision]\naim = "clear"\naim_clearance_mm = 4\nplant_vote = true\n', 1
        )
    )
    opts = build_pipeline(rigs.load(path)).options
    assert opts.aim == "clear" and opts.aim_clearance_m == pytest.approx(0.004)
    assert opts.plant_vote is True
    path.write_text(text.replace("[vision]\n", '[vision]\naim = "middle"\n', 1))
    with pytest.raises(ValueError, match="aim"):
        rigs.load(path)


def test_plant_vote_gives_each_plant_its_majority_class(monkeypatch, xiong):
    classes = np.zeros((40, 60), np.uint8)
    classes[5:25, 5:25] = sep.CROP
    classes[5:9, 5:9] = sep.WEED  # a weed fragment on the crop's corner
    classes[30:36, 40:50] = sep.WEED  # an isolated weed
    classes[30:34, 10:14] = sep.WEED  # a tie: 8 weed, 8 crop pixels -> crop
    classes[34:36, 10:14] = sep.CROP
    classes[36:38, 10:14] = sep.CROP
    voted = sep.plant_vote(classes)
    assert (voted[5:25, 5:25] == sep.CROP).all() and (voted[30:36, 40:50] == sep.WEED).all()
    assert (voted[30:38, 10:14] == sep.CROP).all() and (voted[classes == 0] == 0).all()
    rig, _, img, labels = xiong
    truth_classes = truth(labels, XIONG_PLANTS)
    inner = cv2.distanceTransform((truth_classes == sep.CROP).astype(np.uint8), cv2.DIST_L2, 5)
    vc, uc = np.unravel_index(int(np.argmax(inner)), inner.shape)  # deep inside a crop
    assert (truth_classes[vc - 5 : vc + 5, uc - 5 : uc + 5] == sep.CROP).all()
    truth_classes[vc - 5 : vc + 5, uc - 5 : uc + 5] = sep.WEED  # a 100 px "weed" on a crop
    fake_learned(monkeypatch, TruthSegmenter(truth_classes))
    plain = build_pipeline(rig, separator="learned").process(img)
    voted_run = build_pipeline(rig, separator="learned", plant_vote=True).process(img)
    on = lambda r: [p for p in r.plants if p.cls == "weed" and abs(p.u_px - uc) < 6  # noqa: E731
                    and abs(p.v_px - vc) < 6]  # fmt: skip
    assert len(on(plain)) == 1 and on(voted_run) == []  # the vote does not shoot it
