"""Resized study copies (smoke sizes) and running them into a folder."""

from pathlib import Path

import pytest

from wdopt.sweep.resize import resize_study
from wdopt.sweep.samplers import sample_count
from wdopt.sweep.study import StudyError, load_study

ROUTE = Path(__file__).resolve().parents[2] / "studies" / "xiong2017_path_planning"


def test_a_resized_copy_differs_only_in_the_values_asked(tmp_path):
    src = load_study(ROUTE / "route.study.toml")
    dest = resize_study(ROUTE / "route.study.toml", tmp_path / "sub" / "r.toml",
                        {"option.instance": [0, 1], "option.targets": [18]})  # fmt: skip
    copy = load_study(dest)
    assert sample_count(src) == 12 * 2 * 2 * 30 and sample_count(copy) == 2 * 2 * 2
    assert copy.rigs == src.rigs  # the rig path made absolute
    assert copy.outputs == src.outputs and copy.title == src.title
    assert [v.values for v in copy.variables][1:3] == [v.values for v in src.variables][1:3]
    assert copy.variables[3].values == (0.0, 1.0)
    frame = load_study(resize_study(ROUTE / "frame_time.study.toml", tmp_path / "f.toml", {}))
    assert frame.variables[0].linked == ("gimbals.1.speed_deg_per_s",)  # linked paths kept


def test_resizing_an_unknown_variable_names_it(tmp_path):
    with pytest.raises(StudyError, match=r"no variable\(s\) \['option.kicks'\] to resize"):
        resize_study(ROUTE / "route.study.toml", tmp_path / "r.toml", {"option.kicks": [1]})
