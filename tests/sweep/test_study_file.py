"""Study files: what a user writes, and the errors that name the file, key and value."""

from pathlib import Path

import numpy as np
import pytest

from wdopt.sweep.samplers import chunk_points, points, sample_count
from wdopt.sweep.study import StudyError, load_study

ROOT = Path(__file__).resolve().parents[2]
LI = ROOT / "rigs" / "li2015_intrarow.toml"

BASE = f"""
[study]
rig = "{LI}"
sampler = "grid"

[[variable]]
path = "camera.tilt_deg"
lower = 10.0
upper = 30.0
points = 3

[[variable]]
path = "camera.mount_height_m"
values = [1.5, 2.0]

[[output]]
model = "gsd_top_along_m_per_px"
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_grid_points_are_the_factorial_product_in_c_order(tmp_path):
    s = load_study(write(tmp_path, BASE))
    assert sample_count(s) == 6
    x = points(s)
    assert x.tolist() == [[10, 1.5], [10, 2.0], [20, 1.5], [20, 2.0], [30, 1.5], [30, 2.0]]
    assert np.array_equal(chunk_points(s, 2, 5), x[2:5])
    assert s.rigs == (LI.resolve(),) and s.outputs[0].name == "gsd_top_along_m_per_px"


@pytest.mark.parametrize("sampler", ["lhs", "sobol"])
def test_random_samplers_are_seeded_within_bounds_and_chunkable(tmp_path, sampler):
    text = BASE.replace('sampler = "grid"', f'sampler = "{sampler}"\nsamples = 64\nseed = 3')
    text = text.replace("points = 3", "").replace("values = [1.5, 2.0]", "lower = 1.5\nupper = 2")
    s = load_study(write(tmp_path, text))
    x = points(s)
    assert x.shape == (64, 2)
    assert np.all((x[:, 0] >= 10) & (x[:, 0] <= 30) & (x[:, 1] >= 1.5) & (x[:, 1] <= 2))
    assert np.array_equal(points(load_study(write(tmp_path, text, "t.toml"))), x)
    assert np.array_equal(chunk_points(s, 16, 40), x[16:40])
    if sampler == "lhs":  # one sample per stratum of each variable
        strata = np.floor((x[:, 0] - 10) / 20 * 64).astype(int)
        assert sorted(strata.tolist()) == list(range(64))


def test_csv_points_are_read_by_column_name(tmp_path):
    (tmp_path / "pts.csv").write_text("camera.mount_height_m,camera.tilt_deg\n1.6,12\n1.9,25\n")
    text = BASE.replace('sampler = "grid"', 'sampler = "csv"\npoints = "pts.csv"')
    text = text.replace("points = 3", "").replace("values = [1.5, 2.0]", "lower = 1.5\nupper = 2")
    s = load_study(write(tmp_path, text))
    assert points(s).tolist() == [[12, 1.6], [25, 1.9]]
    (tmp_path / "pts.csv").write_text("camera.mount_height_m,camera.tilt_deg\n1.6,45\n")
    with pytest.raises(StudyError, match=r"pts.csv, line 2, column camera.tilt_deg: 45.0 outside"):
        points(load_study(write(tmp_path, text)))


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('sampler = "grid"', 'sampler = "halton"', r"\[study\]: sampler must be one of"),
        ('sampler = "grid"', 'sampler = "grid"\nchunks = 4', r"unknown key\(s\) \['chunks'\]"),
        ('sampler = "grid"', 'sampler = "sobol"\nsamples = 100', "power of 2, got 100"),
        ("points = 3", "points = 0", r"\(camera.tilt_deg\): points must be a whole number >= 1"),
        ("upper = 30.0", "upper = 5.0", r"camera.tilt_deg\): lower and upper must be .* lower <="),
        ('model = "gsd_top_along_m_per_px"', 'model = ""', "model must be a non-empty string"),
        ('model = "gsd_top_along_m_per_px"', 'model = "x"\ndesign = "y"', "exactly one of"),
        (f'rig = "{LI}"', 'rig = "nowhere.toml"', r"rig 'nowhere.toml': no such file"),
        ('path = "camera.mount_height_m"', 'path = "camera.tilt_deg"', "appears twice"),
        ("[[output]]", '[[output]]\nname = "status"', "clash with an input"),
        ("[[output]]", "[[output]]\ntrials = 2", "trials is for trial outputs only"),
        (
            'path = "camera.mount_height_m"\nvalues = [1.5, 2.0]\n\n[[output]]\n'
            'model = "gsd_top_along_m_per_px"',
            'path = "params.speed_m_per_s"\nvalues = [1.5, 2.0]\n\n[[output]]\nreport = "camera.x"',
            "is a design or model parameter but no output is a design or model output",
        ),
    ],
)
def test_errors_name_the_file_key_and_value(tmp_path, old, new, message):
    assert old in BASE
    p = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(StudyError, match=message) as info:
        load_study(p)
    assert str(p) in str(info.value)


def test_not_toml_and_missing_sections(tmp_path):
    with pytest.raises(StudyError, match="not valid TOML"):
        load_study(write(tmp_path, "[study\n"))
    with pytest.raises(StudyError, match=r"\[\[output\]\] table is required"):
        load_study(write(tmp_path, BASE.split("[[output]]")[0]))
    with pytest.raises(StudyError, match="cannot read the study file"):
        load_study(tmp_path / "absent.toml")


def test_hash_follows_the_rig_file(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text(LI.read_text())
    text = BASE.replace(str(LI), "rig.toml")
    h1 = load_study(write(tmp_path, text)).text_hash
    rig.write_text(LI.read_text() + "\n# changed\n")
    assert load_study(write(tmp_path, text)).text_hash != h1


def test_linked_paths_take_one_value(tmp_path):
    text = BASE.replace(
        'path = "camera.mount_height_m"', 'path = ["camera.mount_height_m", "camera.fx_px"]'
    )
    s = load_study(write(tmp_path, text))
    assert s.variables[1].targets == ("camera.mount_height_m", "camera.fx_px")
    bad = BASE.replace(
        'path = "camera.mount_height_m"', 'path = ["camera.mount_height_m", "params.x"]'
    )
    with pytest.raises(StudyError, match="only rig paths can be linked"):
        load_study(write(tmp_path, bad))
    twice = BASE.replace(
        'path = "camera.mount_height_m"', 'path = ["camera.mount_height_m", "camera.tilt_deg"]'
    )
    with pytest.raises(StudyError, match="appears twice"):
        load_study(write(tmp_path, twice))
