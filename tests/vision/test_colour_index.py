"""The fitted colour index (wdopt.vision.fitted_index): fit, soft/hard agreement, JSON, pipeline."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from wdopt import rigs
from wdopt.vision import ops
from wdopt.vision.fitted_index import FittedIndex, fit_colour_index, soft_mask
from wdopt.vision.xiong2017 import Xiong2017Options, Xiong2017Pipeline

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data" / "carrotweed"


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _random_frame(h: int = 48, w: int = 64, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def _chromatic(frame: np.ndarray) -> np.ndarray:
    f = frame.astype(np.float64)
    return f / np.maximum(f.sum(axis=2, keepdims=True), 1.0)  # b, g, r


def test_fit_recovers_a_known_index_on_synthetic_pixels():
    # Truth: plant where 0.5 r + 1.5 g - 2 b > 0.2 (chromatic), on random pixels.
    frames = [_random_frame(64, 64, s) for s in range(3)]
    masks = []
    for f in frames:
        c = _chromatic(f)
        masks.append(((0.5 * c[..., 2] + 1.5 * c[..., 1] - 2.0 * c[..., 0]) > 0.2).astype(np.uint8))
    history: list[float] = []
    fit = fit_colour_index(frames, masks, seed=1, steps=400, per_image=4096, history=history)
    # The mask depends on (w_c - t) up to a positive scale only (r + g + b = 1).
    got = np.array([fit.weight(n) - fit.threshold for n in ("r", "g", "b")])
    want = np.array([0.5, 1.5, -2.0]) - 0.2
    cos = got @ want / (np.linalg.norm(got) * np.linalg.norm(want))
    assert cos > 0.995, (got, want)
    test = _random_frame(64, 64, 99)
    c = _chromatic(test)
    truth = (0.5 * c[..., 2] + 1.5 * c[..., 1] - 2.0 * c[..., 0]) > 0.2
    assert np.mean((fit.apply(test) > 0) == truth) > 0.98
    assert history[-1] < 0.5 * history[0]


def test_gradient_lowers_the_loss_from_exg():
    frames = [_random_frame(32, 32, 5)]
    c = _chromatic(frames[0])
    masks = [(c[..., 0] > 0.4).astype(np.uint8)]  # "blue" pixels: far from ExG
    history: list[float] = []
    fit_colour_index(frames, masks, seed=0, steps=30, per_image=1024, history=history)
    assert len(history) == 30
    assert history[-1] < history[0] - 0.1


@pytest.mark.parametrize("features", [("r", "g", "b"), ("r", "g", "b", "s", "v")])
def test_apply_is_the_soft_mask_thresholded_at_one_half(features):
    rng = np.random.default_rng(3)
    idx = FittedIndex(tuple(rng.normal(size=len(features))), 0.1, features)
    frame = _random_frame(seed=4)
    frame[0, :4] = 0  # black pixels: soil in both
    hard = idx.apply(frame) > 0
    soft = soft_mask(idx, frame)
    margin = np.abs(idx.index_image(frame) - idx.threshold) > 1e-5
    assert margin.mean() > 0.99
    np.testing.assert_array_equal(hard[margin], (soft > 0.5)[margin])
    assert not hard[0, :4].any()


def test_exg_weights_reproduce_the_fixed_exg_threshold():
    frame = _random_frame(seed=6)
    idx = FittedIndex((-1.0, 2.0, -1.0), 0.3)
    ref = ops.plant_mask(frame, index="exg", threshold="fixed", value=0.3 * 255)
    assert np.mean(idx.apply(frame) == ref) > 0.999


def test_json_round_trip_and_validation(tmp_path):
    idx = FittedIndex((-1.25, 2.0, -0.75, 0.1, -0.2), 0.05, ("r", "g", "b", "s", "v"), 0.03)
    idx.save(tmp_path / "i.json")
    back = FittedIndex.load(tmp_path / "i.json")
    assert back == idx
    assert all(type(w) is float for w in back.weights)
    with pytest.raises(ValueError, match="features"):
        FittedIndex((1.0,), 0.0, ("x",))
    with pytest.raises(ValueError, match="weights"):
        FittedIndex((1.0, 2.0), 0.0)
    with pytest.raises(ValueError, match="no file"):
        FittedIndex.load(tmp_path / "missing.json")


def test_xiong_pipeline_takes_a_fitted_index(tmp_path):
    cam = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml").camera
    assert cam is not None
    idx = FittedIndex((-1.0, 2.0, -1.0), 0.3)
    idx.save(tmp_path / "exg.json")
    with pytest.raises(ValueError, match="fitted_index_path"):
        Xiong2017Options(index="fitted")
    assert Xiong2017Options().index == "mexg"  # the default is unchanged
    opts = Xiong2017Options(index="fitted", fitted_index_path=str(tmp_path / "exg.json"),
                            median_px=1, fill_holes=False)  # fmt: skip
    pipe = Xiong2017Pipeline(cam, opts)
    h, w = int(cam.image_height_px), int(cam.image_width_px)
    frame = cv2.resize(_random_frame(seed=7), (w, h), interpolation=cv2.INTER_NEAREST)
    np.testing.assert_array_equal(pipe.plant_mask(frame), idx.apply(frame))


def test_fit_on_carrotweed_beats_chance():
    if not (DATA / "images").is_dir():
        pytest.skip("no ../shared/data/carrotweed")
    paths = sorted((DATA / "images").glob("*.png"))[:3]
    imgs = [cv2.imread(str(p)) for p in paths]
    masks = [cv2.imread(str(DATA / "vegetation_masks" / p.name), 0) for p in paths]
    fit = fit_colour_index(imgs[:2], masks[:2], seed=0, steps=60, per_image=4000)
    got, ref = fit.apply(imgs[2]) > 0, masks[2] > 0
    assert (got & ref).sum() / (got | ref).sum() > 0.7


@pytest.mark.parametrize("rig_name", ["li2015_intrarow", "xiong2017_laser", "zhang2025_corn"])
def test_every_classical_pipeline_takes_a_rigs_fitted_index(tmp_path, rig_name):
    from wdopt.vision import build_pipeline

    idx = FittedIndex((-1.0, 2.0, -1.0), 0.3)
    idx.save(tmp_path / "exg.json")
    text = (ROOT / "rigs" / f"{rig_name}.toml").read_text()
    head, _, tail = text.partition("[vision]")
    vision, sep, rest = tail.partition("\n[")
    lines = [ln for ln in vision.splitlines() if not ln.startswith(("index", "threshold"))]
    rig_text = head + "[vision]" + "\n".join(lines) + '\nindex = "fitted"\n'
    (tmp_path / "bad.toml").write_text(rig_text + sep + rest)
    with pytest.raises(ValueError, match="fitted_index go together"):
        rigs.load(tmp_path / "bad.toml")
    (tmp_path / "r.toml").write_text(rig_text + 'fitted_index = "exg.json"\n' + sep + rest)
    rig = rigs.load(tmp_path / "r.toml")  # the path is relative to the rig file
    assert rig.vision is not None and rig.vision.fitted_index == str(tmp_path / "exg.json")
    extra = {"morph_radius_m": 0.0} if rig_name == "zhang2025_corn" else {}
    if rig_name == "xiong2017_laser":
        extra = {"median_px": 1, "fill_holes": False}
    pipe = build_pipeline(rig, **extra)
    cam = rig.camera
    assert cam is not None
    h, w = int(cam.image_height_px), int(cam.image_width_px)
    frame = cv2.resize(_random_frame(seed=3), (w, h), interpolation=cv2.INTER_NEAREST)
    if rig_name == "li2015_intrarow":
        got = pipe._plant_mask(frame, pipe._state_for(h, w))
    elif rig_name == "zhang2025_corn":
        got = pipe.classical_plant_mask(frame)[0]
    else:
        got = pipe.plant_mask(frame)
    np.testing.assert_array_equal(got, idx.apply(frame))


def test_li_and_zhang_options_check_the_fitted_index_pair():
    from wdopt.vision.li2015 import Li2015Options
    from wdopt.vision.zhang2025 import Zhang2025Options

    for cls in (Li2015Options, Zhang2025Options):
        with pytest.raises(ValueError, match="fitted_index_path"):
            cls(index="fitted")
        with pytest.raises(ValueError, match="index must be one of"):
            cls(index="ndvi")
