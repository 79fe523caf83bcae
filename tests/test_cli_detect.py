"""`wdopt detect`: synthetic frames through each rig's pipeline, outputs on disk, bad images."""

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from wdopt import cli, rigs
from wdopt.vision import synthetic

RIGS = Path(__file__).resolve().parent.parent / "rigs"


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def li_frame(tmp_path_factory):
    rig = rigs.load(RIGS / "li2015_intrarow.toml")
    plants = [synthetic.GroundPlant(x, y, 0.07, lobes=5) for y in (-0.5, 0.0, 0.5)
              for x in (0.45, 0.95)]  # fmt: skip
    img, _ = synthetic.render(rig.camera, plants, seed=1)
    path = tmp_path_factory.mktemp("frames") / "li.png"
    cv2.imwrite(str(path), img)
    return str(path), plants


def test_detect_li_json_overlay_masks_and_timing(capsys, tmp_path, li_frame):
    path, _ = li_frame
    code, out, err = run(capsys, "detect", "--rig", str(RIGS / "li2015_intrarow.toml"), path,
                         "--json", "--overlay", str(tmp_path / "ov"), "--masks",
                         str(tmp_path / "mk"), "--repeat", "3")  # fmt: skip
    assert code == 0, err
    (res,) = json.loads(out)
    assert res["status"] == "ok" and res["image"] == path
    assert set(res["timing_ms"]) == {"median", "p95"}
    rows = res["rows"]
    assert [r["found"] for r in rows] == [True, True, True]
    for r in rows:  # nearest crop of each row: the plant at x = 0.45 m on that row
        assert r["x_m"] == pytest.approx(0.45, abs=0.015)  # the paper's +-15 mm
    assert abs(res["lateral_offset_m"]) < 0.005
    p = res["plants"][0]
    assert set(p) >= {"u_px", "v_px", "x_m", "y_m", "area_px", "class"}
    mask = cv2.imread(str(tmp_path / "mk" / "li.png"), cv2.IMREAD_GRAYSCALE)
    assert mask.shape == (480, 640) and set(np.unique(mask)) <= {0, 255} and mask.max() == 255
    assert cv2.imread(str(tmp_path / "ov" / "li.png")).shape == (480, 640, 3)


def test_detect_reports_bad_images_and_goes_on(capsys, tmp_path, li_frame):
    path, _ = li_frame
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a png at all")
    black = tmp_path / "black.png"
    cv2.imwrite(str(black), np.zeros((480, 640, 3), np.uint8))
    code, out, _ = run(
        capsys,
        "detect",
        "--rig",
        str(RIGS / "li2015_intrarow.toml"),
        str(tmp_path / "missing.png"),
        str(junk),
        str(black),
        path,
        "--json",
    )
    assert code == 1
    res = json.loads(out)
    assert [r["status"] for r in res] == ["unreadable", "unreadable", "bad_frame", "ok"]
    assert res[0]["message"] == "no such file"
    assert res[1]["message"] == "not an image OpenCV can read"
    assert "black frame" in res[2]["message"]


def test_detect_other_image_size_warns_and_scales(capsys, tmp_path, li_frame):
    path, _ = li_frame
    big = tmp_path / "big.png"
    cv2.imwrite(str(big), cv2.resize(cv2.imread(path), (1280, 960)))
    code, out, err = run(capsys, "detect", "--rig", str(RIGS / "li2015_intrarow.toml"), str(big))
    assert code == 0
    assert "ok" in out and "scaling the camera model by 2" in err


def test_detect_xiong_classes_weeds(capsys, tmp_path):
    rig = rigs.load(RIGS / "xiong2017_laser.toml")
    plants = [synthetic.GroundPlant(0.0, 0.1, 0.05, lobes=4),
              synthetic.GroundPlant(0.08, -0.15, 0.01, cls="weed"),
              synthetic.GroundPlant(-0.1, -0.05, 0.012, cls="weed")]  # fmt: skip
    img, _ = synthetic.render(rig.camera, plants, seed=2)
    path = tmp_path / "x.png"
    cv2.imwrite(str(path), img)
    code, out, _ = run(capsys, "detect", "--rig", str(RIGS / "xiong2017_laser.toml"), str(path),
                       "--json")  # fmt: skip
    assert code == 0
    (res,) = json.loads(out)
    weeds = sorted((p["x_m"], p["y_m"]) for p in res["plants"] if p["class"] == "weed")
    assert len(weeds) == 2
    np.testing.assert_allclose(weeds, [(-0.1, -0.05), (0.08, -0.15)], atol=0.003)


def test_detect_needs_a_camera_and_a_pipeline(capsys, tmp_path, li_frame):
    text = (RIGS / "li2015_intrarow.toml").read_text()
    no_vision = tmp_path / "nv.toml"
    no_vision.write_text(text[: text.index("[vision]")])
    code, _, err = run(capsys, "detect", "--rig", str(no_vision), li_frame[0])
    assert code == 2 and "no [vision] section" in err


@pytest.fixture(scope="module")
def xiong_frame(tmp_path_factory):
    rig = rigs.load(RIGS / "xiong2017_laser.toml")
    plants = [synthetic.GroundPlant(0.0, 0.1, 0.05, lobes=4),
              synthetic.GroundPlant(0.08, -0.15, 0.01, cls="weed")]  # fmt: skip
    img, labels = synthetic.render(rig.camera, plants, seed=2)
    path = tmp_path_factory.mktemp("frames") / "xc.png"
    cv2.imwrite(str(path), img)
    return str(path), labels


def test_detect_class_masks_by_the_rig_and_by_separator(capsys, tmp_path, xiong_frame, li_frame):
    path, labels = xiong_frame
    xiong = str(RIGS / "xiong2017_laser.toml")
    code, _, err = run(capsys, "detect", "--rig", xiong, path, "--class-masks", str(tmp_path / "c"))
    assert code == 0, err
    mask = cv2.imread(str(tmp_path / "c" / "xc.png"), cv2.IMREAD_UNCHANGED)
    assert mask.shape == labels.shape and mask.dtype == np.uint8
    assert set(np.unique(mask)) == {0, 1, 2}
    assert np.mean(mask[labels == 1] == 2) > 0.97 and np.mean(mask[labels == 2] == 1) > 0.97
    # Another pipeline's classical rule on this rig's images: Zhang's erosion drops the weed too.
    code, _, err = run(capsys, "detect", "--rig", xiong, path, "--class-masks",
                       str(tmp_path / "z"), "--separator", "zhang2025")  # fmt: skip
    assert code == 0, err
    z = cv2.imread(str(tmp_path / "z" / "xc.png"), cv2.IMREAD_UNCHANGED)
    assert z.shape == labels.shape and np.mean(z[labels == 1] == 2) > 0.97
    # Li's pipeline has no separator of its own: it must be named.
    li = str(RIGS / "li2015_intrarow.toml")
    code, _, err = run(capsys, "detect", "--rig", li, li_frame[0], "--class-masks", str(tmp_path))
    assert code == 2 and "--separator" in err


def test_detect_bad_or_unavailable_separator_exits_2(capsys, tmp_path, xiong_frame, monkeypatch):
    path, _ = xiong_frame
    xiong = str(RIGS / "xiong2017_laser.toml")
    code, _, err = run(capsys, "detect", "--rig", xiong, path, "--class-masks", str(tmp_path),
                       "--separator", "unet")  # fmt: skip
    assert code == 2 and "['xiong2017', 'zhang2025', 'learned']" in err and "'unet'" in err
    monkeypatch.setitem(sys.modules, "wdopt.vision.learned.cache", None)
    code, _, err = run(capsys, "detect", "--rig", xiong, path, "--class-masks", str(tmp_path),
                       "--separator", "learned")  # fmt: skip
    assert code == 2 and "wdopt.vision.learned" in err
