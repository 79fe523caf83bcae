"""A fourth machine from data files alone: tests/rigs/tworow_tines.toml through the CLI.

The made-up two-row weeder (downward camera, one tine rotor per row) uses only physics wdopt
already models, so a rig file and a problem file must be all it takes: `rig report`, `optimise`
and `detect` run it with no code change.
"""

import json
import math
from pathlib import Path

import cv2
import pytest

from wdopt import cli, rigs
from wdopt.models import TineRotor
from wdopt.vision import synthetic

RIG = Path(__file__).resolve().parent / "rigs" / "tworow_tines.toml"


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_it_loads_into_the_model_objects():
    rig = rigs.load(RIG)
    assert isinstance(rig.blade, TineRotor) and rig.blade.units == 2
    # No spin in the file: one tine per 0.30 m plant at 0.35 m/s, 2 pi v / (N s) = 35 rpm.
    assert float(rig.blade.spin_rad_per_s) == pytest.approx(2 * math.pi * 0.35 / (2 * 0.30))
    assert float(rig.blade.forward_speed_m_per_s) == pytest.approx(0.35)


def test_rig_report(capsys):
    code, out, err = run(capsys, "rig", "report", str(RIG), "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert rep["camera"]["rows_in_view"] == 2
    # Downward camera 0.7 m up with fx = 450 px: 0.7 / 450 m per pixel at the image centre.
    assert rep["camera"]["gsd_m_per_px"]["bottom"][0] == pytest.approx(0.7 / 450, rel=1e-6)
    lam = 0.35 / (2 * math.pi * 0.35 / (2 * 0.30) * 0.110)
    assert rep["blade"]["speed_ratio"] == pytest.approx(lam, rel=1e-9)
    assert rep["blade"]["advance_per_tine_m"] == pytest.approx(0.30, rel=1e-9)


def test_optimise_its_problem(capsys):
    code, out, err = run(capsys, "optimise", str(RIG), "--problem", "tine_design", "--json", "-")
    assert code == 0, err
    rep = json.loads(out)
    assert rep["status"] == "converged"
    # Synchronous spin at the optimum: one tine per plant spacing.
    spin = rep["optimum"]["blade.spin_rpm"] * 2 * math.pi / 60
    assert 2 * math.pi * 0.35 / (2 * spin) == pytest.approx(0.30, rel=1e-6)
    assert rep["constraints"]["stem_clearance"]["margin"] >= -1e-6


def test_detect_finds_the_crops_of_both_rows(capsys, tmp_path):
    rig = rigs.load(RIG)
    truth = [(0.65, 0.225), (0.95, 0.225), (0.70, -0.225), (1.00, -0.225)]
    plants = [synthetic.GroundPlant(x, y, 0.05, lobes=5) for x, y in truth]
    img, _ = synthetic.render(rig.camera, plants, seed=3)
    path = tmp_path / "frame.png"
    cv2.imwrite(str(path), img)
    code, out, err = run(capsys, "detect", "--rig", str(RIG), str(path), "--json")
    assert code == 0, err
    (res,) = json.loads(out)
    assert res["status"] == "ok"
    found = [(p["x_m"], p["y_m"]) for p in res["plants"]]
    # The nearest crop of each row (Li's method), within 1 cm (5 px at 1.6 mm/px).
    for x, y in [(0.65, 0.225), (0.70, -0.225)]:
        assert min(math.hypot(x - fx, y - fy) for fx, fy in found) < 0.01


def test_a_pipeline_the_registry_lacks_is_named_with_file_and_key(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(RIG.read_text().replace('pipeline = "li2015"', 'pipeline = "hough"'))
    assert rigs.read(bad)["vision"]["pipeline"] == "hough"  # the schema names no method
    frame = tmp_path / "f.png"
    cv2.imwrite(str(frame), synthetic.render(rigs.load(RIG).camera, [], seed=0)[0])
    code, _, err = run(capsys, "detect", "--rig", str(bad), str(frame))
    assert code == 2
    assert "bad.toml: [vision] pipeline must be one of ['li2015', 'xiong2017', 'zhang2025']" in err
    assert "got 'hough'" in err
