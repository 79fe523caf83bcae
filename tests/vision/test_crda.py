"""The CRBD ground truth and the CRDA score (issue 14's benchmark), on hand-made and real files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wdopt.vision.crda import crda, read_crp, truth_columns

CRBD = Path(__file__).resolve().parents[3] / "shared" / "data" / "crbd"


def _cd(n: int = 50) -> np.ndarray:
    v = np.arange(n)
    return np.stack([0.2 * v - 3.0, 40.0 + 0.8 * v], axis=1)  # rows fan out towards the bottom


def test_the_truth_scores_one_in_every_group_and_errors_score_as_defined():
    cd = _cd()
    for s in (-3, 0, 3):  # any 3 adjacent rows of the 9 are a perfect answer
        assert crda(truth_columns(cd, 320, np.array([s - 1, s, s + 1])), cd, 320) == 1.0
    truth = truth_columns(cd, 320, np.array([-1, 0, 1]))
    half = truth + 0.05 * cd[:, 1:2]  # half of sigma d off: 1 - 0.5^2
    assert crda(half, cd, 320) == pytest.approx(0.75)
    assert crda(truth + 0.1 * cd[:, 1:2], cd, 320) == pytest.approx(0.0, abs=1e-12)
    missing = truth.copy()
    missing[:, 2] = np.nan  # one row not reported
    assert crda(missing, cd, 320) == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match=r"\(50, 3\)"):
        crda(truth[:, :2], cd, 320)


def test_crp_files_are_read_and_bad_lines_named(tmp_path):
    (tmp_path / "a.crp").write_text("1.5 30\n-2 31.5\n")
    np.testing.assert_array_equal(read_crp(tmp_path / "a.crp"), [[1.5, 30], [-2, 31.5]])
    (tmp_path / "b.crp").write_text("1.5 30\nx 2\n")
    with pytest.raises(ValueError, match=r"b\.crp:2"):
        read_crp(tmp_path / "b.crp")
    (tmp_path / "c.crp").write_text("1 0\n")
    with pytest.raises(ValueError, match="d > 0"):
        read_crp(tmp_path / "c.crp")


def test_every_crbd_ground_truth_file_reads_within_the_image():
    if not CRBD.is_dir():
        pytest.skip(f"{CRBD}: CRBD data absent")
    files = sorted((CRBD / "ground_truth").glob("*.crp"))
    assert len(files) == 71
    for f in files:
        cd = read_crp(f)
        assert 1 <= len(cd) <= 240
        centre = truth_columns(cd, 320, np.array([0]))[:, 0]
        assert ((centre > -320) & (centre < 640)).all()  # the central row is near the image
