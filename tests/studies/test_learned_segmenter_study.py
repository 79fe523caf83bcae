"""The learned-segmenter CV study at smoke size: folds over images, every variant scored."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data" / "carrotweed"


@pytest.mark.slow
def test_cv_study_runs_at_smoke_size(tmp_path):
    pytest.importorskip("torch")
    if not DATA.is_dir():
        pytest.skip(f"{DATA}: carrotweed data absent")
    import cv2

    names = ["IMG_3438", "IMG_3440", "IMG_3442", "IMG_3444"]
    for sub in ("images", "class_masks"):
        (tmp_path / "cw" / sub).mkdir(parents=True)
    for n in names:  # the upper-left 306x408 px of four photos: a quarter of the pixels
        for sub in ("images", "class_masks"):
            img = cv2.imread(str(DATA / sub / f"{n}.png"), cv2.IMREAD_UNCHANGED)
            cv2.imwrite(str(tmp_path / "cw" / sub / f"{n}.png"), img[:306, :408])
    out = tmp_path / "out"
    cmd = [sys.executable, str(ROOT / "studies" / "learned_segmenter" / "run.py"), "--data",
           str(tmp_path / "cw"), "--folds", "2", "--epochs", "1", "--steps-per-epoch", "2",
           "--plant-steps", "3", "--out", str(out)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)
    doc = json.loads((out / "cv.json").read_text())
    assert len(doc["folds"]) == 2
    tested = sorted(n for f in doc["folds"] for n in f["test"])
    assert tested == names  # every image held out exactly once, in one fold
    pooled = doc["pooled"]
    assert set(pooled) == {"learned", "learned_vote", "plant_cnn", "xiong2017", "zhang2025"}
    for scores in pooled.values():
        assert 0.0 <= scores["iou_soil"] <= 1.0 and scores["plants"] > 0
    assert (out / "curve_fold1.png").stat().st_size > 1000
    assert "| all | pooled | xiong2017 |" in (out / "cv_table.md").read_text()
