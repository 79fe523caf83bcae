"""The learned segmenter at smoke size: training, determinism, save/load, TorchScript, refusal."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("kornia")

from wdopt.vision.learned import (  # noqa: E402
    LearnedSegmenter,
    SegmenterConfig,
    default_segmenter,
    default_weights_path,
    image_folds,
    load_carrotweed,
    plot_learning_curve,
    train_segmenter,
)

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "carrotweed"
TINY = SegmenterConfig(width=4, depth=2, input_scale=0.5)


@pytest.fixture(scope="module")
def crops() -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Two carrotweed images cropped to 96x128 px around plants (skip without the data)."""
    if not DATA.is_dir():
        pytest.skip(f"{DATA}: carrotweed data absent")
    torch.set_num_threads(1)
    _, images, masks = load_carrotweed(DATA, ["IMG_3438", "IMG_3440"])
    out_i, out_m = [], []
    for img, lab in zip(images, masks, strict=True):
        v, u = np.nonzero(lab == 2)  # centre the crop on the crop plants
        r = int(np.clip(np.median(v) - 48, 0, lab.shape[0] - 96))
        c = int(np.clip(np.median(u) - 64, 0, lab.shape[1] - 128))
        out_i.append(np.ascontiguousarray(img[r : r + 96, c : c + 128]))
        out_m.append(np.ascontiguousarray(lab[r : r + 96, c : c + 128]))
    return out_i, out_m


def _train(crops, seed: int = 3) -> tuple[LearnedSegmenter, dict]:
    images, masks = crops
    return train_segmenter(images, masks, epochs=2, steps_per_epoch=2, seed=seed, crop_px=32,
                           batch=2, lr=1e-2, config=TINY, progress=False)  # fmt: skip


@pytest.fixture(scope="module")
def tiny(crops) -> tuple[LearnedSegmenter, dict]:
    return _train(crops)


def test_training_runs_and_predicts_classes(tiny, crops, tmp_path) -> None:
    model, hist = tiny
    assert hist["epoch"] == [1, 2] and all(np.isfinite(hist["loss"]))
    counts = np.bincount(np.concatenate([m[::2, ::2].ravel() for m in crops[1]]), minlength=3)
    w = hist["class_weights"]
    assert np.argmin(w) == np.argmax(counts) and np.argmax(w) == np.argmin(counts)
    pred = model.predict_classes(crops[0][0])
    assert pred.shape == crops[1][0].shape and pred.dtype == np.uint8
    assert set(np.unique(pred)) <= {0, 1, 2}
    batch = model.predict_batch(np.stack(crops[0]))
    assert batch.shape == (2, 96, 128)
    np.testing.assert_array_equal(batch[0], pred)
    assert plot_learning_curve(hist, tmp_path / "c.png").stat().st_size > 1000


def test_same_seed_same_model_other_seed_differs(tiny, crops) -> None:
    again, hist = _train(crops)
    for a, b in zip(
        tiny[0].net.state_dict().values(), again.net.state_dict().values(), strict=True
    ):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert hist["loss"] == tiny[1]["loss"]
    other, _ = _train(crops, seed=4)
    a = tiny[0].net.unet.head.weight
    assert not torch.equal(a, other.net.unet.head.weight)


def test_save_load_round_trip(tiny, crops, tmp_path) -> None:
    model = tiny[0]
    path = model.save(tmp_path / "m.pt")
    back = LearnedSegmenter.load(path)
    assert back.config == TINY and back.meta["seed"] == 3
    x = np.stack(crops[0])
    np.testing.assert_array_equal(back.predict_batch(x), model.predict_batch(x))
    (tmp_path / "m.pt.json").unlink()
    with pytest.raises(FileNotFoundError, match=r"m\.pt\.json"):
        LearnedSegmenter.load(path)


def test_torchscript_equals_eager(tiny, crops, tmp_path) -> None:
    model = tiny[0]
    scripted = LearnedSegmenter.load_torchscript(model.export_torchscript(tmp_path / "m.ts"))
    x = torch.from_numpy(np.stack(crops[0]))
    np.testing.assert_array_equal(scripted(x).numpy(), model.predict_batch(np.stack(crops[0])))
    with torch.inference_mode():
        eager = model.net(x).numpy()  # batch norms not folded: equal up to logit ties
    assert (eager == scripted(x).numpy()).mean() > 0.999


def test_refuses_false_colour_and_bad_frames(tiny, crops) -> None:
    img = crops[0][0].copy()
    img[..., 0] = img[..., 2]  # cwfid's R/NIR/R signature
    with pytest.raises(ValueError, match="false-colour"):
        tiny[0].predict_classes(img)
    with pytest.raises(ValueError, match="uint8 BGR"):
        tiny[0].predict_classes(crops[0][0].astype(np.float32))


def test_folds_split_images() -> None:
    folds = image_folds(20, 5, seed=0)
    tests = [t for _, t in folds]
    assert sorted(i for t in tests for i in t) == list(range(20))
    assert all(len(t) == 4 and not set(t) & set(tr) for tr, t in folds)
    with pytest.raises(ValueError, match="k must be"):
        image_folds(3, 4)


def test_default_segmenter_cache(monkeypatch, tmp_path, tiny) -> None:
    monkeypatch.setenv("WDOPT_CACHE_DIR", str(tmp_path))
    path = default_weights_path()
    assert path == tmp_path / "segmenter" / "carrotweed.pt"
    with pytest.raises(FileNotFoundError, match="train-segmenter"):
        default_segmenter(train_if_missing=False)
    tiny[0].save(path)
    assert default_segmenter(train_if_missing=False).config == TINY


CWFID = DATA.parent / "cwfid"


@pytest.fixture(scope="module")
def cwfid_crops(tmp_path_factory) -> tuple[Path, list[np.ndarray], list[np.ndarray]]:
    """Two cwfid images cut to 128x160 px, written as a small cwfid-layout folder."""
    if not CWFID.is_dir():
        pytest.skip(f"{CWFID}: cwfid data absent")
    import cv2

    from wdopt.vision.learned.data import load_cwfid

    names, images, masks = load_cwfid(CWFID, ["002", "005"])
    root = tmp_path_factory.mktemp("cwfid")
    for sub in ("images", "masks", "annotations"):
        (root / sub).mkdir()
    out_i, out_m = [], []
    for name, img, lab in zip(names, images, masks, strict=True):
        v, u = np.nonzero(lab == 2)
        r = int(np.clip(np.median(v) - 64, 0, lab.shape[0] - 128))
        c = int(np.clip(np.median(u) - 80, 0, lab.shape[1] - 160))
        img, lab = img[r : r + 128, c : c + 160].copy(), lab[r : r + 128, c : c + 160].copy()
        out_i.append(img)
        out_m.append(lab)
        ann = np.zeros_like(img)
        ann[lab == 2] = (0, 255, 0)
        ann[lab == 1] = (0, 0, 255)
        cv2.imwrite(str(root / "images" / f"{name}_image.png"), img)
        cv2.imwrite(
            str(root / "masks" / f"{name}_mask.png"), np.where(lab == 0, 255, 0).astype(np.uint8)
        )
        cv2.imwrite(str(root / "annotations" / f"{name}_annotation.png"), ann)
    return root, out_i, out_m


def test_cwfid_class_masks_mark_unannotated_plants_unlabelled() -> None:
    if not CWFID.is_dir():
        pytest.skip(f"{CWFID}: cwfid data absent")
    import cv2

    from wdopt.vision.learned.data import UNLABELLED, detect_dataset, load_cwfid

    assert detect_dataset(CWFID) == "cwfid" and detect_dataset(DATA) == "carrotweed"
    _, _, (lab,) = load_cwfid(CWFID, ["002"])
    ann = cv2.imread(str(CWFID / "annotations" / "002_annotation.png"))
    veg = cv2.imread(str(CWFID / "masks" / "002_mask.png"), 0) == 0
    assert (lab == 2).sum() == (ann[..., 1] == 255).sum()  # green = crop
    assert (lab == 1).sum() == (ann[..., 2] == 255).sum()  # red = weed
    assert ((lab == UNLABELLED) == (veg & ~ann.any(axis=2))).all()
    assert ((lab == 0) == ~veg).all()


def test_false_colour_model_trains_on_cwfid_and_refuses_natural_colour(cwfid_crops, crops):
    from wdopt.vision.learned.train import iou_per_class

    _, images, masks = cwfid_crops
    fc = SegmenterConfig(width=4, depth=2, input_scale=0.5, colour="false_colour")
    with pytest.raises(ValueError, match=r"natural-colour but config\.colour"):
        train_segmenter(crops[0], crops[1], epochs=1, steps_per_epoch=1, crop_px=32, config=fc,
                        progress=False)  # fmt: skip
    model, hist = train_segmenter(images, masks, epochs=2, steps_per_epoch=2, seed=1, crop_px=32,
                                  batch=2, config=fc, progress=False)  # fmt: skip
    assert all(np.isfinite(hist["loss"]))  # the unlabelled pixels are skipped, not a NaN
    pred = model.predict_classes(images[0])
    assert pred.shape == masks[0].shape and set(np.unique(pred)) <= {0, 1, 2}
    assert np.isfinite(iou_per_class(pred, masks[0])["soil"])
    with pytest.raises(ValueError, match="natural-colour image"):
        model.predict_classes(crops[0][0])


def test_train_segmenter_cli_on_a_cwfid_folder(cwfid_crops, tmp_path) -> None:
    import json

    from wdopt.cli._main import main

    root, images, _ = cwfid_crops
    out = tmp_path / "fc.pt"
    args = ["train-segmenter", "--data", str(root), "--out", str(out), "--epochs", "1",
            "--steps-per-epoch", "1", "--width", "2", "--crop-px", "32", "--balanced",
            "--quiet"]  # fmt: skip
    assert main(args) == 0
    doc = json.loads(Path(f"{out}.json").read_text())
    assert doc["config"]["colour"] == "false_colour" and doc["meta"]["dataset"] == "cwfid"
    assert doc["meta"]["balanced"] is True
    assert LearnedSegmenter.load(out).predict_classes(images[0]).shape == images[0].shape[:2]
    assert main(["train-segmenter", "--data", str(tmp_path), "--out", str(out)]) == 2
    assert main([*args[:-4], "--crop-px", "512", "--quiet"]) == 2  # crops larger than the images


def test_demo_vision_uses_the_cached_model_and_writes_figures(monkeypatch, tmp_path, tiny):
    from wdopt._demo_vision import run_vision

    monkeypatch.setenv("WDOPT_CACHE_DIR", str(tmp_path / "cache"))
    tiny[0].save(default_weights_path())
    lines_seen: list[str] = []
    paths, lines = run_vision(tmp_path / "v", lines_seen.append, data_dir=DATA,
                              names=["IMG_3438"])  # fmt: skip
    assert [p.name for p in paths] == ["IMG_3438_separators.png"]
    import cv2

    fig = cv2.imread(str(paths[0]))
    assert fig.shape == (612, 4 * 816, 3)
    assert [ln.split("|")[2].strip() for ln in lines] == ["xiong2017", "learned"]
    assert all(0.0 <= float(v) <= 1.0 for ln in lines for v in ln.split("|")[3:6])
    none, msg = run_vision(tmp_path / "v2", lines_seen.append, data_dir=tmp_path)
    assert none == [] and "skipped" in msg[0]


def test_corrupt_model_files_are_named(tiny, tmp_path) -> None:
    path = tiny[0].save(tmp_path / "m.pt")
    cfg = Path(f"{path}.json")
    good = cfg.read_text()
    cfg.write_text("{not json")
    with pytest.raises(ValueError, match="not a learned segmenter config"):
        LearnedSegmenter.load(path)
    cfg.write_text(good.replace('"width": 4', '"width": -1'))
    with pytest.raises(ValueError, match="bad config"):
        LearnedSegmenter.load(path)
    cfg.write_text(good.replace('"width": 4', '"width": 5'))  # weights of another shape
    with pytest.raises(ValueError, match="not of this config"):
        LearnedSegmenter.load(path)
    cfg.write_text(good)
    path.write_bytes(path.read_bytes()[:100])  # truncated weights
    with pytest.raises(ValueError, match="weights unreadable"):
        LearnedSegmenter.load(path)
    assert not list(tmp_path.glob(".*tmp"))  # the save left no temporary file


@pytest.mark.slow
def test_a_rig_names_its_segmenter_and_refused_frames_are_bad_frames(
    cwfid_crops, crops, tiny, tmp_path, monkeypatch, capsys
):
    """[vision] segmenter = a false-colour model: the Xiong and Zhang pipelines run it on cwfid
    frames and answer "bad_frame" (not a traceback) for a natural-colour one, and the reverse
    for the default RGB model through `wdopt detect --class-masks`."""
    import cv2

    from wdopt import rigs
    from wdopt.cli._main import main
    from wdopt.vision import build_pipeline

    _, images, masks = cwfid_crops
    fc = SegmenterConfig(width=2, depth=1, colour="false_colour")
    model, _ = train_segmenter(images, masks, epochs=1, steps_per_epoch=1, crop_px=32, batch=2,
                               config=fc, progress=False)  # fmt: skip
    model.save(tmp_path / "models" / "fc.pt")
    root = Path(__file__).resolve().parents[2]
    for name in ("xiong2017_laser", "zhang2025_corn"):
        text = (root / "rigs" / f"{name}.toml").read_text()
        path = tmp_path / f"{name}.toml"
        path.write_text(
            text.replace(
                "[vision]\n", '[vision]\nseparator = "learned"\nsegmenter = "models/fc.pt"\n', 1
            )
        )
        rig = rigs.load(path)
        assert rig.vision.segmenter == str(tmp_path / "models" / "fc.pt")
        pipe = build_pipeline(rig)
        assert pipe.learned.config.colour == "false_colour"
        cam = rig.camera
        size = (int(cam.image_width_px), int(cam.image_height_px))
        fc_frame = cv2.resize(images[0], size)
        assert pipe.process(fc_frame).status != "bad_frame"
        res = pipe.process(cv2.resize(crops[0][0], size))
        assert res.status == "bad_frame" and "natural-colour image" in res.message
        path.write_text(text.replace("[vision]\n", '[vision]\nsegmenter = "models/fc.pt"\n', 1))
        with pytest.raises(ValueError, match="needs separator = 'learned'"):
            rigs.load(path)
    monkeypatch.setenv("WDOPT_CACHE_DIR", str(tmp_path / "cache"))
    tiny[0].save(default_weights_path())  # the default: a natural-colour model
    img = tmp_path / "fc.png"
    cv2.imwrite(str(img), images[0])
    code = main(["detect", "--rig", str(root / "rigs" / "xiong2017_laser.toml"), str(img),
                 "--class-masks", str(tmp_path / "cm"), "--separator", "learned"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 1 and "bad_frame" in out and "false-colour" in out  # the pipeline's own
    code = main(["detect", "--rig", str(root / "rigs" / "li2015_intrarow.toml"), str(img),
                 "--class-masks", str(tmp_path / "cm"), "--separator", "learned"])  # fmt: skip
    out = capsys.readouterr().out  # Li's pipeline runs; only the class mask is refused
    assert code == 1 and "no class mask" in out and "false-colour" in out


def test_nearest_output_repeats_the_network_resolution_classes(tiny, crops) -> None:
    import copy

    import torch.nn.functional as F  # noqa: N812

    model = tiny[0]
    fast = LearnedSegmenter(copy.deepcopy(model.net), model.config, nearest_output=True)
    frame = crops[0][0]
    got = fast.predict_classes(frame)
    x = torch.from_numpy(frame[None].copy()).flip(-1).permute(0, 3, 1, 2).float() / 255.0
    with torch.inference_mode():
        low = fast.net.logits(F.avg_pool2d(x, 2)).argmax(dim=1)[0].numpy()
    np.testing.assert_array_equal(got, np.repeat(np.repeat(low, 2, axis=0), 2, axis=1))
    assert (got == model.predict_classes(frame)).mean() > 0.9
    assert model.net.nearest_output is False  # the original model is unchanged


def test_rotation_homographies_are_the_cameras_and_train(crops) -> None:
    from wdopt.vision.learned.augment import rotation_homographies, warp_batch

    k = (500.0, 500.0, 160.0, 120.0)
    rng = np.random.default_rng(0)
    eye = rotation_homographies(k, np.array([[10.0, 20.0]]), tilt_deg=0, pan_deg=0, rng=rng)
    torch.testing.assert_close(eye[0], torch.eye(3))
    (h_full,) = rotation_homographies(k, np.zeros((1, 2)), tilt_deg=4, pan_deg=0,
                                      rng=np.random.default_rng(1))  # fmt: skip
    (h_crop,) = rotation_homographies(k, np.array([[30.0, 40.0]]), tilt_deg=4, pan_deg=0,
                                      rng=np.random.default_rng(1))  # fmt: skip
    # The principal point moves along v by fy tan(tilt): the camera model's rotation.
    p = h_full.double() @ torch.tensor([160.0, 120.0, 1.0], dtype=torch.float64)
    tilt = np.arctan(float(p[1] / p[2] - 120.0) / 500.0)
    assert abs(float(p[0] / p[2]) - 160.0) < 1e-3 and 0 < abs(np.rad2deg(tilt)) <= 4
    q = h_crop.double() @ torch.tensor([130.0, 80.0, 1.0], dtype=torch.float64)  # = (160, 120)
    assert torch.allclose(q[:2] / q[2] + torch.tensor([30.0, 40.0], dtype=torch.float64),
                          p[:2] / p[2], atol=1e-3)  # fmt: skip
    img = torch.rand(1, 3, 32, 32)
    lab = torch.randint(0, 3, (1, 32, 32))
    wi, wl = warp_batch(img, lab, eye)
    torch.testing.assert_close(wi, img)
    assert torch.equal(wl, lab)
    images, masks = crops
    _, hist = train_segmenter(images, masks, epochs=1, steps_per_epoch=2, crop_px=32, batch=2,
                              config=TINY, progress=False,
                              camera_k_px=(700, 700, 64, 48))  # fmt: skip
    assert np.isfinite(hist["loss"]).all()


def test_balanced_crops_see_a_rare_class_as_often_as_the_others() -> None:
    from wdopt.vision.learned.train import _crops

    y = torch.zeros(200, 200, dtype=torch.int64)
    y[100:120, 30:70] = 1
    y[10:14, 180:184] = 2  # 16 px of 40,000: a rare class in a corner
    x = torch.zeros(3, 200, 200)
    where = [[np.flatnonzero(y.numpy().ravel() == k) for k in range(3)]]
    rng = np.random.default_rng(0)
    _, yb, origins = _crops([x], [y], 300, 32, rng, where)
    share = float((yb == 2).flatten(1).any(dim=1).float().mean())
    assert 0.25 < share < 0.42  # about a third: one class in three
    assert ((origins >= 0) & (origins <= 200 - 32)).all()
    _, yu, _ = _crops([x], [y], 300, 32, np.random.default_rng(0))
    assert float((yu == 2).flatten(1).any(dim=1).float().mean()) < 0.1
